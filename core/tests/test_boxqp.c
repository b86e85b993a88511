/*
 * test_boxqp.c - tests for the box-constrained QP solver (omnimpc/boxqp.h).
 *
 * Random QPs with a known solution by construction (as in DAQP's tests):
 * H = U diag(eigs) U' with a random orthogonal U (Householder reflections)
 * and log-spaced eigenvalues for a chosen condition number; z*, an active
 * pattern and multipliers y* are drawn, the bounds are made consistent with
 * them and g = y* - H z*.  Both methods must return z* and y*.
 */
#include "omnimpc/boxqp.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "testkit.h"

/* ---------------------------------------------------------------- problems */
#define NM OMQ_NMAX

enum { P_FREE = 0, P_LOWER = 1, P_UPPER = 2, P_FIXED = 3 };

typedef struct {
    int n;
    double cond;
    double H[NM * NM], g[NM], lb[NM], ub[NM], zs[NM], ys[NM];
    int pat[NM];
    int strict[NM]; /* y* is determined (strict complementarity) */
} prob;

typedef struct {
    double p_low, p_up, p_fix; /* probabilities of the patterns (rest free) */
    double p_degen;            /* active bound with y* = 0 */
    double p_inf;              /* an inactive side is infinite */
} gen_opts;

/* H = U diag(eigs) U', eigenvalues log-spaced in [cond^-1/2, cond^1/2]. */
static void make_H(int n, double cond, double *H)
{
    static double U[NM * NM], v[NM], e[NM];
    int i, j, k, r;
    for (i = 0; i < n * n; ++i) U[i] = 0.0;
    for (i = 0; i < n; ++i) U[i * n + i] = 1.0;
    for (r = 0; r < n; ++r) { /* U <- U (I - 2 v v' / v'v) */
        double vv = 0.0;
        for (i = 0; i < n; ++i) {
            v[i] = uni(-1.0, 1.0);
            vv += v[i] * v[i];
        }
        for (i = 0; i < n; ++i) {
            double uv = 0.0;
            for (k = 0; k < n; ++k) uv += U[i * n + k] * v[k];
            uv *= 2.0 / vv;
            for (k = 0; k < n; ++k) U[i * n + k] -= uv * v[k];
        }
    }
    for (i = 0; i < n; ++i)
        e[i] = (n == 1) ? 1.0 : pow(cond, (double)i / (double)(n - 1) - 0.5);
    for (i = 0; i < n; ++i)
        for (j = 0; j <= i; ++j) {
            double h = 0.0;
            for (k = 0; k < n; ++k) h += U[i * n + k] * e[k] * U[j * n + k];
            H[i * n + j] = H[j * n + i] = h;
        }
}

static void gen(prob *p, int n, double cond, const gen_opts *o)
{
    int i, j;
    p->n = n;
    p->cond = cond;
    make_H(n, cond, p->H);
    for (i = 0; i < n; ++i) {
        const double r = urand(), z = uni(-1.0, 1.0);
        int pt = P_FREE;
        if (r < o->p_fix)
            pt = P_FIXED;
        else if (r < o->p_fix + o->p_low)
            pt = P_LOWER;
        else if (r < o->p_fix + o->p_low + o->p_up)
            pt = P_UPPER;
        p->pat[i] = pt;
        p->zs[i] = z;
        p->strict[i] = 1;
        p->lb[i] = z - uni(0.1, 1.0);
        p->ub[i] = z + uni(0.1, 1.0);
        p->ys[i] = 0.0;
        switch (pt) {
        case P_FREE:
            if (urand() < o->p_inf) p->lb[i] = -INFINITY;
            if (urand() < o->p_inf) p->ub[i] = INFINITY;
            break;
        case P_LOWER:
            p->lb[i] = z;
            p->ys[i] = uni(0.1, 1.0);
            if (urand() < o->p_inf) p->ub[i] = INFINITY;
            break;
        case P_UPPER:
            p->ub[i] = z;
            p->ys[i] = -uni(0.1, 1.0);
            if (urand() < o->p_inf) p->lb[i] = -INFINITY;
            break;
        default:
            p->lb[i] = p->ub[i] = z;
            p->ys[i] = uni(-1.0, 1.0);
            break;
        }
        if ((pt == P_LOWER || pt == P_UPPER) && urand() < o->p_degen) {
            p->ys[i] = 0.0;
            p->strict[i] = 0;
        }
    }
    for (i = 0; i < n; ++i) { /* g = y* - H z*  (so H z* + g - y* = 0) */
        double hz = 0.0;
        for (j = 0; j < n; ++j) hz += p->H[i * n + j] * p->zs[j];
        p->g[i] = p->ys[i] - hz;
    }
}

