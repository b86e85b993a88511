/*
 * boxqp.c - dense, small, box-constrained convex QP (see omnimpc/boxqp.h).
 *
 *     minimise 1/2 z'Hz + g'z   s.t.   lb <= z <= ub
 *
 *  - OMQ_METHOD_IPM: the paper's primal-dual interior point method,
 *    eqs. (24)-(29): finite bounds as inequality rows with slacks, log
 *    barrier, Newton steps on (z, s, y) reduced to (H + D) dz = r, fraction
 *    to the boundary with separate primal / dual lengths, Mehrotra
 *    predictor-corrector for mu.  Polish (not in the paper): once mu is
 *    small the equality-constrained QP on the active set the IPM points at
 *    is solved exactly and returned if it satisfies the KKT conditions to
 *    tol; after IPM convergence the polish is a crossover into the
 *    active-set iterations below.  Both make the result exact.
 *  - OMQ_METHOD_ACTIVE_SET: primal active-set method (exact).
 *
 * Linear algebra: LDL' (no square roots) with reciprocal pivots stored, so
 * the solves are division-free.  No allocation, no I/O.
 *
 * One method only (an exported controller carries the solver it was exported
 * with, omnimpc export): -DOMQ_ONLY_ACTIVE_SET leaves the interior point out,
 * -DOMQ_ONLY_IPM the active-set solve (the IPM's polish keeps the active-set
 * iterations it uses); omq_setup then refuses the other method
 * (OMQ_ERR_SETTINGS).
 */
#include "omnimpc/boxqp.h"

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#if defined(OMQ_ONLY_ACTIVE_SET) && defined(OMQ_ONLY_IPM)
#error "OMQ_ONLY_ACTIVE_SET and OMQ_ONLY_IPM: choose one method"
#endif
#if defined(OMQ_ONLY_ACTIVE_SET)
#define OMQ_HAVE_IPM 0
#define OMQ_HAVE_AS 1
#elif defined(OMQ_ONLY_IPM)
#define OMQ_HAVE_IPM 1
#define OMQ_HAVE_AS 0
#else
#define OMQ_HAVE_IPM 1
#define OMQ_HAVE_AS 1
#endif

/* Working-set states (active set method and polish). */
enum { W_FREE = 0, W_LOWER = 1, W_UPPER = 2, W_FIXED = 3 };

#define OMQ_ALIGN 8u
/* n <= TABLE_NMAX: H_FF^-1 of every free set F is computed at setup (2^n
 * small matrices), so an active-set step is a mat-vec, not a factorisation. */
#define TABLE_NMAX 4
/* Active set: a multiplier counts as negative below -AS_DTOL * scale;
 * omq_setup: H is asymmetric beyond SYM_TOL * max |H_ij|.  Relative to the
 * precision of omc_real (README "Export": the float build). */
#ifdef OMC_FLOAT
#define AS_DTOL 1e-5f
#define SYM_TOL 1e-6f
#else
#define AS_DTOL 1e-12
#define SYM_TOL 1e-12
#endif
/* IPM start point: fraction of the box width (or of 1 + distance) by which
 * -H^-1 g is pulled inside; start multipliers y = max(+-grad, 0) +
 * IPM_Y0 (1 + |grad|).  Tuned on the random problems of the tests. */
#define IPM_THETA OMC_R(0.1)
#define IPM_Y0 OMC_R(0.1)
/* IPM: try the polish as soon as mu <= OMQ_IPM_POLISH_MU * (1 + max(|g|,|Hz|))
 * (once per guessed active set); 0 = only after convergence. */
#ifndef OMQ_IPM_POLISH_MU
#define OMQ_IPM_POLISH_MU OMC_R(1e-2)
#endif

struct omq_solver {
    int n;
    int ready;      /* omq_setup succeeded at least once */
    int ws_valid;   /* ws holds the working set of the last active-set solve */
    omq_settings set;
    /* depend on H only */
    omc_real *H;      /* n x n, symmetrised */
    omc_real *L;      /* LDL' of H: strict lower = L, diagonal = 1/d (gives H^-1) */
    omc_real *Hinv;   /* n x n */
    omc_real *Tinv;   /* n <= TABLE_NMAX: 2^n blocks of n x n, H_FF^-1 packed (F = bit mask) */
    /* work, n x n */
    omc_real *M;
    /* work, n */
    omc_real *zu, *gr, *zc, *yv, *t1, *t2, *q, *dz, *D;
    /* IPM, n each: slacks, multipliers, inverse slacks, residuals, steps
     * (l = lower row, u = upper row, a = affine) */
    omc_real *sl, *su, *yl, *yu, *il, *iu, *rpl, *rpu, *rd;
    omc_real *dsl, *dsu, *dyl, *dyu, *dsla, *dsua, *dyla, *dyua;
    int *kd;        /* n: IPM kind of each variable (K_LOW | K_UP, or K_FIXED) */
    int *vi;        /* n: IPM non-fixed variables */
    int *ws2;       /* n: last rejected polish set */
    int *fidx;      /* n: free variables of an equality subproblem */
    int *ws;        /* n: active-set working set (persists for warm start) */
    int *wk;        /* n: polish working set */
};

/* ------------------------------------------------------------------------ */
/* layout                                                                    */

static size_t align_up(size_t x) { return (x + (OMQ_ALIGN - 1u)) & ~(size_t)(OMQ_ALIGN - 1u); }

static size_t layout(int n, char *base, omq_solver *S)
{
    const size_t nn = (size_t)n * (size_t)n, nv = (size_t)n;
    size_t off = align_up(sizeof(struct omq_solver));
#define TAKE_D(ptr, cnt)                                                        \
    do {                                                                        \
        if (S) S->ptr = (omc_real *)(void *)(base + off);                          \
        off += (cnt) * sizeof(omc_real);                                          \
    } while (0)
#define TAKE_I(ptr, cnt)                                                        \
    do {                                                                        \
        if (S) S->ptr = (int *)(void *)(base + off);                             \
        off += align_up((cnt) * sizeof(int));                                   \
    } while (0)
    TAKE_D(H, nn);
    TAKE_D(L, nn);
    TAKE_D(Hinv, nn);
    if (n <= TABLE_NMAX) {
        TAKE_D(Tinv, ((size_t)1 << n) * nn);
    } else if (S) {
        S->Tinv = NULL;
    }
    TAKE_D(M, nn);
    TAKE_D(zu, nv);
    TAKE_D(gr, nv);
    TAKE_D(zc, nv);
    TAKE_D(yv, nv);
    TAKE_D(t1, nv);
    TAKE_D(t2, nv);
    TAKE_D(q, nv);
    TAKE_D(dz, nv);
    TAKE_D(D, nv);
    TAKE_D(sl, nv);
    TAKE_D(su, nv);
    TAKE_D(yl, nv);
    TAKE_D(yu, nv);
    TAKE_D(il, nv);
    TAKE_D(iu, nv);
    TAKE_D(rpl, nv);
    TAKE_D(rpu, nv);
    TAKE_D(rd, nv);
    TAKE_D(dsl, nv);
    TAKE_D(dsu, nv);
    TAKE_D(dyl, nv);
    TAKE_D(dyu, nv);
    TAKE_D(dsla, nv);
    TAKE_D(dsua, nv);
    TAKE_D(dyla, nv);
    TAKE_D(dyua, nv);
    TAKE_I(kd, nv);
    TAKE_I(vi, nv);
    TAKE_I(fidx, nv);
    TAKE_I(ws, nv);
    TAKE_I(wk, nv);
    TAKE_I(ws2, nv);
#undef TAKE_D
#undef TAKE_I
    return off;
}

