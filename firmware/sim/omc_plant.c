/*
 * omc_plant.c - see omc_plant.h.  Every function mirrors the method of
 * src/omnimpc/plant.py named in its comment, operation for operation
 * (compile with -ffp-contract=off: no fused multiply-adds, as in CPython).
 */
#include "omc_plant.h"

#include <math.h>
#include <stddef.h>

#define OMC_PI 3.14159265358979323846

void omc_plant_params_table1(omc_plant_params *p)
{
    p->M = 1.5; p->I_n = 0.025; p->b = 0.1; p->r = 0.035; p->delta = OMC_PI / 6;
    p->l = 19.0; p->L_a = 0.00011; p->R_a = 1.66; p->K_v = 0.0059; p->K_t = 0.0059;
    p->B_v = 2.0; p->B_vn = 1.5; p->B_w = 0.024; p->C_v = 1.2; p->C_vn = 0.8;
    p->C_w = 0.0035; p->Cs_v = 1.5; p->Cs_vn = 1.0; p->Cs_w = 0.004375;
    p->u_max = 6.0; p->T_s = 0.05;
}

void omc_plant_config_default(omc_plant_config *c)
{
    c->dt = 1e-3;
    c->electrical = 0;
    c->encoder_cpr = 0;
    c->input_delay = 0;
}

unsigned long omc_plant_size(void) { return (unsigned long)sizeof(omc_plant); }

static int finite_pos(double v) { return isfinite(v) && v > 0.0; }
static int finite_nonneg(double v) { return isfinite(v) && v >= 0.0; }

int omc_plant_init(omc_plant *s, const omc_plant_params *p, const omc_plant_config *c)
{
    double cd, sd;
    if (s == NULL || p == NULL || c == NULL)
        return OMC_PLANT_ERR_NULL;
    /* RobotParams.__post_init__ and PlantConfig.__post_init__ */
    if (!(finite_pos(p->M) && finite_pos(p->I_n) && finite_pos(p->b) && finite_pos(p->r)
          && finite_pos(p->l) && finite_pos(p->R_a) && finite_pos(p->K_v)
          && finite_pos(p->K_t) && finite_pos(p->u_max) && finite_pos(p->T_s)
          && isfinite(p->delta) && finite_nonneg(p->L_a) && finite_nonneg(p->B_v)
          && finite_nonneg(p->B_vn) && finite_nonneg(p->B_w) && finite_nonneg(p->C_v)
          && finite_nonneg(p->C_vn) && finite_nonneg(p->C_w) && p->Cs_v >= p->C_v
          && p->Cs_vn >= p->C_vn && p->Cs_w >= p->C_w && isfinite(p->Cs_v)
          && isfinite(p->Cs_vn) && isfinite(p->Cs_w)))
        return OMC_PLANT_ERR_PARAM;
    if (!(isfinite(c->dt) && c->dt > 0.0 && c->dt <= 0.05)
        || (c->input_delay != 0 && c->input_delay != 1))
        return OMC_PLANT_ERR_PARAM;
    s->p = *p;
    s->cfg = *c;
    /* params.wheel_matrix: [[0, c, -c], [-1, s, s], [b, b, b]] */
    cd = cos(p->delta);
    sd = sin(p->delta);
    s->G[0][0] = 0.0;  s->G[0][1] = cd;   s->G[0][2] = -cd;
    s->G[1][0] = -1.0; s->G[1][1] = sd;   s->G[1][2] = sd;
    s->G[2][0] = p->b; s->G[2][1] = p->b; s->G[2][2] = p->b;
    /* model.drive_gains: k_u = l K_t / (R_a r), k_d = l^2 K_t K_v / (R_a r^2) */
    s->k_u = p->l * p->K_t / (p->R_a * p->r);
    s->k_d = (p->l * p->l) * p->K_t * p->K_v / (p->R_a * (p->r * p->r));
    s->mass[0] = p->M;  s->mass[1] = p->M;  s->mass[2] = p->I_n;
    s->B[0] = p->B_v;   s->B[1] = p->B_vn;  s->B[2] = p->B_w;
    s->C[0] = p->C_v;   s->C[1] = p->C_vn;  s->C[2] = p->C_w;
    s->Cs[0] = p->Cs_v; s->Cs[1] = p->Cs_vn; s->Cs[2] = p->Cs_w;
    omc_plant_reset(s, NULL, NULL);
    return OMC_PLANT_OK;
}

/* Plant._rim_speeds: G' x */
static void rim_speeds(const omc_plant *s, const double x[3], double rim[3])
{
    int i;
    for (i = 0; i < 3; i++)
        rim[i] = s->G[0][i] * x[0] + s->G[1][i] * x[1] + s->G[2][i] * x[2];
}

/* Plant._steady_current: i = (u - K_v l rim / r) / R_a, eq. (11) at di/dt = 0 */
static void steady_current(const omc_plant *s, const double u[3], const double x[3],
                           double out[3])
{
    double rim[3];
    int i;
    rim_speeds(s, x, rim);
    for (i = 0; i < 3; i++)
        out[i] = (u[i] - s->p.K_v * s->p.l * rim[i] / s->p.r) / s->p.R_a;
}

