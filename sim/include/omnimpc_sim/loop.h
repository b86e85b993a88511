/*
 * loop.h - the closed loop of omnimpc.loop.run_closed_loop in C99, for batches.
 *
 * One run is the paper's cascade (Fig. 3): guidance (eqs. 30-32, the ports of
 * omnimpc.guidance.GoalGuidance / PathGuidance / VelocityProfile) -> controller
 * (an oms_controller: MPC-COMP and its variants through core's omc_step) ->
 * the C plant of firmware/sim/omc_plant.h (the physics of omnimpc.plant) ->
 * measurement, with the log row of omnimpc.log.RUN_SCHEMA and the metrics of
 * omnimpc.sweep.metrics computed as the run goes.
 *
 * Operation order follows the Python code line by line (compile with
 * -ffp-contract=off), so that logs agree with the Python loop to rounding
 * (tests/test_fastloop.py).  No globals, no allocation, no I/O: everything
 * lives in caller-owned structs and buffers.
 *
 * Wheel-speed noise: omnimpc.plant draws it from numpy's generator; the caller
 * passes the draws (rows of 3 values [rad/s], one row per sample) so that a run
 * sees exactly the Python plant's noise.
 */
#ifndef OMNIMPC_SIM_LOOP_H
#define OMNIMPC_SIM_LOOP_H

#include "omc_plant.h"
#include "omnimpc/mpc.h"