void omq_default_settings(omq_settings *settings)
{
    if (settings == NULL) return;
    settings->method = OMQ_METHOD_IPM;
    settings->max_iter = OMQ_DEFAULT_MAX_ITER;
    settings->tol = OMQ_DEFAULT_TOL;
    settings->tau = OMQ_DEFAULT_TAU;
    settings->warm_start = OMQ_DEFAULT_WARM_START;
    settings->polish = OMQ_DEFAULT_POLISH;
}

size_t omq_calculate_size(int n)
{
    if (n < 1 || n > OMQ_NMAX) return 0;
    return layout(n, NULL, NULL);
}

int omq_assign(int n, void *memory, size_t size, omq_solver **solver)
{
    omq_solver *S;
    if (n < 1 || n > OMQ_NMAX) return OMQ_ERR_DIMENSION;
    if (solver == NULL) return OMQ_ERR_NULL;
    *solver = NULL;
    if (memory == NULL || size < layout(n, NULL, NULL) || ((size_t)memory & (OMQ_ALIGN - 1u)) != 0)
        return OMQ_ERR_MEMORY;
    S = (omq_solver *)memory;
    memset(S, 0, sizeof(*S));
    S->n = n;
    omq_default_settings(&S->set);
    (void)layout(n, (char *)memory, S);
    *solver = S;
    return OMQ_OK;
}

/* ------------------------------------------------------------------------ */
/* dense kernels                                                             */

/* In-place LDL' of the lower triangle of the k x k row-major A (ld = k),
 * right-looking so that the inner loops are contiguous axpys.  On exit the
 * strict lower triangle holds L, the diagonal 1/d.  Fails (-1) unless every
 * pivot d is finite and > dmin.  c: work, k. */
static int ldl_factor(omc_real *A, int k, omc_real dmin, omc_real *c)
{
    int i, j, p;
    for (j = 0; j < k; ++j) {
        const omc_real d = A[j * k + j];
        omc_real di;
        if (!(d > dmin) || d > OMC_REAL_MAX) return -1;
        di = OMC_R(1.0) / d;
        A[j * k + j] = di;
        for (i = j + 1; i < k; ++i) c[i] = A[i * k + j]; /* column j, unscaled */
        for (i = j + 1; i < k; ++i) {
            omc_real *Ai = A + i * k;
            const omc_real l = c[i] * di;
            Ai[j] = l;
            for (p = j + 1; p <= i; ++p) Ai[p] -= l * c[p];
        }
    }
    return 0;
}

/* Solve (L D L') x = b in place with the output of ldl_factor. */
static void ldl_solve(const omc_real *A, int k, omc_real *x)
{
    int i, p;
    for (i = 1; i < k; ++i) {
        const omc_real *Ai = A + i * k;
        omc_real v = x[i];
        for (p = 0; p < i; ++p) v -= Ai[p] * x[p];
        x[i] = v;
    }
    for (i = 0; i < k; ++i) x[i] *= A[i * k + i];
    for (i = k - 1; i > 0; --i) {
        const omc_real *Ai = A + i * k;
        const omc_real v = x[i];
        for (p = 0; p < i; ++p) x[p] -= Ai[p] * v;
    }
}

/* gr = H z + g; returns max_i |(H z)_i|. */
static omc_real grad(const omq_solver *S, const omc_real *g, const omc_real *z, omc_real *gr)
{
    const int n = S->n;
    omc_real hz = OMC_R(0.0);
    int i, j;
    for (i = 0; i < n; ++i) {
        const omc_real *Hi = S->H + i * n;
        omc_real v = OMC_R(0.0);
        for (j = 0; j < n; ++j) v += Hi[j] * z[j];
        gr[i] = v + g[i];
        v = OMC_FABS(v);
        if (v > hz) hz = v;
    }
    return hz;
}

static omc_real dmax(omc_real a, omc_real b) { return a > b ? a : b; }

/* lb == ub up to a few ulps: treated as a fixed variable z = lb. */
static int is_fixed(omc_real l, omc_real u)
{
    const omc_real a = dmax(OMC_FABS(l), OMC_FABS(u));
    return a <= OMC_REAL_MAX && u - l <= OMC_R(64.0) * OMC_REAL_EPSILON * a;
}

/* ------------------------------------------------------------------------ */
/* setup                                                                     */

