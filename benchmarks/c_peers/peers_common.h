/*
 * peers_common.h - shared by the C-level peer benchmarks (bench_qpoases.cpp,
 * bench_hpipm.c): reads the data file benchmarks/bench.py (write_c_data) writes (the
 * same file core/bench/bench_step.c reads), builds the reduced per-step QP
 *
 *     min 1/2 z' Hr z + gr' z,   lb <= z <= ub,   u = z(0:3) + u_f
 *
 * for every instance exactly as omc_step does (sgn, u_f = F sgn, p, gr = Gr p,
 * bounds), and does the timing statistics and the JSON line.
 *
 * Units: times in ns, voltages in V.  Header-only, C and C++.
 */
#ifndef OMNIMPC_PEERS_COMMON_H
#define OMNIMPC_PEERS_COMMON_H

#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 199309L
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
    int hp, hu, bound_all, compensate, sign_mode, ubar_mode;
    int nz, nb, np;       /* QP sizes: full inputs, reduced (bounded) vars, parameters */
    double u_max;         /* [V] */
    double thr[3];        /* sign thresholds (sign_mode 1 only) */
    double F[9], Mss[9];  /* row-major 3x3 */
    double *Hr;           /* nb x nb, row-major (symmetric) */
    double *Gr;           /* nb x np, row-major */
    long N;
    double *X, *XB, *UR;  /* N x 3, N x 3hp, N x 3 (u_ref [V]) */
    double *g, *lb, *ub;  /* N x nb: per-instance gradient and bounds */
    double *uf;           /* N x 3: u_f [V] */
} peers_data;

static double peers_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int peers_cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Median of 1001 back-to-back clock reads [ns], as bench_step.c does. */
static double peers_timer_overhead(void)
{
    double o[1001];
    int k;
    for (k = 0; k < 1001; ++k) {
        double a = peers_now_ns();
        o[k] = peers_now_ns() - a;
    }
    qsort(o, 1001, sizeof(double), peers_cmp);
    return o[500];
}

static int peers_read_n(FILE *f, double *a, long n)
{
    long i;
    for (i = 0; i < n; ++i)
        if (fscanf(f, "%lf", &a[i]) != 1) return -1;
    return 0;
}

static double peers_sgn(double v) { return (v > 0.0) - (v < 0.0); }

/* Read the file and build g, lb, ub, u_f per instance (what omc_step computes
 * before its solve).  Returns 0 on success, prints the reason and returns 2. */