/* ---------------------------------------------------------------- solver */
static double mem[24576]; /* double: 8-byte aligned; >= omq_calculate_size(48) */

static omq_solver *make_solver(int n, const double *H, int method, int max_iter)
{
    omq_solver *s = NULL;
    omq_settings st;
    int e = omq_assign(n, mem, sizeof(mem), &s);
    CHECK(e == OMQ_OK);
    if (e != OMQ_OK) return NULL;
    omq_default_settings(&st);
    st.method = method;
    if (max_iter > 0) st.max_iter = max_iter;
    e = omq_setup(s, H, &st);
    CHECK(e == OMQ_OK);
    return e == OMQ_OK ? s : NULL;
}

static double max_err[2][4];  /* [method][cond index] |z - z*|_inf, max */
static double max_yerr[2][4]; /* |y - y*|_inf where strict, max */

/* z tolerance: 1e-8 for cond <= 1, 1e-9 * cond otherwise - what an IPM that
 * stops at mu ~ tol can promise (free variables are off by ~ cond * mu).
 * With the polish both methods are at rounding level; that is checked
 * separately (1e-12 * cond, seen ~1e-16 * cond). */
static double ztol(double cond) { return cond > 1.0 ? 1e-9 * cond : 1e-8; }

static int cond_index(double cond)
{
    return cond < 10.0 ? 0 : cond < 1e3 ? 1 : cond < 1e5 ? 2 : 3;
}

/* Solve p with the method, check against the known solution.  Returns the
 * iteration count (or -1 if the solve failed). */
static int solve_check(const prob *p, int method)
{
    const int n = p->n;
    double z[NM], y[NM], ez = 0.0, ey = 0.0, gs = 0.0;
    omq_info info;
    int i, st, ok = 1;
    omq_solver *s = make_solver(n, p->H, method, 0);
    if (s == NULL) return -1;
    st = omq_solve(s, p->g, p->lb, p->ub, z, y, &info);
    CHECK(st == OMQ_SOLVED);
    CHECK(info.status == st);
    for (i = 0; i < n; ++i) {
        const double e = fabs(z[i] - p->zs[i]);
        if (e > ez || e != e) ez = e;
        if (p->strict[i]) {
            const double f = fabs(y[i] - p->ys[i]);
            if (f > ey || f != f) ey = f;
        }
        gs = fabs(p->g[i]) > gs ? fabs(p->g[i]) : gs;
        if (!(z[i] >= p->lb[i] && z[i] <= p->ub[i])) ok = 0;
    }
    CHECK(ok);
    CHECK(ez <= ztol(p->cond));
    CHECK(ez <= 1e-12 * (p->cond > 1.0 ? p->cond : 1.0));
    CHECK(ey <= ztol(p->cond) * (1.0 + sqrt(p->cond)));
    CHECK(info.prim_res == 0.0);
    CHECK(info.dual_res <= 1e-9 * (1.0 + gs));
    CHECK(info.gap <= 1e-9 * (1.0 + gs));
    if (ez > ztol(p->cond) || st != OMQ_SOLVED)
        printf("  (method %d n %d cond %g: status %s, |z-z*| %.3g, |y-y*| %.3g, it %d)\n", method, n,
               p->cond, omq_status_string(st), ez, ey, info.iterations);
    {
        const int c = cond_index(p->cond);
        if (ez > max_err[method][c]) max_err[method][c] = ez;
        if (ey > max_yerr[method][c]) max_yerr[method][c] = ey;
    }
    return st == OMQ_SOLVED ? info.iterations : -1;
}

/* ---------------------------------------------------------------- tests */
static const double conds[4] = {1.0, 1e2, 1e4, 1e6};
static const int sizes[5] = {1, 3, 9, 24, 48};