int omq_setup(omq_solver *S, const omc_real *H, const omq_settings *settings)
{
    omq_settings st;
    int n, i, j;
    omc_real hmax = OMC_R(0.0), chk = OMC_R(0.0);
    if (S == NULL || H == NULL) return OMQ_ERR_NULL;
    if (settings != NULL)
        st = *settings;
    else
        omq_default_settings(&st);
    if ((!(OMQ_HAVE_IPM && st.method == OMQ_METHOD_IPM) &&
         !(OMQ_HAVE_AS && st.method == OMQ_METHOD_ACTIVE_SET)) || st.max_iter < 1 ||
        st.max_iter > OMQ_MAX_ITER_LIMIT || !(st.tol > OMC_R(0.0) && st.tol < OMC_R(1.0)) ||
        !(st.tau > OMC_R(0.0) && st.tau < OMC_R(1.0)) || st.polish < 0 || st.polish > 2)
        return OMQ_ERR_SETTINGS;
    n = S->n;
    for (i = 0; i < n * n; ++i) {
        const omc_real a = OMC_FABS(H[i]);
        chk += H[i] * OMC_R(0.0); /* NaN if any entry is not finite */
        if (a > hmax) hmax = a;
    }
    if (chk != OMC_R(0.0) || !(hmax > OMC_R(0.0))) return OMQ_ERR_NOT_PD;
    for (i = 0; i < n; ++i)
        for (j = 0; j < i; ++j)
            if (OMC_FABS(H[i * n + j] - H[j * n + i]) > SYM_TOL * hmax) return OMQ_ERR_NOT_PD;
    /* factor a symmetrised copy in the work matrix first: on failure the
     * previous setup stays valid */
    for (i = 0; i < n; ++i)
        for (j = 0; j <= i; ++j) S->M[i * n + j] = OMC_R(0.5) * (H[i * n + j] + H[j * n + i]);
    if (ldl_factor(S->M, n, (omc_real)n * OMC_REAL_EPSILON * hmax, S->t1)) return OMQ_ERR_NOT_PD;

    S->set = st;
    S->ws_valid = 0;
    for (i = 0; i < n; ++i)
        for (j = 0; j <= i; ++j) {
            const omc_real v = S->M[i * n + j];
            S->H[i * n + j] = S->H[j * n + i] = OMC_R(0.5) * (H[i * n + j] + H[j * n + i]);
            S->L[i * n + j] = v;
            if (j < i) S->L[j * n + i] = OMC_R(0.0);
        }
    for (j = 0; j < n; ++j) { /* H^-1, column j */
        omc_real *x = S->t1;
        for (i = 0; i < n; ++i) x[i] = (i == j) ? OMC_R(1.0) : OMC_R(0.0);
        ldl_solve(S->L, n, x);
        for (i = 0; i < n; ++i) S->Hinv[i * n + j] = x[i];
    }
    for (i = 0; i < n; ++i)
        for (j = 0; j < i; ++j) {
            const omc_real v = OMC_R(0.5) * (S->Hinv[i * n + j] + S->Hinv[j * n + i]);
            S->Hinv[i * n + j] = S->Hinv[j * n + i] = v;
        }
    if (S->Tinv != NULL) {
        /* H_FF^-1 for every free set: LDL' of H_FF, unit right-hand sides.
         * Sub-matrices of a PD matrix are PD, so this cannot fail. */
        const int nmask = 1 << n;
        int mask, a, b, nf;
        int f[TABLE_NMAX];
        for (mask = 1; mask < nmask; ++mask) {
            omc_real *T = S->Tinv + (size_t)mask * (size_t)n * (size_t)n;
            nf = 0;
            for (i = 0; i < n; ++i)
                if (mask & (1 << i)) f[nf++] = i;
            for (a = 0; a < nf; ++a)
                for (b = 0; b <= a; ++b) S->M[a * nf + b] = S->H[f[a] * n + f[b]];
            if (ldl_factor(S->M, nf, OMC_R(0.0), S->t1)) return OMQ_ERR_NOT_PD;
            for (b = 0; b < nf; ++b) {
                omc_real *x = S->t2;
                for (a = 0; a < nf; ++a) x[a] = (a == b) ? OMC_R(1.0) : OMC_R(0.0);
                ldl_solve(S->M, nf, x);
                for (a = 0; a < nf; ++a) T[a * nf + b] = x[a];
            }
        }
    }
    S->ready = 1;
    return OMQ_OK;
}

/* ------------------------------------------------------------------------ */
/* shared pieces of a solve                                                  */

/* Equality-constrained subproblem: z_i = zc_i for w[i] != W_FREE; the free
 * part solves H_FF z_F = -(g_F + H_FW z_W) (LDL' of H_FF, backward stable,
 * so the stationarity residual is at rounding level whatever cond(H); for
 * n <= TABLE_NMAX the stored H_FF^-1 of the table).
 * Uses S->zu when nothing is fixed.  Returns -1 if H_FF is numerically not
 * PD. */
static int eqp(omq_solver *S, const int *w, const omc_real *g, omc_real *zc)
{
    const int n = S->n;
    int *f = S->fidx;
    omc_real *M = S->M, *t = S->t1, *x = S->t2;
    int i, j, a, b, nf = 0;
    for (i = 0; i < n; ++i) {
        if (w[i] == W_FREE) {
            f[nf++] = i;
            t[i] = OMC_R(0.0);
        } else {
            t[i] = zc[i];
        }
    }
    if (nf == n) {
        memcpy(zc, S->zu, (size_t)n * sizeof(omc_real));
        return 0;
    }
    if (nf == 0) return 0;
    if (S->Tinv != NULL) { /* small n: the inverse of H_FF is in the table */
        int mask = 0;
        const omc_real *T;
        for (a = 0; a < nf; ++a) {
            const omc_real *Hi = S->H + f[a] * n;
            omc_real v = g[f[a]];
            for (j = 0; j < n; ++j) v += Hi[j] * t[j];
            x[a] = -v;
            mask |= 1 << f[a];
        }
        T = S->Tinv + (size_t)mask * (size_t)n * (size_t)n;
        for (a = 0; a < nf; ++a) {
            omc_real v = OMC_R(0.0);
            for (b = 0; b < nf; ++b) v += T[a * nf + b] * x[b];
            zc[f[a]] = v;
        }
        return 0;
    }
    for (a = 0; a < nf; ++a) {
        const omc_real *Hi = S->H + f[a] * n;
        omc_real v = g[f[a]];
        for (j = 0; j < n; ++j) v += Hi[j] * t[j];
        x[a] = -v;
        for (b = 0; b <= a; ++b) M[a * nf + b] = Hi[f[b]];
    }
    if (ldl_factor(M, nf, OMC_R(0.0), t)) return -1;
    ldl_solve(M, nf, x);
    for (a = 0; a < nf; ++a) zc[f[a]] = x[a];
    return 0;
}

/* Safe finite point: 0 projected onto the finite (non-NaN) bounds. */
static omc_real safe_value(const omc_real *lb, const omc_real *ub, int i)
{
    omc_real v = OMC_R(0.0);
    if (lb != NULL && lb[i] > v && lb[i] < INFINITY) v = lb[i];
    if (ub != NULL && ub[i] < v && ub[i] > -INFINITY) v = ub[i];
    return v;
}

/* Common end of a solve: make z finite and feasible, write y (= S->yv) and
 * info.  gr_ok: S->gr already holds H z + g for this z. */
static int finish(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub, omc_real *z,
                  omc_real *y, omq_info *info, int status, int iters, int gr_ok)
{
    const int n = S->n;
    const omc_real *yv = S->yv;
    int i;
    for (i = 0; i < n; ++i) {
        omc_real v = z[i];
        if (!(v - v == OMC_R(0.0))) { /* NaN or inf */
            v = safe_value(lb, ub, i);
            status = OMQ_NUMERICAL;
            gr_ok = 0;
        }
        if (v < lb[i]) {
            v = lb[i];
            gr_ok = 0;
        } else if (v > ub[i]) {
            v = ub[i];
            gr_ok = 0;
        }
        z[i] = v;
    }
    if (y != NULL) {
        for (i = 0; i < n; ++i) y[i] = (yv[i] - yv[i] == OMC_R(0.0)) ? yv[i] : OMC_R(0.0);
    }
    if (info != NULL) {
        omc_real dres = OMC_R(0.0), gap = OMC_R(0.0), obj = OMC_R(0.0);
        if (!gr_ok) (void)grad(S, g, z, S->gr);
        for (i = 0; i < n; ++i) {
            const omc_real gi = S->gr[i], yi = yv[i];
            const omc_real r = OMC_FABS(gi - yi);
            omc_real c = OMC_R(0.0);
            if (r > dres) dres = r;
            if (yi > OMC_R(0.0) && lb[i] > -INFINITY) c = yi * (z[i] - lb[i]);
            if (yi < OMC_R(0.0) && ub[i] < INFINITY) c = -yi * (ub[i] - z[i]);
            if (c > gap) gap = c;
            obj += z[i] * (gi + g[i]);
        }
        info->status = status;
        info->iterations = iters;
        info->prim_res = OMC_R(0.0); /* z was made feasible above */
        info->dual_res = dres;
        info->gap = gap;
        info->obj = OMC_R(0.5) * obj;
    }
    return status;
}