static int peers_load(const char *path, peers_data *d)
{
    FILE *f = fopen(path, "r");
    int nf, i, j;
    long k, n_skip;
    double *skip, *p;
    memset(d, 0, sizeof(*d));
    if (!f) {
        perror(path);
        return 2;
    }
    if (fscanf(f, "%d %d %d %d %d %d", &d->hp, &d->hu, &d->bound_all, &d->compensate,
               &d->sign_mode, &d->ubar_mode) != 6 ||
        fscanf(f, "%lf %lf %lf %lf", &d->u_max, &d->thr[0], &d->thr[1], &d->thr[2]) != 4) {
        fprintf(stderr, "%s: bad header\n", path);
        return 2;
    }
    if (d->ubar_mode != 0 && d->ubar_mode != 1) {
        fprintf(stderr, "%s: ubar_mode %d (given) carries no ubar in the file\n", path,
                d->ubar_mode);
        return 2;
    }
    d->nz = 3 * d->hu;
    d->nb = d->bound_all ? d->nz : 3;
    d->np = 6 + 3 * d->hp + 3 * d->hu;
    nf = d->nz - d->nb;
    d->Hr = (double *)malloc((size_t)(d->nb * d->nb) * sizeof(double));
    d->Gr = (double *)malloc((size_t)(d->nb * d->np) * sizeof(double));
    /* Pz (nf x nb), Pp (nf x np): recover the unbounded inputs; not needed for u(k) */
    n_skip = (long)nf * (d->nb + d->np);
    skip = (double *)malloc((size_t)(n_skip + 1) * sizeof(double));
    if (peers_read_n(f, d->F, 9) || peers_read_n(f, d->Mss, 9) ||
        peers_read_n(f, d->Hr, (long)d->nb * d->nb) ||
        peers_read_n(f, d->Gr, (long)d->nb * d->np) || peers_read_n(f, skip, n_skip) ||
        fscanf(f, "%ld", &d->N) != 1 || d->N < 1) {
        fprintf(stderr, "%s: bad data\n", path);
        return 2;
    }
    free(skip);
    d->X = (double *)malloc((size_t)d->N * 3 * sizeof(double));
    d->XB = (double *)malloc((size_t)d->N * 3 * (size_t)d->hp * sizeof(double));
    d->UR = (double *)malloc((size_t)d->N * 3 * sizeof(double));
    d->g = (double *)malloc((size_t)d->N * (size_t)d->nb * sizeof(double));
    d->lb = (double *)malloc((size_t)d->N * (size_t)d->nb * sizeof(double));
    d->ub = (double *)malloc((size_t)d->N * (size_t)d->nb * sizeof(double));
    d->uf = (double *)malloc((size_t)d->N * 3 * sizeof(double));
    p = (double *)malloc((size_t)d->np * sizeof(double));
    for (k = 0; k < d->N; ++k) {
        double *x = d->X + 3 * k, *xb = d->XB + 3 * d->hp * k, s[3];
        if (peers_read_n(f, x, 3) || peers_read_n(f, xb, 3 * d->hp) ||
            peers_read_n(f, d->UR + 3 * k, 3)) {
            fprintf(stderr, "%s: bad instance %ld\n", path, k);
            return 2;
        }
        for (i = 0; i < 3; ++i) {
            s[i] = peers_sgn(x[i]);
            if (d->sign_mode == 1 && fabs(x[i]) <= d->thr[i]) s[i] = peers_sgn(xb[i]);
        }
        for (i = 0; i < 3; ++i) {
            double uf = d->compensate
                            ? d->F[3 * i] * s[0] + d->F[3 * i + 1] * s[1] + d->F[3 * i + 2] * s[2]
                            : 0.0;
            p[i] = x[i];
            p[3 + i] = uf;
            d->uf[3 * k + i] = uf;
        }
        memcpy(p + 6, xb, (size_t)(3 * d->hp) * sizeof(double));
        for (j = 0; j < d->hu; ++j)
            for (i = 0; i < 3; ++i) {
                double a = 0.0;
                if (d->ubar_mode == 1) { /* steady: Mss xbar(k+j+1), + F sgn(xbar) for j = 0 */
                    const double *xr = xb + 3 * j;
                    a = d->Mss[3 * i] * xr[0] + d->Mss[3 * i + 1] * xr[1] +
                        d->Mss[3 * i + 2] * xr[2];
                    if (j == 0 && d->compensate)
                        a += d->F[3 * i] * peers_sgn(xr[0]) + d->F[3 * i + 1] * peers_sgn(xr[1]) +
                             d->F[3 * i + 2] * peers_sgn(xr[2]);
                }
                p[6 + 3 * d->hp + 3 * j + i] = a;
            }
        for (i = 0; i < d->nb; ++i) {
            double a = 0.0;
            for (j = 0; j < d->np; ++j) a += d->Gr[(long)i * d->np + j] * p[j];
            d->g[k * d->nb + i] = a;
            d->lb[k * d->nb + i] = i < 3 ? -d->u_max - p[3 + i] : -d->u_max;
            d->ub[k * d->nb + i] = i < 3 ? d->u_max - p[3 + i] : d->u_max;
        }
    }
    free(p);
    fclose(f);
    return 0;
}

/* max_k |z_k(0:3) + u_f - u_ref| [V] for one instance. */
static double peers_err(const peers_data *d, long k, const double *z)
{
    double e = 0.0;
    int i;
    for (i = 0; i < 3; ++i) {
        double v = fabs(z[i] + d->uf[3 * k + i] - d->UR[3 * k + i]);
        if (!(v <= e)) e = v; /* NaN propagates */
    }
    return e;
}

/* One JSON line in bench_step.c's shape, plus "settings".  t: rounds*N per-call
 * times [ns] (sorted here). */
static void peers_print(const char *solver, double *t, long n, double pass_ns, double maxerr,
                        long iters, long fails, long N, const char *settings)
{
    qsort(t, (size_t)n, sizeof(double), peers_cmp);
    printf("{\"solver\": \"%s\", \"median_ns\": %.2f, \"p99_ns\": %.2f, "
           "\"mean_pass_ns\": %.2f, \"max_err\": %.3e, \"iterations\": %ld, "
           "\"not_solved\": %ld, \"instances\": %ld, \"settings\": \"%s\"}\n",
           solver, t[n / 2], t[(long)(0.99 * (double)n)], pass_ns, maxerr, iters, fails, N,
           settings);
    fflush(stdout);
}

#endif