static void test_known_solutions(void)
{
    static prob p;
    const gen_opts none = {0.0, 0.0, 0.0, 0.0, 0.0};
    const gen_opts mixed = {0.3, 0.3, 0.0, 0.0, 0.0};
    const gen_opts lower = {1.0, 0.0, 0.0, 0.0, 0.0};
    const gen_opts upper = {0.0, 1.0, 0.0, 0.0, 0.0};
    const gen_opts allmix = {0.5, 0.5, 0.0, 0.0, 0.0};
    const gen_opts degen = {0.3, 0.3, 0.0, 0.5, 0.0};
    const gen_opts fixed = {0.2, 0.2, 0.3, 0.0, 0.0};
    const gen_opts onesided = {0.3, 0.3, 0.0, 0.0, 0.5};
    const gen_opts unbounded = {0.0, 0.0, 0.0, 0.0, 1.0};
    const gen_opts *cases[9];
    const char *names[9] = {"none active", "mixed", "all lower", "all upper", "all active mixed",
                            "degenerate", "fixed", "one-sided/inf", "no finite bounds"};
    int c, ni, k, rep, m;
    cases[0] = &none;
    cases[1] = &mixed;
    cases[2] = &lower;
    cases[3] = &upper;
    cases[4] = &allmix;
    cases[5] = &degen;
    cases[6] = &fixed;
    cases[7] = &onesided;
    cases[8] = &unbounded;
    rng_seed(1);
    for (k = 0; k < 9; ++k) {
        int before = n_failed, itmax[2] = {0, 0};
        for (ni = 0; ni < 5; ++ni)
            for (c = 0; c < 4; ++c)
                for (rep = 0; rep < 3; ++rep) {
                    gen(&p, sizes[ni], conds[c], cases[k]);
                    for (m = 0; m < 2; ++m) {
                        const int it = solve_check(&p, m);
                        if (it > itmax[m]) itmax[m] = it;
                        if (k == 8) CHECK(it == 0);
                        if (k == 0 && m == OMQ_METHOD_ACTIVE_SET) CHECK(it == 0);
                    }
                }
        printf("known solutions, %-17s: %s (max IPM it %d, max active-set changes %d)\n", names[k],
               n_failed == before ? "ok" : "FAILED", itmax[0], itmax[1]);
    }
    for (m = 0; m < 2; ++m)
        printf("  %s max |z-z*| by cond 1/1e2/1e4/1e6: %.1e %.1e %.1e %.1e;  |y-y*|: %.1e %.1e %.1e %.1e\n",
               m == 0 ? "ipm" : "as ", max_err[m][0], max_err[m][1], max_err[m][2], max_err[m][3],
               max_yerr[m][0], max_yerr[m][1], max_yerr[m][2], max_yerr[m][3]);
}

/* Iteration counts on a fixed seeded set; printed for the log, checked
 * against sane bounds only. */
static void test_iteration_counts(void)
{
    static prob p;
    const gen_opts mixed = {0.3, 0.3, 0.0, 0.1, 0.1};
    int ni, k;
    for (ni = 0; ni < 2; ++ni) {
        const int n = ni == 0 ? 3 : 9;
        long tot[2] = {0, 0};
        int mx[2] = {0, 0};
        rng_seed(1000u + (unsigned)n);
        for (k = 0; k < 200; ++k) {
            const double cond = conds[k % 3]; /* 1, 1e2, 1e4 */
            int it0, it1;
            gen(&p, n, cond, &mixed);
            it0 = solve_check(&p, OMQ_METHOD_IPM);
            it1 = solve_check(&p, OMQ_METHOD_ACTIVE_SET);
            /* sane bounds only: a primal active-set method may add and
             * drop a bound more than once (seen: 8 changes at n = 3) */
            CHECK(it0 >= 0 && it0 <= 25);
            CHECK(it1 >= 0 && it1 <= 3 * n);
            tot[0] += it0;
            tot[1] += it1;
            mx[0] = it0 > mx[0] ? it0 : mx[0];
            mx[1] = it1 > mx[1] ? it1 : mx[1];
        }
        printf("iterations, 200 problems n=%d: IPM total %ld (max %d), active-set changes total %ld "
               "(max %d)\n",
               n, tot[0], mx[0], tot[1], mx[1]);
    }
}