static int fail_input(const omq_solver *S, const omc_real *lb, const omc_real *ub, omc_real *z,
                      omc_real *y, omq_info *info, int status)
{
    int i;
    if (S != NULL && z != NULL) {
        for (i = 0; i < S->n; ++i) {
            z[i] = safe_value(lb, ub, i);
            if (y != NULL) y[i] = OMC_R(0.0);
        }
    }
    if (info != NULL) {
        omc_real pres = INFINITY;
        if (status == OMQ_INFEASIBLE && S != NULL && z != NULL) {
            pres = OMC_R(0.0);
            for (i = 0; i < S->n; ++i) {
                pres = dmax(pres, lb[i] - z[i]);
                pres = dmax(pres, z[i] - ub[i]);
            }
        }
        info->status = status;
        info->iterations = 0;
        info->prim_res = pres;
        info->dual_res = INFINITY;
        info->gap = INFINITY;
        info->obj = INFINITY;
    }
    return status;
}

/* ------------------------------------------------------------------------ */
/* active set                                                                */

/* Primal active-set iterations from a feasible z with z_i at its bound for
 * every i in the working set w (hold: work, n).  *iters = working-set
 * changes.  Leaves S->gr = H z + g and S->yv = the multipliers. */
static int as_run(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub, omc_real *z,
                  int *w, int *hold, omc_real gn, int *iters)
{
    const int n = S->n;
    omc_real *zc = S->zc, *gr = S->gr;
    const int limit = S->set.max_iter > 4 * n ? S->set.max_iter : 4 * n;
    int i, it = 0, status = OMQ_SOLVED, last = -1;

    for (i = 0; i < n; ++i) hold[i] = 0;
    for (;;) {
        omc_real alpha = OMC_R(1.0);
        int blk = -1, side = W_FREE;
        for (i = 0; i < n; ++i) zc[i] = z[i];
        if (eqp(S, w, g, zc)) {
            status = OMQ_NUMERICAL;
            break;
        }
        /* longest feasible step towards zc */
        for (i = 0; i < n; ++i) {
            omc_real c, a;
            if (w[i] != W_FREE) continue;
            c = zc[i];
            if (c < lb[i]) {
                a = (lb[i] - z[i]) / (c - z[i]);
                if (a < alpha) {
                    alpha = a;
                    blk = i;
                    side = W_LOWER;
                }
            } else if (c > ub[i]) {
                a = (ub[i] - z[i]) / (c - z[i]);
                if (a < alpha) {
                    alpha = a;
                    blk = i;
                    side = W_UPPER;
                }
            }
        }
        if (blk >= 0) { /* blocked: step, add the bound */
            if (alpha < OMC_R(0.0)) alpha = OMC_R(0.0);
            for (i = 0; i < n; ++i) {
                if (w[i] != W_FREE) continue;
                {
                    omc_real v = z[i] + alpha * (zc[i] - z[i]);
                    if (v < lb[i]) v = lb[i];
                    if (v > ub[i]) v = ub[i];
                    z[i] = v;
                }
            }
            z[blk] = (side == W_LOWER) ? lb[blk] : ub[blk];
            w[blk] = side;
            /* dropped and at once re-added without a step: its multiplier is
             * rounding noise (degenerate bound); never drop it again */
            if (blk == last && alpha <= OMC_R(0.0)) hold[blk] = 1;
            last = -1;
        } else { /* full step: check the multipliers of the working set */
            omc_real lmin = OMC_R(0.0), hz = OMC_R(0.0);
            int drop = -1, j;
            for (i = 0; i < n; ++i)
                if (w[i] == W_FREE) z[i] = zc[i];
            for (i = 0; i < n; ++i) {
                const omc_real *Hi;
                omc_real v = OMC_R(0.0), lam;
                if ((w[i] != W_LOWER && w[i] != W_UPPER) || hold[i]) continue;
                Hi = S->H + i * n;
                for (j = 0; j < n; ++j) v += Hi[j] * z[j];
                hz = dmax(hz, OMC_FABS(v));
                lam = (w[i] == W_LOWER) ? v + g[i] : -(v + g[i]);
                if (lam < lmin) {
                    lmin = lam;
                    drop = i;
                }
            }
            if (drop < 0 || lmin >= -AS_DTOL * (OMC_R(1.0) + dmax(gn, hz))) break; /* KKT hold */
            w[drop] = W_FREE;
            last = drop;
        }
        if (++it >= limit) {
            status = OMQ_MAX_ITER;
            break;
        }
    }
    (void)grad(S, g, z, gr);
    for (i = 0; i < n; ++i) S->yv[i] = (w[i] == W_FREE) ? OMC_R(0.0) : gr[i];
    *iters = it;
    return status;
}

#if OMQ_HAVE_AS
static int as_solve(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub, omc_real *z,
                    omc_real *y, omq_info *info, omc_real gn)
{
    const int n = S->n;
    int *w = S->ws;
    const omc_real *zu = S->zu;
    int i, it = 0, status;

    /* start: previous working set (adjusted to the new bounds) or the bounds
     * the unconstrained minimiser violates; z = that, projected: feasible */
    if (S->set.warm_start && S->ws_valid) {
        for (i = 0; i < n; ++i) {
            int wi = w[i];
            if (is_fixed(lb[i], ub[i]))
                wi = W_FIXED;
            else if (wi == W_FIXED || (wi == W_LOWER && lb[i] == -INFINITY) ||
                     (wi == W_UPPER && ub[i] == INFINITY))
                wi = W_FREE;
            w[i] = wi;
        }
    } else {
        for (i = 0; i < n; ++i)
            w[i] = is_fixed(lb[i], ub[i]) ? W_FIXED
                   : zu[i] < lb[i]        ? W_LOWER
                   : zu[i] > ub[i]        ? W_UPPER
                                          : W_FREE;
    }
    S->ws_valid = 1;
    for (i = 0; i < n; ++i) {
        const int wi = w[i];
        omc_real v = zu[i];
        if (wi == W_LOWER || wi == W_FIXED)
            v = lb[i];
        else if (wi == W_UPPER)
            v = ub[i];
        else if (v < lb[i])
            v = lb[i];
        else if (v > ub[i])
            v = ub[i];
        z[i] = v;
    }
    status = as_run(S, g, lb, ub, z, w, S->wk, gn, &it);
    return finish(S, g, lb, ub, z, y, info, status, it, 1);
}