#ifdef __cplusplus
extern "C" {
#endif

#define OMS_MAX_GOALS 16
#define OMS_LOG_COLUMNS 27   /* omnimpc.log.RUN_SCHEMA */

typedef enum {
    OMS_GUIDE_GOALS = 0,     /* GoalGuidance: goal sequence, eqs. (30)-(32) */
    OMS_GUIDE_CIRCLE = 1,    /* PathGuidance(CirclePath) */
    OMS_GUIDE_FIGURE8 = 2,   /* PathGuidance(FigureEightPath) */
    OMS_GUIDE_SINE = 3,      /* VelocityProfile: [A sin(2 pi t / P), 0, 0] (Fig. 5) */
    OMS_GUIDE_STEPS = 4      /* VelocityProfile: first for t < step_s, then second (Fig. 4) */
} oms_guidance_kind;

/* The guidance of one run; the fields of its kind are read, the others ignored. */
typedef struct {
    int kind;                           /* oms_guidance_kind */
    double T_s;                         /* sample time of the references [s] */
    /* goals */
    int n_goals;
    double goals[OMS_MAX_GOALS][4];     /* x [m], y [m], theta [rad], v_nav [m/s] */
    double start[2];                    /* where the first leg starts [m] */
    double tolerance;                   /* arrival distance [m] */
    /* paths: xbar_j = R_o(theta) [rate(t_j) + k (pose_d(t_j) - pose)] */
    double k_p, k_theta;                /* [1/s] */
    double radius, speed, centre[2];    /* circle [m, m/s, m] */
    int tangent;                        /* circle heading: 0 fixed, 1 tangent */
    double size, period;                /* figure eight [m, s]; also the sine's period */
    double amplitude;                   /* sine [m/s] */
    double first[3], second[3], step_s; /* steps [m/s, m/s, rad/s], [s] */
} oms_guidance;

/* One controller step's answer (omnimpc.contracts.StepResult without timing). */
typedef struct {
    double u[3], u_c[3], u_f[3];
    int status, iterations, fallback;
} oms_control;

/* A controller the loop can run: H_p rows of references in, voltages out.
 * Adding one (MPC-COMP-W, -OF, ...) is an adapter filling these three fields. */
typedef struct {
    int hp;
    void *self;
    int (*step)(void *self, const double x[3], const double *xbar, oms_control *out);
    void (*reset)(void *self);
} oms_controller;

/* Every omnimpc.mpc.MPCComp (MPC-COMP, -REF, -NOCOMP, -W, -OF): the flat description of
 * omc_config plus the arrays of omc_data that omnimpc.design.controller_data computes.
 * The robust sign (sign_on/off/ref, S: per-wheel with S = G'/r) and the observer
 * (observer, d_max, Ad, Bd, L) are core's own (core/src/mpc.c): its state lives in the
 * omc_controller, so a run's reset is omc_reset. */
typedef struct {
    int hp, hu, bound_all, compensate, sign_mode, ubar_mode;
    double sign_threshold[3];
    double u_max;
    int method, max_iter;
    double tol, tau;
    int polish;
    const double *F, *Mss, *Hr, *Gr, *Pz, *Pp;
    /* OMC_SIGN_ROBUST (docs/mpc.md sec. 11); S NULL: the body axes */
    double sign_on[3], sign_off[3], sign_ref[3];
    const double *S;
    /* offset-free MPC (docs/mpc.md sec. 12): observer 1 reads d_max, Ad, Bd, L */
    int observer;
    double d_max;
    const double *Ad, *Bd, *L;
} oms_mpc_spec;

/* Bytes for oms_mpc_init (0: bad horizons). */
size_t oms_mpc_size(const oms_mpc_spec *spec);
/* Assign and set up an omc_controller in memory (aligned to 8), and describe it as an
 * oms_controller.  Returns an omc_error. */
int oms_mpc_init(const oms_mpc_spec *spec, void *memory, size_t size, oms_controller *out);

/* PID: omnimpc.baselines.pid.PID (PI(D) per body axis, wheel mixing u = mix c,
 * conditional-integration anti-windup, optional friction feed-forward F sgn(x)), with its
 * gains and matrices as the Python object holds them.  Caller-owned, no heap. */
typedef struct {
    double Kp[3], Ki[3], Kd[3];
    double mix[9];              /* 3x3 row-major: axis command c -> wheel voltages */
    double F[9];                /* 3x3 row-major: -Bd^-1 Kd (eq. 16) */
    int friction_feedforward;
    double u_max, T_s;
} oms_pid_spec;

typedef struct {
    oms_pid_spec spec;
    double integral[3], e_prev[3];
    int have_prev;
} oms_pid;

/* Copy spec into pid and describe it as an oms_controller (H_p = 1).  Returns OMS_OK or
 * OMS_ERR_NULL / OMS_ERR_PARAM (u_max or T_s not > 0). */
int oms_pid_init(const oms_pid_spec *spec, oms_pid *pid, oms_controller *out);

/* Everything a run needs besides its controller. */
typedef struct {
    omc_plant_params plant;     /* the plant's true parameters */
    omc_plant_config config;    /* its options */
    oms_guidance guide;
    double pose0[3];            /* start pose [m, m, rad], at rest */
    double duration;            /* longest run [s] */
    int stop_when_done;         /* end settle_time after the goals are done */
    double settle_time;         /* [s] */
    const double *noise;        /* rows of 3 wheel-speed noise values [rad/s], or NULL */
    long noise_rows;
} oms_run;

/* Metrics as in omnimpc.sweep.metrics (NaN where a metric does not apply). */
typedef struct {
    long rows;                  /* periods run */
    int completed;              /* goals: all reached; paths: max position error <= 0.1 m;
                                 * profiles: 1 */
    int n_arrivals;
    double arrivals[OMS_MAX_GOALS];        /* times [s] goals were reached */
    double max_abs_u;                      /* [V] */
    int nonfinite, fallbacks, max_iterations, max_status;
    /* goals (omnimpc.experiments.fig6.square_metrics) */
    double peak_position_error;            /* [m] */
    double max_orientation_error_deg;      /* after each transition settled; NaN: none */
    double heading_step_deg[OMS_MAX_GOALS], settling_time[OMS_MAX_GOALS];
    double error_at_arrival_deg[OMS_MAX_GOALS], overshoot_deg[OMS_MAX_GOALS];
    /* paths (omnimpc.experiments.compare.path_metrics) */
    double rms_position_error, max_position_error, max_heading_error_deg;
    /* sine (omnimpc.experiments.fig5.deadzone_metrics, vbar(t) at the row's time) */
    double deadzone_width, deadzone_span;
    /* steps (omnimpc.experiments.fig4): per step, mean abs error over its last 1 s and
     * the settling time into the 2 % + 5 mm/s band */
    double steady_error[2][3], settling_time_step[2];
    /* flags: stuck (true velocity 0) while the reference asks for motion, longest [s];
     * largest true |w| against the largest |wbar| */
    double stall_s;
    int stalled;                /* stall_s >= 1 s */
    double max_abs_w, max_abs_wbar;
    int spin;                   /* max_abs_w > max_abs_wbar + 1 rad/s */
} oms_metrics;

enum { OMS_OK = 0, OMS_ERR_NULL = 1, OMS_ERR_PARAM = 2, OMS_ERR_PLANT = 3,
       OMS_ERR_NOISE = 4 };

/* One run.  log: NULL, or log_rows x OMS_LOG_COLUMNS doubles (rows beyond log_rows are
 * not logged; the step and solve times are 0).  Returns OMS_OK or an error. */
int oms_run_one(const oms_run *run, oms_controller *ctrl, double *log, long log_rows,
                oms_metrics *m);
/* n runs: run i with ctrl[i] (reset first), logs[i] (NULL entries or logs NULL: none),
 * metrics into m[i].  Returns the number of runs that returned OMS_OK; status[i] (may be
 * NULL) holds each run's return code. */
int oms_run_batch(int n, const oms_run *runs, oms_controller *ctrl, double *const *logs,
                  long log_rows, oms_metrics *m, int *status);

unsigned long oms_sizeof_run(void);
unsigned long oms_sizeof_metrics(void);
unsigned long oms_sizeof_controller(void);
unsigned long oms_sizeof_pid(void);

#ifdef __cplusplus
}
#endif
#endif