/* Warm start: a slowly drifting g; warm and cold active set agree. */
static void test_warm_start(void)
{
    static prob p;
    const gen_opts mixed = {0.3, 0.3, 0.0, 0.0, 0.0};
    static double mem2[8192];
    omq_solver *sw = NULL, *sc = NULL;
    omq_settings st;
    double g[NM], zw[NM], zc[NM];
    omq_info iw, ic;
    int k, i, n = 9, totw = 0, totc = 0, ok = 1;
    rng_seed(77);
    gen(&p, n, 1e2, &mixed);
    omq_default_settings(&st);
    st.method = OMQ_METHOD_ACTIVE_SET;
    CHECK(omq_assign(n, mem, sizeof(mem), &sw) == OMQ_OK);
    CHECK(omq_assign(n, mem2, sizeof(mem2), &sc) == OMQ_OK);
    if (sw == NULL || sc == NULL) return;
    CHECK(omq_setup(sw, p.H, &st) == OMQ_OK);
    st.warm_start = 0;
    CHECK(omq_setup(sc, p.H, &st) == OMQ_OK);
    for (k = 0; k < 100; ++k) {
        for (i = 0; i < n; ++i) g[i] = p.g[i] + 0.5 * sin(0.1 * k + i);
        CHECK(omq_solve(sw, g, p.lb, p.ub, zw, NULL, &iw) == OMQ_SOLVED);
        CHECK(omq_solve(sc, g, p.lb, p.ub, zc, NULL, &ic) == OMQ_SOLVED);
        for (i = 0; i < n; ++i)
            if (fabs(zw[i] - zc[i]) > 1e-12 * (1.0 + fabs(zc[i]))) ok = 0;
        totw += iw.iterations;
        totc += ic.iterations;
    }
    CHECK(ok);
    printf("warm start, 100 drifting problems n=9: changes warm %d, cold %d\n", totw, totc);
    /* the stored working set must be adjusted when bounds become infinite
     * or fixed */
    {
        double lb[NM], ub[NM];
        for (i = 0; i < n; ++i) {
            lb[i] = p.lb[i];
            ub[i] = p.ub[i];
        }
        for (i = 0; i < n; i += 2) {
            lb[i] = -INFINITY;
            ub[i] = INFINITY;
        }
        lb[1] = ub[1] = p.zs[1];
        for (k = 0; k < 3; ++k) {
            ok = 1;
            CHECK(omq_solve(sw, g, k == 1 ? lb : p.lb, k == 1 ? ub : p.ub, zw, NULL, &iw) ==
                  OMQ_SOLVED);
            CHECK(omq_solve(sc, g, k == 1 ? lb : p.lb, k == 1 ? ub : p.ub, zc, NULL, &ic) ==
                  OMQ_SOLVED);
            for (i = 0; i < n; ++i)
                if (fabs(zw[i] - zc[i]) > 1e-12 * (1.0 + fabs(zc[i]))) ok = 0;
            CHECK(ok);
        }
    }
}