#endif /* OMQ_HAVE_AS */

#if OMQ_HAVE_IPM
/* ------------------------------------------------------------------------ */
/* interior point, eqs. (24)-(29)                                            */
/*
 * Inequality rows of eq. (24), A_I z + s = b_I, one pair per variable with
 * finite bounds:  upper  z_i + su_i = ub_i,  lower  -z_i + sl_i = -lb_i,
 * multipliers yu, yl >= 0.  KKT (26):  H z + g - yl + yu = 0,
 * rp = 0,  sl yl = su yu = mu.  Each variable's rows are handled together
 * (kind bit 1 = finite lower, bit 2 = finite upper); fixed variables are
 * eliminated.
 */
enum { K_LOW = 1, K_UP = 2, K_FIXED = 4 };

/* Active set the IPM points at: s < y (the smaller slack if both bounds
 * qualify).  Only a guess - a wrong one costs time, not accuracy: the early
 * polish checks the KKT conditions, the final one is a crossover.  (Tried:
 * the scale-free s/s0 < y/y0 needs more iterations on the tests.) */
static void ipm_guess(const omq_solver *S, int *w)
{
    const int n = S->n;
    int i;
    for (i = 0; i < n; ++i) {
        const int kd = S->kd[i];
        int wi = (kd & K_FIXED) ? W_FIXED : W_FREE;
        if ((kd & K_LOW) && S->sl[i] < S->yl[i]) wi = W_LOWER;
        if ((kd & K_UP) && S->su[i] < S->yu[i] && (wi == W_FREE || S->su[i] < S->sl[i]))
            wi = W_UPPER;
        w[i] = wi;
    }
}

/* Polish: solve the equality-constrained QP on the working set w exactly and
 * keep it only if the KKT conditions hold to tol.  On success z, S->gr and
 * S->yv are replaced and 1 is returned. */
static int ipm_polish(omq_solver *S, const int *w, const omc_real *g, const omc_real *lb,
                      const omc_real *ub, omc_real *z, omc_real gn, omc_real tol)
{
    const int n = S->n;
    omc_real *zc = S->zc, *gr = S->t2;
    int i;
    omc_real hz, dtol;
    for (i = 0; i < n; ++i) zc[i] = (w[i] == W_UPPER) ? ub[i] : (w[i] == W_FREE) ? z[i] : lb[i];
    if (eqp(S, w, g, zc)) return 0;
    for (i = 0; i < n; ++i) {
        if (w[i] != W_FREE) continue;
        if (zc[i] < lb[i]) {
            if (lb[i] - zc[i] > tol * (OMC_R(1.0) + OMC_FABS(lb[i]))) return 0;
            zc[i] = lb[i];
        } else if (zc[i] > ub[i]) {
            if (zc[i] - ub[i] > tol * (OMC_R(1.0) + OMC_FABS(ub[i]))) return 0;
            zc[i] = ub[i];
        }
    }
    hz = grad(S, g, zc, gr);
    dtol = tol * (OMC_R(1.0) + dmax(gn, hz));
    for (i = 0; i < n; ++i) {
        const omc_real v = gr[i];
        if ((w[i] == W_FREE && OMC_FABS(v) > dtol) || (w[i] == W_LOWER && v < -dtol) ||
            (w[i] == W_UPPER && v > dtol) || !(v - v == OMC_R(0.0)))
            return 0;
    }
    for (i = 0; i < n; ++i) {
        z[i] = zc[i];
        S->yv[i] = (w[i] == W_FREE) ? OMC_R(0.0) : gr[i];
        S->gr[i] = gr[i];
    }
    return 1;
}

/* w1 == w2 ? */
static int same_set(const int *w1, const int *w2, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (w1[i] != w2[i]) return 0;
    return 1;
}

/* Sizes of one IPM solve, fixed by the bounds of this g, lb, ub. */
typedef struct {
    int nv;          /* non-fixed variables, S->vi[0..nv-1] */
    int m;           /* inequality rows: finite bounds of the non-fixed variables */
    omc_real minv;     /* 1/m: mu = s'y / m */
    omc_real cmax;     /* max |finite bound|: scale of the primal residual */
} ipm_dims;

/* Residual norms of the KKT conditions (26) at one iterate. */
typedef struct {
    omc_real rdn;      /* inf-norm of the dual residual H z + g - yl + yu */
    omc_real rpn;      /* inf-norm of the primal residuals of the rows */
    omc_real sy;       /* complementarity s'y (mu = sy / m) */
    omc_real hz;       /* max |(H z)_i|: scale of the dual residual */
} ipm_kkt;

/* Start point: -H^-1 g (S->zu) pulled into the interior of the box, slacks,
 * the kind of each variable; fixed variables are set and eliminated. */
static void ipm_start(omq_solver *S, const omc_real *lb, const omc_real *ub, omc_real *z, ipm_dims *d)
{
    const int n = S->n;
    int *vi = S->vi, *kd = S->kd;
    int i;
    d->nv = 0;
    d->m = 0;
    d->cmax = OMC_R(0.0);
    for (i = 0; i < n; ++i) {
        const omc_real l = lb[i], u = ub[i];
        omc_real v = S->zu[i];
        int k = 0;
        if (is_fixed(l, u)) {
            z[i] = l;
            kd[i] = K_FIXED;
            continue;
        }
        if (l > -INFINITY) k |= K_LOW;
        if (u < INFINITY) k |= K_UP;
        if (k == (K_LOW | K_UP)) {
            const omc_real lo = l + IPM_THETA * (u - l), hi = u - IPM_THETA * (u - l);
            v = v < lo ? lo : v > hi ? hi : v;
        } else if (k == K_LOW) {
            const omc_real lo = l + IPM_THETA * (OMC_R(1.0) + OMC_FABS(v - l));
            if (v < lo) v = lo;
        } else if (k == K_UP) {
            const omc_real hi = u - IPM_THETA * (OMC_R(1.0) + OMC_FABS(u - v));
            if (v > hi) v = hi;
        }
        z[i] = v;
        if (k & K_LOW) {
            S->sl[i] = v - l;
            d->cmax = dmax(d->cmax, OMC_FABS(l));
            ++d->m;
        }
        if (k & K_UP) {
            S->su[i] = u - v;
            d->cmax = dmax(d->cmax, OMC_FABS(u));
            ++d->m;
        }
        kd[i] = k;
        S->dz[i] = OMC_R(0.0);
        vi[d->nv++] = i;
    }
    d->minv = d->m > 0 ? OMC_R(1.0) / (omc_real)d->m : OMC_R(0.0);
}

