/*
 * mpc.h - the per-step computation of MPC-COMP (Barreto S. et al. 2014,
 * eqs. 16-23) in one call: sgn(x), u_f, QP gradient and bounds, solve, u.
 *
 * Everything that does not depend on x(k) and the references is computed at
 * setup (omnimpc.mpc in Python builds the arrays of omc_data; a code
 * generator can emit them as constants).  With u_f eliminated by eq. (16)
 * the QP (19) in U = [u_c(k); ...; u_c(k+H_u-1)] is
 *
 *     min 1/2 U'H U + g'U,   g = Gp p,   p = [x; u_f; xbar(k+1..k+H_p); ubar(k..k+H_u-1)]
 *     -u_max - u_f <= u_c(k) <= u_max - u_f                      (eq. 23)
 *
 * (optionally |u_c(k+j)| <= u_max for j > 0 too).  The unbounded part of U
 * is condensed at setup, so the solver sees only the nb bounded variables:
 * Hr = H_bb - H_bf H_ff^-1 H_fb, gr = Gr p, and U_f = Pp p + Pz U_b.
 *
 * Memory: omc_calculate_size() bytes for omc_assign(); no allocation and no
 * printing afterwards; u is always finite and within +-u_max.
 */
#ifndef OMNIMPC_MPC_H
#define OMNIMPC_MPC_H

#include <stddef.h>

#include "omnimpc/boxqp.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Horizon limits checked by omc_calculate_size / omc_assign: 1 <= hu <= hp,
 * hu <= OMC_HU_MAX (3 OMC_HU_MAX = OMQ_NMAX), hp <= OMC_HP_MAX. */
#define OMC_HU_MAX 16
#define OMC_HP_MAX 64
/* |x|, |xbar|, |ubar| above this are rejected as absurd (OMC_STATUS_INVALID_INPUT). */
#define OMC_INPUT_LIMIT OMC_R(1e6)

/* Defaults of omc_default_config: the paper's tuning (Sec. IV, H_p = H_u = 3)
 * and the motor limit of its robot (6 V).  The sign thresholds [m/s, m/s,
 * rad/s] matter only with OMC_SIGN_REFERENCE.  The Python binding exports
 * these; omnimpc.mpc and omnimpc.params read them. */
#define OMC_DEFAULT_HP 3
#define OMC_DEFAULT_HU 3
#define OMC_DEFAULT_U_MAX OMC_R(6.0)
#define OMC_DEFAULT_SIGN_THRESHOLD_V OMC_R(0.01)
#define OMC_DEFAULT_SIGN_THRESHOLD_VN OMC_R(0.01)
#define OMC_DEFAULT_SIGN_THRESHOLD_W OMC_R(0.05)

typedef enum {
    OMC_SIGN_ZERO = 0,       /* sgn(0) = 0: the paper; no compensation at rest */
    OMC_SIGN_REFERENCE = 1,  /* |x_i| <= threshold_i: use sgn(xbar_i(k+1)) */
    OMC_SIGN_ROBUST = 2      /* a sign that means motion, in the coordinates z = S x
                              * (S = G'/r: wheel speeds, docs/mpc.md "A sign that means
                              * motion"): |z_i| >= sign_on_i moves; a moving z_i keeps its
                              * sign while |z_i| > sign_off_i (hysteresis); at rest the sign
                              * of (S xbar(k+1))_i if |(S xbar(k+1))_i| > sign_ref_i, else 0 */
} omc_sign_mode;

typedef enum {
    OMC_UBAR_ZERO = 0,       /* ubar = 0 (the paper) */
    OMC_UBAR_STEADY = 1,     /* steady-state input of the reference (computed here) */
    OMC_UBAR_GIVEN = 2       /* the caller passes ubar */
} omc_ubar_mode;

/* Outcome of one controller step (kept apart from setup error codes). */
typedef enum {
    OMC_STATUS_SOLVED = 0,        /* QP solved to tolerance; u is its first move */
    OMC_STATUS_MAX_ITER = 1,      /* iteration limit: u from the last (feasible) iterate */
    OMC_STATUS_INFEASIBLE = 2,    /* bounds crossed (cannot happen with u_max > 0) */
    OMC_STATUS_NUMERICAL = 3,     /* solver breakdown: fallback applied */
    OMC_STATUS_INVALID_INPUT = 4  /* NaN/inf or absurd x/xbar/ubar: fallback applied */
} omc_status;

typedef enum {
    OMC_OK = 0,
    OMC_ERR_DIMENSION = 1,   /* horizons out of range */
    OMC_ERR_MEMORY = 2,      /* buffer NULL, small or misaligned */
    OMC_ERR_DATA = 3,        /* non-finite data, u_max <= 0, bad option */
    OMC_ERR_SOLVER = 4,      /* the QP solver refused Hr (not positive definite) */
    OMC_ERR_NULL = 5
} omc_error;