void omc_plant_reset(omc_plant *s, const double pose[3], const double x[3])
{
    static const double zero[3] = {0.0, 0.0, 0.0};
    int i;
    s->t = 0.0;
    for (i = 0; i < 3; i++) {
        s->pose[i] = pose ? pose[i] : 0.0;
        s->x[i] = x ? x[i] : 0.0;
        s->current[i] = 0.0;
        s->wheel_angle[i] = 0.0;
        s->angle_at_sample[i] = 0.0;
        s->u_pending[i] = 0.0;
    }
    if (s->cfg.electrical)
        steady_current(s, zero, s->x, s->current);
}

/* Plant._wheel_forces: traction forces f [N], eqs. (10)-(12) */
static void wheel_forces(const omc_plant *s, const double u[3], const double x[3],
                         const double current[3], double f[3])
{
    int i;
    if (!s->cfg.electrical) {
        double rim[3];
        rim_speeds(s, x, rim);
        for (i = 0; i < 3; i++)
            f[i] = s->k_u * u[i] - s->k_d * rim[i];
        return;
    }
    for (i = 0; i < 3; i++)
        f[i] = s->p.l * s->p.K_t * current[i] / s->p.r;
}

/* Plant._current: eq. (11) solved exactly over h with the back-emf of x held;
 * the value after h, or (mean) the mean over the step */
static void armature_current(const omc_plant *s, const double u[3], double h,
                             const double x[3], int mean, double out[3])
{
    double tau = s->p.L_a / s->p.R_a;
    double decay = tau > 0.0 ? exp(-h / tau) : 0.0;
    double w = mean ? tau / h * (1.0 - decay) : decay;
    double i_ss[3];
    int i;
    steady_current(s, u, x, i_ss);
    for (i = 0; i < 3; i++)
        out[i] = i_ss[i] + (s->current[i] - i_ss[i]) * w;
}

/* Plant._accel: body accelerations with the friction direction regime held
 * (0: stuck), eqs. (4)-(9) */
static void accel(const omc_plant *s, const double u[3], const double x[3],
                  const double regime[3], const double current[3], double acc[3],
                  double forces[3])
{
    double f[3];
    int j;
    wheel_forces(s, u, x, current, f);
    for (j = 0; j < 3; j++) {
        double F = s->G[j][0] * f[0] + s->G[j][1] * f[1] + s->G[j][2] * f[2];
        forces[j] = F;
        acc[j] = 0.0;
        if (regime[j] != 0.0)
            acc[j] = (F - s->B[j] * x[j] - s->C[j] * regime[j]) / s->mass[j];
    }
}

/* model.integrate_pose: the exact flow of eq. (1) under a constant body twist */
static void integrate_pose(double pose[3], const double tw[3], double dt)
{
    double v = tw[0], vn = tw[1], w = tw[2];
    double wt = w * dt, s_over, c_over, dxb, dyb, c, sn, x = pose[0], y = pose[1];
    double theta = pose[2];
    if (fabs(wt) < 1e-6) { /* series of sin(wt)/w and (1 - cos(wt))/w */
        s_over = dt * (1.0 - wt * wt / 6.0);
        c_over = dt * (wt / 2.0 - pow(wt, 3.0) / 24.0);
    } else {
        s_over = sin(wt) / w;
        c_over = (1.0 - cos(wt)) / w;
    }
    dxb = s_over * v - c_over * vn;
    dyb = c_over * v + s_over * vn;
    c = cos(theta);
    sn = sin(theta);
    pose[0] = x + c * dxb - sn * dyb;
    pose[1] = y + sn * dxb + c * dyb;
    pose[2] = theta + wt;
}

/* Plant._substep: Heun's method with the friction direction held over h */
static void substep(omc_plant *s, const double u[3], double h)
{
    double x_old[3], regime[3], a1[3], a2[3], forces[3], unused[3], x_pred[3], x_new[3];
    double mean[3], rim[3], cur0[3], cur1[3];
    const int el = s->cfg.electrical;
    int j, breakaway = 0;
    for (j = 0; j < 3; j++)
        x_old[j] = s->x[j];
    if (el)
        armature_current(s, u, h, x_old, 1, cur0);
    for (j = 0; j < 3; j++)
        regime[j] = x_old[j] != 0.0 ? copysign(1.0, x_old[j]) : 0.0;
    accel(s, u, x_old, regime, cur0, a1, forces);
    for (j = 0; j < 3; j++) {
        if (regime[j] == 0.0 && fabs(forces[j]) > s->Cs[j]) {
            regime[j] = copysign(1.0, forces[j]); /* net drive beats static friction */
            breakaway = 1;
        }
    }
    if (breakaway)
        accel(s, u, x_old, regime, cur0, a1, unused);
    for (j = 0; j < 3; j++)
        x_pred[j] = x_old[j] + h * a1[j];
    if (el)
        armature_current(s, u, h, x_pred, 1, cur1);
    accel(s, u, x_pred, regime, cur1, a2, unused);
    for (j = 0; j < 3; j++) {
        double nxt = x_old[j] + 0.5 * h * (a1[j] + a2[j]);
        /* Coulomb friction cannot drive the velocity through zero: stick */
        x_new[j] = nxt * regime[j] > 0.0 ? nxt : 0.0;
    }
    for (j = 0; j < 3; j++)
        mean[j] = (x_old[j] + x_new[j]) * 0.5;
    integrate_pose(s->pose, mean, h);
    rim_speeds(s, mean, rim);
    for (j = 0; j < 3; j++)
        s->wheel_angle[j] += rim[j] / s->p.r * h;
    for (j = 0; j < 3; j++)
        s->x[j] = x_new[j];
    if (el)
        armature_current(s, u, h, x_new, 0, s->current);
}