/* No finite bounds besides fixed variables: one equality-constrained solve. */
static int ipm_no_bounds(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub,
                         omc_real *z, omc_real *y, omq_info *info, int nv)
{
    const int n = S->n;
    int *w = S->wk;
    int i, status = OMQ_SOLVED;
    for (i = 0; i < n; ++i) w[i] = (S->kd[i] & K_FIXED) ? W_FIXED : W_FREE;
    if (nv < n && eqp(S, w, g, z)) status = OMQ_NUMERICAL;
    if (nv == n) memcpy(z, S->zu, (size_t)n * sizeof(omc_real));
    (void)grad(S, g, z, S->gr);
    for (i = 0; i < n; ++i) S->yv[i] = (w[i] == W_FIXED) ? S->gr[i] : OMC_R(0.0);
    return finish(S, g, lb, ub, z, y, info, status, 0, 1);
}

/* Start multipliers: roughly dual feasible, bounded away from 0. */
static void ipm_start_multipliers(omq_solver *S, const omc_real *g, const omc_real *z, int nv)
{
    const int *vi = S->vi;
    int a;
    (void)grad(S, g, z, S->gr);
    for (a = 0; a < nv; ++a) {
        const omc_real v = S->gr[vi[a]], e = IPM_Y0 * (OMC_R(1.0) + OMC_FABS(v));
        S->yl[vi[a]] = (v > OMC_R(0.0) ? v : OMC_R(0.0)) + e;
        S->yu[vi[a]] = (v < OMC_R(0.0) ? -v : OMC_R(0.0)) + e;
    }
}

/* KKT residuals (26), D = Y S^-1, the predictor's right-hand side q and
 * M = H + D (lower triangle) of the reduced Newton system (27). */
static ipm_kkt ipm_residuals(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub,
                             const omc_real *z, int nv)
{
    const int n = S->n;
    const int *vi = S->vi, *kd = S->kd;
    const omc_real *sl = S->sl, *su = S->su, *yl = S->yl, *yu = S->yu;
    ipm_kkt k = {OMC_R(0.0), OMC_R(0.0), OMC_R(0.0), OMC_R(0.0)};
    int a, b;
    for (a = 0; a < nv; ++a) {
        const int ii = vi[a], kind = kd[ii];
        const omc_real *Hi = S->H + ii * n;
        omc_real *Ma = S->M + a * nv;
        omc_real v = OMC_R(0.0), r, di = OMC_R(0.0), qi = OMC_R(0.0);
        int j;
        for (j = 0; j < n; ++j) v += Hi[j] * z[j];
        k.hz = dmax(k.hz, OMC_FABS(v));
        r = v + g[ii];
        if (kind & K_LOW) {
            const omc_real rp = sl[ii] - z[ii] + lb[ii], is = OMC_R(1.0) / sl[ii];
            S->rpl[ii] = rp;
            S->il[ii] = is;
            r -= yl[ii];
            di += yl[ii] * is;
            qi -= yl[ii] * (sl[ii] - rp) * is;
            k.sy += sl[ii] * yl[ii];
            k.rpn = dmax(k.rpn, OMC_FABS(rp));
        }
        if (kind & K_UP) {
            const omc_real rp = su[ii] + z[ii] - ub[ii], is = OMC_R(1.0) / su[ii];
            S->rpu[ii] = rp;
            S->iu[ii] = is;
            r += yu[ii];
            di += yu[ii] * is;
            qi += yu[ii] * (su[ii] - rp) * is;
            k.sy += su[ii] * yu[ii];
            k.rpn = dmax(k.rpn, OMC_FABS(rp));
        }
        S->rd[ii] = r;
        k.rdn = dmax(k.rdn, OMC_FABS(r));
        S->q[ii] = qi - r;
        S->D[ii] = di;
        if (nv == n) {
            for (b = 0; b < a; ++b) Ma[b] = Hi[b];
        } else {
            for (b = 0; b < a; ++b) Ma[b] = Hi[vi[b]];
        }
        Ma[a] = Hi[ii] + di;
    }
    return k;
}

/* Mehrotra predictor (the barrier-parameter rule; the paper leaves it open):
 * the affine step (target S y = 0) with the factor of M in S->M, its step
 * lengths, and mu of the barrier (25) set to sigma mu with
 * sigma = (mu_aff / mu)^3.  Keeps the affine ds, dy; returns sigma mu. */
static omc_real ipm_predictor(omq_solver *S, int nv, omc_real mu, omc_real minv)
{
    const int *vi = S->vi, *kd = S->kd;
    omc_real *x = S->t1;
    omc_real s1 = OMC_R(0.0), s2 = OMC_R(0.0), s3 = OMC_R(0.0);
    omc_real smax = OMC_R(1.0), ymax = OMC_R(1.0), ap, ad, mua, sigma;
    int a;
    for (a = 0; a < nv; ++a) x[a] = S->q[vi[a]];
    ldl_solve(S->M, nv, x);
    for (a = 0; a < nv; ++a) {
        const int ii = vi[a], k = kd[ii];
        const omc_real d = x[a];
        if (k & K_LOW) { /* ds = -rp + dz, dy = -y (1 + ds/s) */
            const omc_real ds = d - S->rpl[ii], r = ds * S->il[ii], dy = -S->yl[ii] * (OMC_R(1.0) + r);
            S->dsla[ii] = ds;
            S->dyla[ii] = dy;
            smax = dmax(smax, -r);
            ymax = dmax(ymax, OMC_R(1.0) + r);
            s1 += ds * S->yl[ii];
            s2 += S->sl[ii] * dy;
            s3 += ds * dy;
        }
        if (k & K_UP) { /* ds = -rp - dz */
            const omc_real ds = -d - S->rpu[ii], r = ds * S->iu[ii], dy = -S->yu[ii] * (OMC_R(1.0) + r);
            S->dsua[ii] = ds;
            S->dyua[ii] = dy;
            smax = dmax(smax, -r);
            ymax = dmax(ymax, OMC_R(1.0) + r);
            s1 += ds * S->yu[ii];
            s2 += S->su[ii] * dy;
            s3 += ds * dy;
        }
    }
    ap = OMC_R(1.0) / smax;
    ad = OMC_R(1.0) / ymax;
    mua = mu + (ap * s1 + ad * s2 + ap * ad * s3) * minv; /* (s + ap ds)'(y + ad dy) / m */
    sigma = mua > mu ? OMC_R(1.0) : mua / mu;
    sigma = sigma * sigma * sigma;
    return sigma * mu;
}

