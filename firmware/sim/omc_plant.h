/*
 * omc_plant.h - the simulated robot of omnimpc.plant (src/omnimpc/plant.py) in C99:
 * body dynamics with stick-slip friction per body axis (eqs. 4-6 plus a
 * break-away level Cs >= C), wheel forces of the motors (eqs. 10-12, the
 * armature current of eq. 11 optional), the wheel matrix G of eqs. (7)-(9),
 * the exact SE(2) pose flow of eq. (1), voltage saturation, optional
 * one-sample input delay and encoder quantisation.
 *
 * A port of the Python arithmetic, so that the two agree to rounding
 * (tests/test_firmware_plant.py checks 1e-9).  Where it saves time it is not
 * the same operation order: divisions by constants are multiplications by their
 * reciprocals, and the pose flow of a substep takes sin and cos of the small
 * angle w h from their Taylor series and carries cos/sin(theta) through the
 * substeps of a sample by rotation (recomputed at every sample).  No
 * globals, no allocation, no I/O: every plant is a caller-owned struct, so the
 * firmware's simulation HAL and a batch simulator can hold as many as they like.
 * Gaussian wheel-speed noise of omnimpc.plant is not ported (noise off).
 */
#ifndef OMC_PLANT_H
#define OMC_PLANT_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Robot parameters, SI units, the fields and order of omnimpc.params.RobotParams. */
typedef struct {
    double M, I_n, b, r, delta, l, L_a, R_a, K_v, K_t;
    double B_v, B_vn, B_w, C_v, C_vn, C_w, Cs_v, Cs_vn, Cs_w;
    double u_max, T_s;
} omc_plant_params;

/* Options of omnimpc.plant.PlantConfig (noise_std and seed not ported). */
typedef struct {
    double dt;              /* integration step [s], (0, 0.05] */
    int electrical;         /* integrate the armature current (L_a) */
    uint32_t encoder_cpr;   /* counts per wheel revolution; 0: exact velocities */
    int input_delay;        /* 0 or 1 samples */
} omc_plant_config;

typedef struct {
    double x[3];            /* measured body velocities [m/s, m/s, rad/s] */
    double pose[3];         /* true pose [m, m, rad] */
    double u_applied[3];    /* voltages applied over the sample [V] */
    double t;               /* time at the end of the sample [s] */
    double wheel_speeds[3]; /* measured wheel speeds [rad/s] */
} omc_plant_meas;

typedef struct {
    omc_plant_params p;
    omc_plant_config cfg;
    double G[3][3];         /* wheel matrix, eqs. (7)-(9): rows F_v, F_vn, Gamma */
    double k_u, k_d;        /* drive gains of eqs. (10)-(12) with L_a = 0 */
    double mass[3], B[3], C[3], Cs[3];
    double t;
    double pose[3];
    double x[3];            /* true body velocities */
    double current[3];      /* armature currents [A] */
    double wheel_angle[3];  /* wheel shaft angles [rad] */
    double angle_at_sample[3];
    double u_pending[3];    /* input_delay = 1: the voltages of the previous step */
    /* constants of the substep, computed once (multiplications instead of divisions) */
    double inv_mass[3];     /* 1 / mass */
    double emf_gain;        /* K_v l / r: back-emf per rim speed [V s/m] */
    double inv_R_a;         /* 1 / R_a */
    double force_gain;      /* l K_t / r: rim force per armature current [N/A] */
    double inv_r;           /* 1 / r */
    double cos_theta, sin_theta; /* of pose[2], carried through the substeps of a sample */
} omc_plant;

enum { OMC_PLANT_OK = 0, OMC_PLANT_ERR_NULL = 1, OMC_PLANT_ERR_PARAM = 2,
       OMC_PLANT_ERR_INPUT = 3 };

/* Table I of the paper with the plant's break-away levels (omnimpc.params.TABLE_I). */
void omc_plant_params_table1(omc_plant_params *p);
/* PlantConfig() defaults: dt 1e-3, no armature, exact velocities, no delay. */
void omc_plant_config_default(omc_plant_config *c);
/* Check p and c, set the plant up and reset it at the origin, at rest. */
int omc_plant_init(omc_plant *s, const omc_plant_params *p, const omc_plant_config *c);
/* Place the robot at pose [m, m, rad] with body velocity x (NULL: zeros), time 0. */
void omc_plant_reset(omc_plant *s, const double pose[3], const double x[3]);
/* Hold u [V] (saturated at +-u_max) for T [s] (T <= 0: T_s) and measure into *m
 * (may be NULL).  OMC_PLANT_ERR_INPUT for non-finite u or T. */
int omc_plant_step(omc_plant *s, const double u[3], double T, omc_plant_meas *m);
/* Cumulative encoder counts floor(angle / (2 pi / cpr)) (0 when cpr is 0). */
void omc_plant_counts(const omc_plant *s, int64_t counts[3]);
/* sizeof(omc_plant), for bindings that allocate it. */
unsigned long omc_plant_size(void);

#ifdef __cplusplus
}
#endif
#endif