/* numpy.linalg.solve(G', r omega): body twist from wheel speeds (model.body_twist),
 * Gaussian elimination with partial pivoting */
static void body_twist(const omc_plant *s, const double omega[3], double x[3])
{
    double a[3][4];
    int i, j, k;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++)
            a[i][j] = s->G[j][i];
        a[i][3] = s->p.r * omega[i];
    }
    for (k = 0; k < 3; k++) {
        int piv = k;
        for (i = k + 1; i < 3; i++)
            if (fabs(a[i][k]) > fabs(a[piv][k]))
                piv = i;
        if (piv != k)
            for (j = 0; j < 4; j++) {
                double tmp = a[k][j];
                a[k][j] = a[piv][j];
                a[piv][j] = tmp;
            }
        for (i = k + 1; i < 3; i++) {
            double m = a[i][k] / a[k][k];
            for (j = k; j < 4; j++)
                a[i][j] -= m * a[k][j];
        }
    }
    for (i = 2; i >= 0; i--) {
        double acc = a[i][3];
        for (j = i + 1; j < 3; j++)
            acc -= a[i][j] * x[j];
        x[i] = acc / a[i][i];
    }
}

void omc_plant_counts(const omc_plant *s, int64_t counts[3])
{
    int i;
    for (i = 0; i < 3; i++) {
        if (s->cfg.encoder_cpr == 0) {
            counts[i] = 0;
        } else {
            double q = 2.0 * OMC_PI / (double)s->cfg.encoder_cpr;
            counts[i] = (int64_t)floor(s->wheel_angle[i] / q);
        }
    }
}

/* Plant.step + Plant._measure */
int omc_plant_step(omc_plant *s, const double u_in[3], double T, omc_plant_meas *m)
{
    double u[3], ua[3], omega[3], h;
    long n_sub, k;
    int i;
    if (s == NULL || u_in == NULL)
        return OMC_PLANT_ERR_NULL;
    for (i = 0; i < 3; i++)
        if (!isfinite(u_in[i]))
            return OMC_PLANT_ERR_INPUT;
    if (T <= 0.0)
        T = s->p.T_s;
    if (!isfinite(T))
        return OMC_PLANT_ERR_INPUT;
    for (i = 0; i < 3; i++)
        u[i] = u_in[i];
    if (s->cfg.input_delay)
        for (i = 0; i < 3; i++) {
            double tmp = s->u_pending[i];
            s->u_pending[i] = u[i];
            u[i] = tmp;
        }
    for (i = 0; i < 3; i++) /* numpy.clip */
        ua[i] = u[i] < -s->p.u_max ? -s->p.u_max : (u[i] > s->p.u_max ? s->p.u_max : u[i]);
    n_sub = (long)nearbyint(T / s->cfg.dt); /* Python round(): half to even */
    if (n_sub < 1)
        n_sub = 1;
    h = T / (double)n_sub;
    for (k = 0; k < n_sub; k++)
        substep(s, ua, h);
    s->t += T;
    /* Plant._measure */
    if (s->cfg.encoder_cpr == 0) {
        double rim[3];
        rim_speeds(s, s->x, rim);
        for (i = 0; i < 3; i++)
            omega[i] = rim[i] / s->p.r;
    } else {
        double q = 2.0 * OMC_PI / (double)s->cfg.encoder_cpr;
        for (i = 0; i < 3; i++) {
            double now = floor(s->wheel_angle[i] / q), then = floor(s->angle_at_sample[i] / q);
            omega[i] = (now - then) * q / T;
        }
    }
    for (i = 0; i < 3; i++)
        s->angle_at_sample[i] = s->wheel_angle[i];
    if (m != NULL) {
        if (s->cfg.encoder_cpr == 0)
            for (i = 0; i < 3; i++)
                m->x[i] = s->x[i];
        else
            body_twist(s, omega, m->x);
        for (i = 0; i < 3; i++) {
            m->pose[i] = s->pose[i];
            m->u_applied[i] = ua[i];
            m->wheel_speeds[i] = omega[i];
        }
        m->t = s->t;
    }
    return OMC_PLANT_OK;
}