/* Corrector: target S y = sigma mu e - dS_aff dy_aff, same factor; dz in S->t1. */
static void ipm_corrector(omq_solver *S, int nv, omc_real sm)
{
    const int *vi = S->vi, *kd = S->kd;
    omc_real *x = S->t1;
    int a;
    for (a = 0; a < nv; ++a) {
        const int ii = vi[a], k = kd[ii];
        omc_real qi = S->q[ii];
        if (k & K_LOW) qi -= (S->dsla[ii] * S->dyla[ii] - sm) * S->il[ii];
        if (k & K_UP) qi += (S->dsua[ii] * S->dyua[ii] - sm) * S->iu[ii];
        S->q[ii] = qi;
        x[a] = qi;
    }
    ldl_solve(S->M, nv, x);
}

/* The step (dz, ds, dy) from the corrector's dz and its lengths: fraction to
 * the boundary (29), separate primal / dual lengths (28) unless a common one
 * leaves a smaller dual residual.  Returns -1 if the step is not finite. */
static int ipm_step_lengths(omq_solver *S, int nv, omc_real sm, const ipm_kkt *kkt, omc_real sd,
                            omc_real *ap_out, omc_real *ad_out)
{
    const int *vi = S->vi, *kd = S->kd;
    const omc_real tau = S->set.tau, tol = S->set.tol;
    const omc_real *x = S->t1;
    omc_real *sl = S->sl, *su = S->su, *yl = S->yl, *yu = S->yu;
    omc_real smax = tau, ymax = tau, ap, ad, chk = OMC_R(0.0);
    int a;
    for (a = 0; a < nv; ++a) {
        const int ii = vi[a], k = kd[ii];
        const omc_real d = x[a];
        S->dz[ii] = d;
        chk += d * OMC_R(0.0);
        if (k & K_LOW) {
            const omc_real ds = d - S->rpl[ii];
            const omc_real dy =
                -(sl[ii] * yl[ii] + S->dsla[ii] * S->dyla[ii] - sm + yl[ii] * ds) * S->il[ii];
            S->dsl[ii] = ds;
            S->dyl[ii] = dy;
            smax = dmax(smax, -ds * S->il[ii]);
            ymax = dmax(ymax, -dy / yl[ii]);
            chk += dy * OMC_R(0.0);
        }
        if (k & K_UP) {
            const omc_real ds = -d - S->rpu[ii];
            const omc_real dy =
                -(su[ii] * yu[ii] + S->dsua[ii] * S->dyua[ii] - sm + yu[ii] * ds) * S->iu[ii];
            S->dsu[ii] = ds;
            S->dyu[ii] = dy;
            smax = dmax(smax, -ds * S->iu[ii]);
            ymax = dmax(ymax, -dy / yu[ii]);
            chk += dy * OMC_R(0.0);
        }
    }
    if (chk != OMC_R(0.0)) return -1;
    ap = tau / smax;
    ad = tau / ymax;
    if (ap != ad) {
        /* In a QP z and y meet in r_d: keep separate lengths only if
         * r_d + ap H dz + ad A_I' dy (H dz = q - D dz) is no worse than
         * with the common length min(ap, ad) */
        const omc_real amin = ap < ad ? ap : ad;
        omc_real rsep = OMC_R(0.0);
        for (a = 0; a < nv; ++a) {
            const int ii = vi[a], k = kd[ii];
            omc_real r = S->rd[ii] + ap * (S->q[ii] - S->D[ii] * S->dz[ii]);
            if (k & K_LOW) r -= ad * S->dyl[ii];
            if (k & K_UP) r += ad * S->dyu[ii];
            rsep = dmax(rsep, OMC_FABS(r));
        }
        if (rsep > dmax((OMC_R(1.0) - amin) * kkt->rdn, tol * sd)) ap = ad = amin;
    }
    *ap_out = ap;
    *ad_out = ad;
    return 0;
}

/* Update (28) of z, s (length ap) and y (length ad); returns the new s'y. */
static omc_real ipm_update(omq_solver *S, int nv, omc_real *z, omc_real ap, omc_real ad)
{
    const int *vi = S->vi, *kd = S->kd;
    omc_real sy = OMC_R(0.0);
    int a;
    for (a = 0; a < nv; ++a) {
        const int ii = vi[a], k = kd[ii];
        z[ii] += ap * S->dz[ii];
        if (k & K_LOW) {
            S->sl[ii] += ap * S->dsl[ii];
            S->yl[ii] += ad * S->dyl[ii];
            sy += S->sl[ii] * S->yl[ii];
        }
        if (k & K_UP) {
            S->su[ii] += ap * S->dsu[ii];
            S->yu[ii] += ad * S->dyu[ii];
            sy += S->su[ii] * S->yu[ii];
        }
    }
    return sy;
}

/* Final polish as a crossover: primal active-set iterations (exact) from the
 * IPM iterate and the active set it points at; usually 0 working-set
 * changes.  Kept (1) only if it ends with the KKT conditions; otherwise z is
 * restored (0). */
static int ipm_crossover(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub,
                         omc_real *z, omc_real gn)
{
    const int n = S->n;
    int *w = S->wk;
    omc_real *zs = S->dz;
    int i, xit;
    ipm_guess(S, w);
    memcpy(zs, z, (size_t)n * sizeof(omc_real));
    for (i = 0; i < n; ++i) {
        omc_real v = z[i];
        if (w[i] == W_LOWER || w[i] == W_FIXED)
            v = lb[i];
        else if (w[i] == W_UPPER)
            v = ub[i];
        else if (v < lb[i])
            v = lb[i];
        else if (v > ub[i])
            v = ub[i];
        z[i] = v;
    }
    if (as_run(S, g, lb, ub, z, w, S->ws2, gn, &xit) == OMQ_SOLVED) return 1;
    memcpy(z, zs, (size_t)n * sizeof(omc_real));
    return 0;
}

/* S->gr = H z + g and the multipliers y = y_l - y_u of the last iterate in
 * S->yv; fixed variables carry the whole gradient. */
static void ipm_multipliers(omq_solver *S, const omc_real *g, const omc_real *z, int nv)
{
    const int n = S->n;
    const int *vi = S->vi, *kd = S->kd;
    int i, a;
    (void)grad(S, g, z, S->gr);
    for (i = 0; i < n; ++i) S->yv[i] = (kd[i] & K_FIXED) ? S->gr[i] : OMC_R(0.0);
    for (a = 0; a < nv; ++a) {
        const int ii = vi[a], k = kd[ii];
        if (k & K_LOW) S->yv[ii] += S->yl[ii];
        if (k & K_UP) S->yv[ii] -= S->yu[ii];
    }
}

/* The interior-point method, eqs. (24)-(29): start, then Newton steps on the
 * reduced system (27) with Mehrotra's predictor-corrector until the KKT
 * conditions (26) hold to tol, with the polish of omq_settings.polish. */
