/*
 * bench_step.c - time omc_step() from C on the instances written by
 * `omnimpc bench` (text file: controller data, then x, xbar, u_ref per line).
 *
 *   omnimpc_bench DATA_FILE [ROUNDS]
 *
 * Prints one JSON object per method on stdout: median and p99 per step [ns]
 * (clock overhead subtracted), the mean from timing whole passes, the max
 * |u - u_ref| and the total iterations (identical run to run).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "omnimpc/omnimpc.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int read_n(FILE *f, double *a, long n)
{
    long i;
    for (i = 0; i < n; ++i)
        if (fscanf(f, "%lf", &a[i]) != 1) return -1;
    return 0;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    FILE *f;
    omc_config cfg;
    int hp, hu, bound_all, comp, sign_mode, ubar_mode, rounds, m, nz, nb, nf, np, k, r;
    long N, i;
    double *F, *Mss, *Hr, *Gr, *Pz, *Pp, *X, *XB, *UR, *t;
    if (argc < 2) {
        fprintf(stderr, "usage: %s DATA_FILE [ROUNDS]\n", argv[0]);
        return 2;
    }
    rounds = argc > 2 ? atoi(argv[2]) : 5;
    f = fopen(argv[1], "r");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    omc_default_config(&cfg);
    if (fscanf(f, "%d %d %d %d %d %d", &hp, &hu, &bound_all, &comp, &sign_mode, &ubar_mode) != 6 ||
        fscanf(f, "%lf %lf %lf %lf", &cfg.u_max, &cfg.sign_threshold[0], &cfg.sign_threshold[1],
               &cfg.sign_threshold[2]) != 4) {
        fprintf(stderr, "%s: bad header\n", argv[1]);
        return 2;
    }
    cfg.hp = hp;
    cfg.hu = hu;
    cfg.bound_all = bound_all;
    cfg.compensate = comp;
    cfg.sign_mode = sign_mode;
    cfg.ubar_mode = ubar_mode;
    nz = 3 * hu;
    nb = bound_all ? nz : 3;
    nf = nz - nb;
    np = 6 + 3 * hp + 3 * hu;
    F = malloc(9 * sizeof(double));
    Mss = malloc(9 * sizeof(double));
    Hr = malloc((size_t)(nb * nb) * sizeof(double));
    Gr = malloc((size_t)(nb * np) * sizeof(double));
    Pz = malloc((size_t)(nf * nb + 1) * sizeof(double));
    Pp = malloc((size_t)(nf * np + 1) * sizeof(double));
    if (read_n(f, F, 9) || read_n(f, Mss, 9) || read_n(f, Hr, nb * nb) || read_n(f, Gr, nb * np) ||
        read_n(f, Pz, nf * nb) || read_n(f, Pp, nf * np) || fscanf(f, "%ld", &N) != 1 || N < 1) {
        fprintf(stderr, "%s: bad data\n", argv[1]);
        return 2;
    }
    X = malloc((size_t)N * 3 * sizeof(double));
    XB = malloc((size_t)N * 3 * (size_t)hp * sizeof(double));
    UR = malloc((size_t)N * 3 * sizeof(double));
    t = malloc((size_t)N * (size_t)rounds * sizeof(double));
    for (i = 0; i < N; ++i)
        if (read_n(f, X + 3 * i, 3) || read_n(f, XB + 3 * hp * i, 3 * hp) ||
            read_n(f, UR + 3 * i, 3)) {
            fprintf(stderr, "%s: bad instance %ld\n", argv[1], i);
            return 2;
        }
    fclose(f);

    for (m = 0; m < 2; ++m) {
        omc_controller *ctrl;
        omc_data data;
        omc_result res;
        void *mem;
        size_t size;
        double overhead, maxerr = 0.0, pass_ns = 0.0;
        long iters = 0, fails = 0;
        cfg.qp.method = m == 0 ? OMQ_METHOD_ACTIVE_SET : OMQ_METHOD_IPM;
        size = omc_calculate_size(&cfg);
        mem = malloc(size);
        if (omc_assign(&cfg, mem, size, &ctrl) != OMC_OK) return 3;
        data.F = F;
        data.Mss = Mss;
        data.Hr = Hr;
        data.Gr = Gr;
        data.Pz = nf ? Pz : NULL;
        data.Pp = nf ? Pp : NULL;
        if (omc_setup(ctrl, &data) != OMC_OK) return 3;
        {   /* clock overhead: median of back-to-back reads */
            double o[1001];
            for (k = 0; k < 1001; ++k) {
                double a = now_ns();
                o[k] = now_ns() - a;
            }
            qsort(o, 1001, sizeof(double), cmp);
            overhead = o[500];
        }
        for (r = 0; r < rounds; ++r) {
            double p0 = now_ns();
            for (i = 0; i < N; ++i) {
                double a = now_ns(), b;
                omc_step(ctrl, X + 3 * i, XB + 3 * hp * i, NULL, &res);
                b = now_ns();
                t[(long)r * N + i] = b - a - overhead;
                if (r == 0) {
                    for (k = 0; k < 3; ++k)
                        if (fabs(res.u[k] - UR[3 * i + k]) > maxerr)
                            maxerr = fabs(res.u[k] - UR[3 * i + k]);
                    iters += res.iterations;
                    fails += res.status != OMC_STATUS_SOLVED;
                }
            }
            pass_ns += now_ns() - p0;
        }
        {   /* whole passes without the per-call clock reads */
            double p0 = now_ns();
            for (r = 0; r < rounds; ++r)
                for (i = 0; i < N; ++i) omc_step(ctrl, X + 3 * i, XB + 3 * hp * i, NULL, &res);
            pass_ns = (now_ns() - p0) / ((double)rounds * (double)N);
        }
        qsort(t, (size_t)(N * rounds), sizeof(double), cmp);
        printf("{\"solver\": \"omnimpc-c%s\", \"median_ns\": %.2f, \"p99_ns\": %.2f, "
               "\"mean_pass_ns\": %.2f, \"max_err\": %.3e, \"iterations\": %ld, "
               "\"not_solved\": %ld, \"instances\": %ld}\n",
               m == 0 ? "" : " (ipm)", t[(N * rounds) / 2], t[(long)(0.99 * (double)(N * rounds))],
               pass_ns, maxerr, iters, fails, N);
        free(mem);
    }
    free(F); free(Mss); free(Hr); free(Gr); free(Pz); free(Pp); free(X); free(XB); free(UR); free(t);
    return 0;
}