static void test_errors(void)
{
    static prob p;
    const gen_opts mixed = {0.3, 0.3, 0.0, 0.0, 0.0};
    omq_solver *s = NULL;
    omq_settings st;
    omq_info info;
    double H[NM * NM], g[NM], lb[NM], ub[NM], z[NM], y[NM];
    int i, n = 3, ok;

    /* sizes, memory */
    CHECK(omq_calculate_size(0) == 0);
    CHECK(omq_calculate_size(OMQ_NMAX + 1) == 0);
    CHECK(omq_calculate_size(OMQ_NMAX) <= sizeof(mem));
    CHECK(omq_calculate_size(1) > 0 && omq_calculate_size(1) % 8 == 0);
    CHECK(omq_assign(0, mem, sizeof(mem), &s) == OMQ_ERR_DIMENSION);
    CHECK(omq_assign(OMQ_NMAX + 1, mem, sizeof(mem), &s) == OMQ_ERR_DIMENSION);
    CHECK(omq_assign(3, NULL, sizeof(mem), &s) == OMQ_ERR_MEMORY);
    CHECK(omq_assign(3, mem, omq_calculate_size(3) - 1, &s) == OMQ_ERR_MEMORY);
    CHECK(omq_assign(3, (char *)mem + 4, sizeof(mem) - 8, &s) == OMQ_ERR_MEMORY);
    CHECK(omq_assign(3, mem, sizeof(mem), NULL) == OMQ_ERR_NULL);
    CHECK(omq_assign(3, mem, omq_calculate_size(3), &s) == OMQ_OK && s != NULL);

    /* settings */
    rng_seed(5);
    gen(&p, n, 10.0, &mixed);
    omq_default_settings(&st);
    CHECK(st.method == OMQ_METHOD_IPM && st.max_iter == 50 && st.tol == 1e-10 && st.tau == 0.995 &&
          st.warm_start == 1);
    st.max_iter = 0;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    st.max_iter = OMQ_MAX_ITER_LIMIT + 1;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    omq_default_settings(&st);
    st.tol = 0.0;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    st.tol = 1.0;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    st.tol = NAN;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    omq_default_settings(&st);
    st.tau = 1.0;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    st.tau = 0.0;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    omq_default_settings(&st);
    st.method = 7;
    CHECK(omq_setup(s, p.H, &st) == OMQ_ERR_SETTINGS);
    CHECK(omq_setup(NULL, p.H, NULL) == OMQ_ERR_NULL);
    CHECK(omq_setup(s, NULL, NULL) == OMQ_ERR_NULL);
    /* solve before a successful setup */
    CHECK(omq_solve(s, p.g, p.lb, p.ub, z, y, &info) == OMQ_INVALID_INPUT);
    CHECK(info.status == OMQ_INVALID_INPUT);
    omq_default_settings(&st);
    st.max_iter = OMQ_MAX_ITER_LIMIT; /* the limit itself is allowed */
    CHECK(omq_setup(s, p.H, &st) == OMQ_OK);

    /* H: not PD, not symmetric, not finite */
    memcpy(H, p.H, sizeof(double) * (size_t)(n * n));
    H[0] = -H[0];
    CHECK(omq_setup(s, H, NULL) == OMQ_ERR_NOT_PD);
    memcpy(H, p.H, sizeof(double) * (size_t)(n * n));
    for (i = 0; i < n * n; ++i) H[i] = 0.0;
    H[0] = 1.0;
    H[4] = 1.0; /* singular */
    CHECK(omq_setup(s, H, NULL) == OMQ_ERR_NOT_PD);
    memcpy(H, p.H, sizeof(double) * (size_t)(n * n));
    H[1] += 1e-6;
    CHECK(omq_setup(s, H, NULL) == OMQ_ERR_NOT_PD);
    memcpy(H, p.H, sizeof(double) * (size_t)(n * n));
    H[1] *= 1.0 + 1e-15; /* within the symmetry tolerance */
    CHECK(omq_setup(s, H, NULL) == OMQ_OK);
    H[5] = NAN;
    CHECK(omq_setup(s, H, NULL) == OMQ_ERR_NOT_PD);
    H[5] = INFINITY;
    CHECK(omq_setup(s, H, NULL) == OMQ_ERR_NOT_PD);
    /* a failed setup keeps the previous one */
    CHECK(omq_solve(s, p.g, p.lb, p.ub, z, y, &info) == OMQ_SOLVED);

    /* bad solve inputs: z is still finite and inside the finite bounds */
    CHECK(omq_setup(s, p.H, NULL) == OMQ_OK);
    memcpy(g, p.g, sizeof(g[0]) * (size_t)n);
    memcpy(lb, p.lb, sizeof(lb[0]) * (size_t)n);
    memcpy(ub, p.ub, sizeof(ub[0]) * (size_t)n);
    g[1] = NAN;
    CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);
    CHECK(info.status == OMQ_INVALID_INPUT && info.iterations == 0);
    ok = 1;
    for (i = 0; i < n; ++i) ok &= isfinite(z[i]) && z[i] >= lb[i] && z[i] <= ub[i] && y[i] == 0.0;
    CHECK(ok);
    g[1] = INFINITY;
    CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);
    g[1] = p.g[1];
    lb[0] = NAN;
    CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);
    lb[0] = INFINITY;
    CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);
    lb[0] = p.lb[0];
    ub[2] = -INFINITY;
    CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);
    ok = 1;
    for (i = 0; i < n; ++i) ok &= isfinite(z[i]);
    CHECK(ok);
    ub[2] = NAN;
    CHECK(omq_solve(s, g, lb, ub, z, NULL, NULL) == OMQ_INVALID_INPUT);
    ub[2] = lb[2] - 1.0; /* lb > ub */
    CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_INFEASIBLE);
    CHECK(info.status == OMQ_INFEASIBLE && info.prim_res > 0.0);
    ok = 1;
    for (i = 0; i < n; ++i) ok &= isfinite(z[i]);
    CHECK(ok);
    CHECK(omq_solve(s, NULL, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);
    CHECK(omq_solve(s, g, NULL, ub, z, y, &info) == OMQ_INVALID_INPUT);
    CHECK(omq_solve(s, g, lb, ub, NULL, y, &info) == OMQ_INVALID_INPUT);
    CHECK(omq_solve(NULL, g, lb, ub, z, y, &info) == OMQ_INVALID_INPUT);

    /* overflowing unconstrained minimiser: z stays finite */
    for (i = 0; i < n * n; ++i) H[i] = 0.0;
    for (i = 0; i < n; ++i) {
        H[i * n + i] = 1e-300;
        g[i] = 1e300;
        lb[i] = -INFINITY;
        ub[i] = INFINITY;
    }
    for (i = 0; i < 2; ++i) {
        int k, st2;
        omq_default_settings(&st);
        st.method = i;
        CHECK(omq_setup(s, H, &st) == OMQ_OK);
        st2 = omq_solve(s, g, lb, ub, z, y, &info);
        CHECK(st2 == OMQ_NUMERICAL);
        ok = 1;
        for (k = 0; k < n; ++k) ok &= isfinite(z[k]) && isfinite(y[k]);
        CHECK(ok);
    }

    /* strings */
    CHECK(strcmp(omq_status_string(OMQ_SOLVED), "solved") == 0);
    CHECK(strcmp(omq_status_string(OMQ_MAX_ITER), "max_iter") == 0);
    CHECK(strcmp(omq_status_string(OMQ_INFEASIBLE), "infeasible") == 0);
    CHECK(strcmp(omq_status_string(OMQ_NUMERICAL), "numerical") == 0);
    CHECK(strcmp(omq_status_string(OMQ_INVALID_INPUT), "invalid_input") == 0);
    CHECK(omq_status_string(99) != NULL);
    CHECK(strcmp(omq_error_string(OMQ_OK), "ok") == 0);
    CHECK(strcmp(omq_error_string(OMQ_ERR_DIMENSION), "dimension") == 0);
    CHECK(strcmp(omq_error_string(OMQ_ERR_MEMORY), "memory") == 0);
    CHECK(strcmp(omq_error_string(OMQ_ERR_SETTINGS), "settings") == 0);
    CHECK(strcmp(omq_error_string(OMQ_ERR_NOT_PD), "not_pd") == 0);
    CHECK(strcmp(omq_error_string(OMQ_ERR_NULL), "null") == 0);
    CHECK(omq_error_string(-3) != NULL);
}