static int ipm_solve(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub, omc_real *z,
                     omc_real *y, omq_info *info, omc_real gn)
{
    const int n = S->n;
    const omc_real tol = S->set.tol;
    int *w = S->wk, *wp = S->ws2;
    int it = 0, status = OMQ_SOLVED, polished = 0, tried = 0;
    ipm_dims d;

    ipm_start(S, lb, ub, z, &d);
    if (d.m == 0) return ipm_no_bounds(S, g, lb, ub, z, y, info, d.nv);
    ipm_start_multipliers(S, g, z, d.nv);
    for (;;) {
        omc_real mu, sd, sm, ap, ad;
        const ipm_kkt kkt = ipm_residuals(S, g, lb, ub, z, d.nv);
        mu = kkt.sy * d.minv;
        sd = OMC_R(1.0) + dmax(gn, kkt.hz);
        if (kkt.rdn <= tol * sd && kkt.rpn <= tol * (OMC_R(1.0) + d.cmax) && mu <= tol * sd) break;
        if (!(mu - mu == OMC_R(0.0)) || !(kkt.rdn - kkt.rdn == OMC_R(0.0))) {
            status = OMQ_NUMERICAL;
            break;
        }
        if (it >= S->set.max_iter) {
            status = OMQ_MAX_ITER;
            break;
        }
        if (ldl_factor(S->M, d.nv, OMC_R(0.0), S->t2)) {
            status = OMQ_NUMERICAL;
            break;
        }
        sm = ipm_predictor(S, d.nv, mu, d.minv);
        ipm_corrector(S, d.nv, sm);
        if (ipm_step_lengths(S, d.nv, sm, &kkt, sd, &ap, &ad)) {
            status = OMQ_NUMERICAL;
            break;
        }
        mu = ipm_update(S, d.nv, z, ap, ad);
        ++it;
        /* early polish once mu is small, once per guessed active set */
        if (S->set.polish >= 2 && mu * d.minv <= OMQ_IPM_POLISH_MU * sd) {
            ipm_guess(S, w);
            if (!tried || !same_set(w, wp, n)) {
                tried = 1;
                if (ipm_polish(S, w, g, lb, ub, z, gn, tol)) {
                    polished = 1;
                    break;
                }
                memcpy(wp, w, (size_t)n * sizeof(int));
            }
        }
    }
    if (!polished && status == OMQ_SOLVED && S->set.polish >= 1)
        polished = ipm_crossover(S, g, lb, ub, z, gn);
    if (!polished) ipm_multipliers(S, g, z, d.nv);
    return finish(S, g, lb, ub, z, y, info, status, it, 1);
}

#endif /* OMQ_HAVE_IPM */

/* ------------------------------------------------------------------------ */

int omq_solve(omq_solver *S, const omc_real *g, const omc_real *lb, const omc_real *ub, omc_real *z,
              omc_real *y, omq_info *info)
{
    int n, i, j, bad = 0, infeas = 0;
    omc_real gn = OMC_R(0.0), chk = OMC_R(0.0);
    omc_real *zu;

    if (S == NULL || z == NULL || !S->ready || g == NULL || lb == NULL || ub == NULL)
        return fail_input(S, lb, ub, z, y, info, OMQ_INVALID_INPUT);
    n = S->n;
    for (i = 0; i < n; ++i) {
        const omc_real gi = g[i], l = lb[i], u = ub[i];
        const omc_real a = OMC_FABS(gi);
        chk += gi * OMC_R(0.0); /* NaN iff some g_i is not finite */
        if (a > gn) gn = a;
        if (l != l || u != u || l == INFINITY || u == -INFINITY)
            bad = 1;
        else if (l > u)
            infeas = 1;
    }
    if (bad || chk != OMC_R(0.0)) return fail_input(S, lb, ub, z, y, info, OMQ_INVALID_INPUT);
    if (infeas) return fail_input(S, lb, ub, z, y, info, OMQ_INFEASIBLE);

    /* unconstrained minimiser, one mat-vec with the stored H^-1 */
    zu = S->zu;
#if OMQ_HAVE_AS
#if OMQ_HAVE_IPM
    if (S->set.method == OMQ_METHOD_ACTIVE_SET)
#endif
    {
        int inside = 1;
        chk = OMC_R(0.0);
        for (i = 0; i < n; ++i) {
            const omc_real *Ri = S->Hinv + i * n;
            omc_real v = OMC_R(0.0);
            for (j = 0; j < n; ++j) v -= Ri[j] * g[j];
            zu[i] = v;
            z[i] = v;
            chk += v * OMC_R(0.0);
            inside &= (v >= lb[i]) & (v <= ub[i]);
        }
        if (inside && chk == OMC_R(0.0)) { /* common case: no bound active */
            S->ws_valid = 0;
            if (y != NULL) memset(y, 0, (size_t)n * sizeof(omc_real));
            if (info != NULL) {
                omc_real dres = OMC_R(0.0), obj = OMC_R(0.0);
                omc_real *gr = S->gr;
                (void)grad(S, g, z, gr);
                for (i = 0; i < n; ++i) {
                    dres = dmax(dres, OMC_FABS(gr[i]));
                    obj += z[i] * (gr[i] + g[i]);
                }
                info->status = OMQ_SOLVED;
                info->iterations = 0;
                info->prim_res = OMC_R(0.0);
                info->dual_res = dres;
                info->gap = OMC_R(0.0);
                info->obj = OMC_R(0.5) * obj;
            }
            return OMQ_SOLVED;
        }
        return as_solve(S, g, lb, ub, z, y, info, gn);
    }
#endif
#if OMQ_HAVE_IPM
    for (i = 0; i < n; ++i) {
        const omc_real *Ri = S->Hinv + i * n;
        omc_real v = OMC_R(0.0);
        for (j = 0; j < n; ++j) v -= Ri[j] * g[j];
        zu[i] = v;
    }
    return ipm_solve(S, g, lb, ub, z, y, info, gn);
#endif
}

const char *omq_status_string(int status)
{
    switch (status) {
    case OMQ_SOLVED: return "solved";
    case OMQ_MAX_ITER: return "max_iter";
    case OMQ_INFEASIBLE: return "infeasible";
    case OMQ_NUMERICAL: return "numerical";
    case OMQ_INVALID_INPUT: return "invalid_input";
    default: return "unknown";
    }
}

const char *omq_error_string(int error)
{
    switch (error) {
    case OMQ_OK: return "ok";
    case OMQ_ERR_DIMENSION: return "dimension";
    case OMQ_ERR_MEMORY: return "memory";
    case OMQ_ERR_SETTINGS: return "settings";
    case OMQ_ERR_NOT_PD: return "not_pd";
    case OMQ_ERR_NULL: return "null";
    default: return "unknown";
    }
}
