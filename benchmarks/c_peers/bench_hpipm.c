/*
 * bench_hpipm.c - HPIPM's dense QP IPM (d_dense_qp_*) timed from C on the
 * instances of benchmarks/bench.py, the way an MPC loop uses it: dim, qp, sol,
 * arg and workspace created once (one malloc each), H and idxb set once, then
 * per step set g, lb, ub, solve, read v.  The timed region is exactly that
 * (g and the bounds themselves are computed beforehand, as for the Python peers).
 *
 *   bench_hpipm DATA_FILE [ROUNDS] [CONFIG ...]
 *
 * CONFIG = MODE[:TOL[:WARM]]: MODE one of speed_abs, speed, balance, robust
 * (d_dense_qp_ipm_arg_set_default), TOL sets tol_stat = tol_eq = tol_ineq =
 * tol_comp (else the mode's defaults), WARM the arg's warm_start (0: none,
 * 1: primal from the previous step, 2: primal and dual; here 1 fails on 16 of
 * the instances with errors of volts, so the defaults use 0).  Default configs:
 * see DEFAULT_CONFIGS.  One JSON line per config on stdout, times in ns,
 * max_err in V; iterations = IPM iterations over one pass.
 */
#include "peers_common.h"

#include <hpipm_d_dense_qp.h>
#include <hpipm_d_dense_qp_dim.h>
#include <hpipm_d_dense_qp_ipm.h>
#include <hpipm_d_dense_qp_sol.h>

/* The three relative-form modes at their own tolerances (each reaches max_err <= 1e-6 V
 * here), SPEED tightened to 1e-12, and the fastest one: SPEED_ABS with its tolerances set
 * to 1e-10.  At its own defaults (tol_comp 1e-8, residuals unchecked) SPEED_ABS misses
 * 1e-6 V (max_err 2.0e-6 V); at 1e-12 it hits iter_max 15 on 6 instances (errors of volts). */
static const char *DEFAULT_CONFIGS[] = {"speed_abs:1e-10", "speed", "balance", "robust",
                                        "speed:1e-12"};

static const char *MODE_NAMES[] = {"speed_abs", "speed", "balance", "robust"};
static const char *MODE_ENUM[] = {"SPEED_ABS", "SPEED", "BALANCE", "ROBUST"};

static int parse_config(const char *s, int *mode, double *tol, int *warm)
{
    char name[32];
    size_t n = strcspn(s, ":");
    int m;
    if (n >= sizeof(name)) return -1;
    memcpy(name, s, n);
    name[n] = 0;
    *mode = -1;
    for (m = 0; m < 4; ++m)
        if (!strcmp(name, MODE_NAMES[m])) *mode = m;
    *tol = 0.0;
    *warm = 0;
    if (s[n] == ':') {
        char *end;
        *tol = strtod(s + n + 1, &end);
        if (*end == ':') *warm = atoi(end + 1);
        else if (*end) return -1;
    }
    return *mode < 0 ? -1 : 0;
}

static void *mem[5]; /* the five HPIPM memory blocks of one config, freed after it */
static int n_mem;

static void *alloc(hpipm_size_t n)
{
    void *p = calloc(1, (size_t)n + 64);
    if (!p) {
        fprintf(stderr, "bench_hpipm: out of memory\n");
        exit(3);
    }
    return mem[n_mem++] = p;
}

