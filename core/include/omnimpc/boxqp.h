/*
 * boxqp.h - dense, small, box-constrained convex QP
 *
 *     minimise   1/2 z'H z + g'z      subject to   lb <= z <= ub
 *
 * H (n x n, symmetric positive definite) is fixed at setup; g, lb, ub change
 * every solve.  This is the QP left of the paper's eq. (19) once u_f is
 * eliminated with eq. (16) (A_E u_a = b_E has the unique solution
 * u_f = -B_d^-1 K_d sgn(x)) and the constraint rows of eq. (23) are written
 * as bounds on the first input block.
 *
 * Two methods share the API:
 *   OMQ_METHOD_IPM        primal-dual interior point, eqs. (24)-(29) of the
 *                         paper, Mehrotra predictor-corrector for mu, fraction
 *                         to the boundary tau (default 0.995, eq. 29);
 *   OMQ_METHOD_ACTIVE_SET primal active-set method, exact in finitely many
 *                         steps (solution to machine precision).
 *
 * Memory: omq_calculate_size(n) bytes, handed to omq_assign(); nothing is
 * allocated anywhere else, nothing is printed, and z is always finite.
 * Error codes (setup) are kept apart from solve status (omq_status).
 */
#ifndef OMNIMPC_BOXQP_H
#define OMNIMPC_BOXQP_H

#include <float.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The core's one real type: double, or float with OMC_FLOAT defined (single
 * precision throughout, for single-precision FPUs such as the Cortex-M4F's;
 * README "Export").  OMC_R(c) types a constant, OMC_FABS picks the
 * function of that precision. */
#if defined(__GNUC__) /* inline even when freestanding (no libm call) */
#define OMC_FABSF_ __builtin_fabsf
#define OMC_FABSD_ __builtin_fabs
#else
#define OMC_FABSF_ fabsf
#define OMC_FABSD_ fabs
#endif
#ifdef OMC_FLOAT
typedef float omc_real;
#define OMC_R(c) c##f
#define OMC_FABS OMC_FABSF_
#define OMC_REAL_MAX FLT_MAX
#define OMC_REAL_EPSILON FLT_EPSILON
#else
typedef double omc_real;
#define OMC_R(c) c
#define OMC_FABS OMC_FABSD_
#define OMC_REAL_MAX DBL_MAX
#define OMC_REAL_EPSILON DBL_EPSILON
#endif

/* Largest problem supported (3 inputs x control horizon 16). */
#define OMQ_NMAX 48

/* Defaults of omq_settings (omq_default_settings) and the range checked by
 * omq_setup.  The Python binding exports these; omnimpc.mpc reads them. */
#define OMQ_DEFAULT_MAX_ITER 50      /* IPM Newton steps */
#define OMQ_MAX_ITER_LIMIT 10000     /* omq_setup rejects max_iter outside 1..this */
#define OMQ_DEFAULT_TOL OMC_R(1e-10)        /* KKT tolerance; omq_setup needs 0 < tol < 1 */
#define OMQ_DEFAULT_TAU OMC_R(0.995)        /* fraction to the boundary (eq. 29); 0 < tau < 1 */
#define OMQ_DEFAULT_WARM_START 1
#define OMQ_DEFAULT_POLISH 2         /* 0..2, see omq_settings.polish */

/* Setup / usage errors (returned by omq_assign, omq_setup). */
typedef enum {
    OMQ_OK = 0,
    OMQ_ERR_DIMENSION = 1,   /* n < 1 or n > OMQ_NMAX */
    OMQ_ERR_MEMORY = 2,      /* buffer NULL or smaller than omq_calculate_size(n) */
    OMQ_ERR_SETTINGS = 3,    /* a settings field out of range */
    OMQ_ERR_NOT_PD = 4,      /* H not symmetric positive definite (or not finite) */
    OMQ_ERR_NULL = 5         /* a required pointer is NULL */
} omq_error;

/* Outcome of one solve. */
typedef enum {
    OMQ_SOLVED = 0,          /* converged to tolerance */
    OMQ_MAX_ITER = 1,        /* iteration limit hit; z is the last (interior) iterate */
    OMQ_INFEASIBLE = 2,      /* lb_i > ub_i for some i (the only way a box QP is infeasible) */
    OMQ_NUMERICAL = 3,       /* breakdown (non-finite iterate); z holds a safe point */
    OMQ_INVALID_INPUT = 4    /* NaN in g, lb or ub, or lb = +inf / ub = -inf */
} omq_status;

typedef enum {
    OMQ_METHOD_IPM = 0,
    OMQ_METHOD_ACTIVE_SET = 1
} omq_method;

typedef struct {
    int method;          /* omq_method; default OMQ_METHOD_IPM */
    int max_iter;        /* default OMQ_DEFAULT_MAX_ITER (IPM) - active set uses
                          * max(max_iter, 4n) */
    omc_real tol;          /* KKT tolerance (inf-norm, scaled), default OMQ_DEFAULT_TOL */
    omc_real tau;          /* fraction to the boundary, eq. (29); default OMQ_DEFAULT_TAU */
    int warm_start;      /* active set: start from the previous active set; default 1 */
    int polish;          /* IPM: 0 none (eqs. 24-29 only), 1 crossover to the active set
                          * after convergence, 2 also try the guessed active set early
                          * (default 2; makes the result exact and cuts iterations) */
} omq_settings;

typedef struct {
    int status;          /* omq_status */
    int iterations;      /* IPM Newton steps, or active-set changes */
    omc_real prim_res;     /* max bound violation of the returned z (>= 0) */
    omc_real dual_res;     /* inf-norm of H z + g - y_l + y_u with the returned multipliers */
    omc_real gap;          /* complementarity: max_i (y_l,i (z-lb)_i, y_u,i (ub-z)_i) */
    omc_real obj;          /* 1/2 z'Hz + g'z */
} omq_info;

typedef struct omq_solver omq_solver;

/* Defaults as documented above.  NULL settings given to omq_setup mean these;
 * a failed omq_setup keeps the previous setup.  tol drives the IPM only (the
 * active-set method stops at exact KKT, multipliers >= -1e-12 relative). */
void omq_default_settings(omq_settings *settings);

/* Bytes needed for a problem of n variables (0 if n out of range). */
size_t omq_calculate_size(int n);

/* Place a solver in caller-owned memory (aligned to 8 bytes, at least
 * omq_calculate_size(n) bytes).  Returns OMQ_OK and sets *solver. */
int omq_assign(int n, void *memory, size_t size, omq_solver **solver);

/* Factor and store H (column-major or row-major: H is symmetric) and the
 * settings.  May be called again to change H or settings. */
int omq_setup(omq_solver *solver, const omc_real *H, const omq_settings *settings);

/* Solve for this g, lb, ub (length n each; +-INFINITY allowed in lb / ub).
 * z (length n) receives the solution; y (length n, may be NULL) receives the
 * bound multipliers as y = y_l - y_u (so H z + g - y = 0 at the solution).
 * Returns the status (also in info->status).  info may be NULL. */
int omq_solve(omq_solver *solver, const omc_real *g, const omc_real *lb, const omc_real *ub,
              omc_real *z, omc_real *y, omq_info *info);

/* Names for the enums ("solved", "max_iter", ...); never NULL. */
const char *omq_status_string(int status);
const char *omq_error_string(int error);

#ifdef __cplusplus
}
#endif

#endif