/* Badly scaled data (H, z and y scaled apart): both methods still exact. */
static void test_scaling(void)
{
    static prob p;
    const gen_opts mixed = {0.3, 0.3, 0.05, 0.1, 0.1};
    static const double sc[6][3] = {{1e4, 1, 1},  {1e-4, 1, 1}, {1, 1e3, 1},
                                    {1, 1e-3, 1}, {1, 1, 1e4},  {1e3, 1e-3, 1e2}};
    int c, k, i, j, m, before = n_failed;
    long its[2] = {0, 0};
    rng_seed(5);
    for (c = 0; c < 6; ++c)
        for (k = 0; k < 30; ++k) {
            const int n = (k % 2) ? 9 : 3;
            const double sH = sc[c][0], sz = sc[c][1], sy = sc[c][2];
            gen(&p, n, 1e2, &mixed);
            for (i = 0; i < n * n; ++i) p.H[i] *= sH;
            for (i = 0; i < n; ++i) {
                p.zs[i] *= sz;
                p.lb[i] *= sz;
                p.ub[i] *= sz;
                p.ys[i] *= sy;
            }
            for (i = 0; i < n; ++i) {
                double hz = 0.0;
                for (j = 0; j < n; ++j) hz += p.H[i * n + j] * p.zs[j];
                p.g[i] = p.ys[i] - hz;
            }
            for (m = 0; m < 2; ++m) {
                double z[NM], e = 0.0;
                omq_info info;
                omq_solver *s = make_solver(n, p.H, m, 0);
                if (s == NULL) continue;
                CHECK(omq_solve(s, p.g, p.lb, p.ub, z, NULL, &info) == OMQ_SOLVED);
                for (i = 0; i < n; ++i) e = fabs(z[i] - p.zs[i]) > e ? fabs(z[i] - p.zs[i]) : e;
                CHECK(e <= 1e-12 * sz * p.cond);
                its[m] += info.iterations;
            }
        }
    printf("scaled problems (180): %s (IPM iterations %ld, active-set changes %ld)\n",
           n_failed == before ? "ok" : "FAILED", its[0], its[1]);
}