/* Dimensions and options: fixed for a controller's life. */
typedef struct {
    int hp;                  /* prediction horizon H_p >= H_u */
    int hu;                  /* control horizon H_u >= 1 */
    int bound_all;           /* 0: |u(k)| <= u_max only (paper); 1: every step of the horizon */
    int compensate;          /* 1: MPC-COMP (eq. 16); 0: u_f = 0 (MPC-NOCOMP) */
    int sign_mode;           /* omc_sign_mode */
    int ubar_mode;           /* omc_ubar_mode */
    omc_real sign_threshold[3];/* [m/s, m/s, rad/s], used by OMC_SIGN_REFERENCE */
    omc_real u_max;            /* [V] */
    omq_settings qp;         /* solver settings (method, tolerances) */
    int data_in_place;       /* 0 (default): omc_setup copies omc_data into the controller's
                              * memory; 1: it keeps the caller's pointers (const data in
                              * flash, omnimpc export), which must outlive the controller and
                              * omc_calculate_size leaves them out */
    /* Added for friction at the wheels and offset-free action (docs/mpc.md §11-12);
     * omc_default_config sets them to off. */
    omc_real sign_on[3];     /* OMC_SIGN_ROBUST: |z_i| >= sign_on_i is motion [rad/s or m/s] */
    omc_real sign_off[3];    /* OMC_SIGN_ROBUST: moving z_i keeps its sign while > sign_off_i */
    omc_real sign_ref[3];    /* OMC_SIGN_ROBUST: at rest, |(S xbar)_i| > sign_ref_i gives its sign */
    int observer;            /* 1: offset-free MPC, input-disturbance observer (x, d) */
    omc_real d_max;          /* |d_hat_i| <= d_max [V] (observer only) */
} omc_config;

/* Arrays computed at setup (row-major).  nz = 3 hu; nb = 3 or nz; nf = nz - nb;
 * np = 6 + 3 hp + 3 hu. */
typedef struct {
    const omc_real *F;       /* 3x3: u_f = F sgn(x), F = -Bd^-1 Kd (eq. 16) */
    const omc_real *Mss;     /* 3x3: steady input of the linear model, Bd^-1 (I - Ad) */
    const omc_real *Hr;      /* nb x nb reduced Hessian */
    const omc_real *Gr;      /* nb x np reduced gradient map */
    const omc_real *Pz;      /* nf x nb (NULL if nf = 0) */
    const omc_real *Pp;      /* nf x np (NULL if nf = 0) */
    /* Read only when the config asks for them (may be left unset otherwise); copied in
     * like the others unless data_in_place: */
    const omc_real *S;       /* 3x3, OMC_SIGN_ROBUST: sign coordinates z = S x (NULL: I) */
    const omc_real *Ad, *Bd; /* 3x3 each, observer: the model of eq. (15) */
    const omc_real *L;       /* 6x3, observer: [x; d] += L (x_meas - x_pred) (filter form) */
} omc_data;

typedef struct {
    omc_real u[3];             /* applied voltage u(k) = u_c(k) + u_f(k) [V] */
    omc_real u_c[3];           /* [V] */
    omc_real u_f[3];           /* [V] */
    omc_real sgn[3];           /* the sign vector used for u_f */
    int status;              /* omc_status */
    int qp_status;           /* omq_status of the solve (or -1 if not solved) */
    int iterations;
    int fallback;            /* 1 if u is the fallback, not this step's solution */
    omc_real prim_res, dual_res, gap;
    omc_real d_hat[3];       /* observer: estimated input disturbance [V] (0 without) */
} omc_result;

typedef struct omc_controller omc_controller;

void omc_default_config(omc_config *config);
size_t omc_calculate_size(const omc_config *config);
int omc_assign(const omc_config *config, void *memory, size_t size, omc_controller **ctrl);
/* Copy the data in and hand Hr to the solver. */
int omc_setup(omc_controller *ctrl, const omc_data *data);
/* Forget the stored plan (after a reset of the robot). */
void omc_reset(omc_controller *ctrl);
/* One control step.  x: 3; xbar: 3 hp (x(k+1)..x(k+hp) row by row);
 * ubar: 3 hu, read only with OMC_UBAR_GIVEN (may be NULL otherwise).
 * Fallback (status other than SOLVED / MAX_ITER): the previous plan shifted
 * by one step, clipped to +-u_max; zero volts once the plan is used up. */
int omc_step(omc_controller *ctrl, const omc_real *x, const omc_real *xbar, const omc_real *ubar,
             omc_result *result);
/* The step of the same period again, with other references (onboard mode: a
 * REFERENCE arriving after the tick's step): the robust sign's memory and the
 * observer's estimate go back to where they were before the last omc_step, so
 * the period counts once.  (The fallback plan is the last step's either way.) */
int omc_step_again(omc_controller *ctrl, const omc_real *x, const omc_real *xbar,
                   const omc_real *ubar, omc_result *result);
/* Offset-free MPC (config observer = 1): with d_hat the input disturbance of
 *     x(k+1) = Ad x(k) + Bd (u(k) + d(k)) + Kd s(k),  d(k+1) = d(k)
 * (Pannocchia & Rawlings 2003), every move gets -d_hat on top of u_c (and
 * u(k) its u_f): the gradient and the bounds see u_f - d_hat where they saw
 * u_f, the QP keeps its shape.  The estimate is updated at the start of each
 * step from the measured x and the prediction made with the u applied last
 * (the u this function returned). */

int omc_nz(const omc_controller *ctrl);
int omc_nb(const omc_controller *ctrl);
int omc_np(const omc_controller *ctrl);
/* Current plan u(k..k+hu-1) (3 hu values) of the last step, read-only; valid
 * until the next omc_step / omc_reset.  Not a const controller: the moves
 * after the bounded block are computed here on demand (U_f = Pp p + Pz U_b),
 * off the per-step path, and cached. */
const omc_real *omc_plan(omc_controller *ctrl);

const char *omc_status_string(int status);
const char *omc_error_string(int error);

#ifdef __cplusplus
}
#endif

#endif