static int run(const peers_data *d, int rounds, const char *config)
{
    int mode, warm, nb = d->nb, r, i, *idxb;
    double tol, overhead, maxerr = 0.0, pass_ns, *t, *H, z[64];
    long k, N = d->N, iters = 0, fails = 0;
    struct d_dense_qp_dim dim;
    struct d_dense_qp qp;
    struct d_dense_qp_sol sol;
    struct d_dense_qp_ipm_arg arg;
    struct d_dense_qp_ipm_ws ws;
    char solver[96], settings[512], tol_txt[32];
    if (parse_config(config, &mode, &tol, &warm)) {
        fprintf(stderr, "bench_hpipm: bad config '%s' (MODE[:TOL[:WARM]])\n", config);
        return 2;
    }
    /* set up once */
    d_dense_qp_dim_create(&dim, alloc(d_dense_qp_dim_memsize()));
    d_dense_qp_dim_set_all(nb, 0, nb, 0, 0, 0, &dim);
    d_dense_qp_create(&dim, &qp, alloc(d_dense_qp_memsize(&dim)));
    d_dense_qp_sol_create(&dim, &sol, alloc(d_dense_qp_sol_memsize(&dim)));
    d_dense_qp_ipm_arg_create(&dim, &arg, alloc(d_dense_qp_ipm_arg_memsize(&dim)));
    d_dense_qp_ipm_arg_set_default((enum hpipm_mode)mode, &arg);
    if (tol > 0.0) {
        d_dense_qp_ipm_arg_set_tol_stat(&tol, &arg);
        d_dense_qp_ipm_arg_set_tol_eq(&tol, &arg);
        d_dense_qp_ipm_arg_set_tol_ineq(&tol, &arg);
        d_dense_qp_ipm_arg_set_tol_comp(&tol, &arg);
    }
    d_dense_qp_ipm_arg_set_warm_start(&warm, &arg);
    d_dense_qp_ipm_ws_create(&dim, &arg, &ws, alloc(d_dense_qp_ipm_ws_memsize(&dim, &arg)));
    H = (double *)malloc((size_t)(nb * nb) * sizeof(double));
    idxb = (int *)malloc((size_t)nb * sizeof(int));
    for (i = 0; i < nb * nb; ++i) H[i] = d->Hr[(i % nb) * nb + i / nb]; /* column-major */
    for (i = 0; i < nb; ++i) idxb[i] = i;
    d_dense_qp_set_H(H, &qp);
    d_dense_qp_set_idxb(idxb, &qp);
    d_dense_qp_set_g(d->g, &qp);
    d_dense_qp_set_lb(d->lb, &qp);
    d_dense_qp_set_ub(d->ub, &qp);
    t = (double *)malloc((size_t)N * (size_t)rounds * sizeof(double));
    overhead = peers_timer_overhead();
    for (r = 0; r < rounds; ++r)
        for (k = 0; k < N; ++k) {
            double a = peers_now_ns(), b;
            int st, it;
            d_dense_qp_set_g(d->g + k * nb, &qp);
            d_dense_qp_set_lb(d->lb + k * nb, &qp);
            d_dense_qp_set_ub(d->ub + k * nb, &qp);
            d_dense_qp_ipm_solve(&qp, &sol, &arg, &ws);
            d_dense_qp_sol_get_v(&sol, z);
            b = peers_now_ns();
            t[(long)r * N + k] = b - a - overhead;
            { /* checked every round (outside the timer): warm starts make rounds differ */
                double e = peers_err(d, k, z);
                if (!(e <= maxerr)) maxerr = e;
            }
            if (r == 0) {
                d_dense_qp_ipm_get_status(&ws, &st);
                d_dense_qp_ipm_get_iter(&ws, &it);
                iters += it;
                fails += st != SUCCESS;
            }
        }
    { /* whole passes without the per-call clock reads */
        double p0 = peers_now_ns();
        for (r = 0; r < rounds; ++r)
            for (k = 0; k < N; ++k) {
                d_dense_qp_set_g(d->g + k * nb, &qp);
                d_dense_qp_set_lb(d->lb + k * nb, &qp);
                d_dense_qp_set_ub(d->ub + k * nb, &qp);
                d_dense_qp_ipm_solve(&qp, &sol, &arg, &ws);
                d_dense_qp_sol_get_v(&sol, z);
            }
        pass_ns = (peers_now_ns() - p0) / ((double)rounds * (double)N);
    }
    snprintf(tol_txt, sizeof(tol_txt), ", tol %.0e", tol);
    snprintf(solver, sizeof(solver), "hpipm (dense, %s%s%s, C)", MODE_ENUM[mode],
             tol > 0.0 ? tol_txt : "", warm ? ", warm start" : "");
    snprintf(settings, sizeof(settings),
             "d_dense_qp_ipm, nv=nb=%d, mode %s, tol_stat %.0e, tol_eq %.0e, tol_ineq %.0e, "
             "tol_comp %.0e, iter_max %d, mu0 %.0e, alpha_min %.0e, reg_prim %.0e, "
             "pred_corr %d, cond_pred_corr %d, warm_start %d, abs_form %d, split_step %d; "
             "memory once, per step set g/lb/ub + solve + get v",
             nb, MODE_ENUM[mode], arg.res_g_max, arg.res_b_max, arg.res_d_max, arg.res_m_max,
             arg.iter_max, arg.mu0, arg.alpha_min, arg.reg_prim, arg.pred_corr,
             arg.cond_pred_corr, arg.warm_start, arg.abs_form, arg.split_step);
    peers_print(solver, t, (long)rounds * N, pass_ns, maxerr, iters, fails, N, settings);
    free(t);
    free(H);
    free(idxb);
    while (n_mem) free(mem[--n_mem]);
    return 0;
}

int main(int argc, char **argv)
{
    peers_data d;
    int rounds, c, rc;
    if (argc < 2) {
        fprintf(stderr, "usage: %s DATA_FILE [ROUNDS] [MODE[:TOL[:WARM]] ...]\n", argv[0]);
        return 2;
    }
    rounds = argc > 2 ? atoi(argv[2]) : 5;
    if (rounds < 1) rounds = 1;
    if ((rc = peers_load(argv[1], &d))) return rc;
    if (d.nb > 64) {
        fprintf(stderr, "bench_hpipm: nb = %d > 64\n", d.nb);
        return 2;
    }
    if (argc > 3) {
        for (c = 3; c < argc; ++c)
            if ((rc = run(&d, rounds, argv[c]))) return rc;
    } else {
        for (c = 0; c < (int)(sizeof(DEFAULT_CONFIGS) / sizeof(*DEFAULT_CONFIGS)); ++c)
            if ((rc = run(&d, rounds, DEFAULT_CONFIGS[c]))) return rc;
    }
    return 0;
}