/* IPM with max_iter = 1 on a hard case: MAX_ITER, z finite and in the box. */
static void test_max_iter(void)
{
    static prob p;
    const gen_opts mixed = {0.4, 0.4, 0.0, 0.2, 0.0};
    double z[NM], y[NM];
    omq_info info;
    omq_solver *s;
    int i, ok = 1, st;
    rng_seed(99);
    gen(&p, 24, 1e4, &mixed);
    s = make_solver(24, p.H, OMQ_METHOD_IPM, 1);
    if (s == NULL) return;
    st = omq_solve(s, p.g, p.lb, p.ub, z, y, &info);
    CHECK(st == OMQ_MAX_ITER && info.status == OMQ_MAX_ITER && info.iterations == 1);
    for (i = 0; i < 24; ++i) ok &= isfinite(z[i]) && isfinite(y[i]) && z[i] >= p.lb[i] && z[i] <= p.ub[i];
    CHECK(ok);
    CHECK(info.prim_res == 0.0 && isfinite(info.dual_res) && isfinite(info.obj));
}

/* Small hand-made cases. */
static void test_small(void)
{
    const double H[4] = {2.0, 0.0, 0.0, 1.0};
    const double g[2] = {-4.0, 1.0};
    double lb[2] = {-1.0, 0.0}, ub[2] = {1.0, 1.0}, z[2], y[2];
    omq_info info;
    int m;
    for (m = 0; m < 2; ++m) {
        omq_solver *s = make_solver(2, H, m, 0);
        if (s == NULL) return;
        /* z = (1, 0): x1 at upper (y = -2), x2 at lower (y = 1) */
        CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_SOLVED);
        CHECK(fabs(z[0] - 1.0) < 1e-12 && fabs(z[1]) < 1e-12);
        CHECK(fabs(y[0] + 2.0) < 1e-9 && fabs(y[1] - 1.0) < 1e-9);
        CHECK(fabs(info.obj - (1.0 - 4.0)) < 1e-9);
        /* fixed variable */
        lb[1] = ub[1] = 0.5;
        CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_SOLVED);
        CHECK(fabs(z[0] - 1.0) < 1e-12 && z[1] == 0.5);
        CHECK(fabs(y[1] - 1.5) < 1e-9);
        /* everything fixed */
        lb[0] = ub[0] = -0.25;
        CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_SOLVED);
        CHECK(z[0] == -0.25 && z[1] == 0.5 && info.iterations == 0);
        CHECK(fabs(y[0] - (2.0 * -0.25 - 4.0)) < 1e-12);
        /* only fixed + infinite */
        lb[0] = -INFINITY;
        ub[0] = INFINITY;
        CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_SOLVED);
        CHECK(fabs(z[0] - 2.0) < 1e-12 && z[1] == 0.5 && info.iterations == 0);
        lb[0] = -1.0;
        ub[0] = 1.0;
        lb[1] = 0.0;
        ub[1] = 1.0;
        /* y and info are optional */
        CHECK(omq_solve(s, g, lb, ub, z, NULL, NULL) == OMQ_SOLVED);
        CHECK(fabs(z[0] - 1.0) < 1e-12 && fabs(z[1]) < 1e-12);
        /* unconstrained minimiser inside the box: (2, -1) with wide bounds */
        lb[0] = lb[1] = -10.0;
        ub[0] = ub[1] = 10.0;
        CHECK(omq_solve(s, g, lb, ub, z, y, &info) == OMQ_SOLVED);
        CHECK(fabs(z[0] - 2.0) < 1e-12 && fabs(z[1] + 1.0) < 1e-12);
        CHECK(fabs(y[0]) < 1e-9 && fabs(y[1]) < 1e-9);
        CHECK(m == OMQ_METHOD_IPM || info.iterations == 0);
        lb[0] = -1.0;
        ub[0] = 1.0;
        lb[1] = 0.0;
        ub[1] = 1.0;
    }
}

int main(void)
{
    test_errors();
    test_small();
    test_known_solutions();
    test_iteration_counts();
    test_warm_start();
    test_scaling();
    test_max_iter();
    printf("test_boxqp: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
