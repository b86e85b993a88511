/*
 * omc_plant.c - see omc_plant.h.  Every function mirrors the method of
 * src/omnimpc/plant.py named in its comment; where a substep would repeat work
 * that is fixed over a sample (u, h and the armature weights), the work is done
 * once per sample (build_maps), so the arithmetic agrees with Python to rounding,
 * not bit for bit (compile with -ffp-contract=off: no fused multiply-adds).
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
    s->inv_mass[0] = 1.0 / p->M; s->inv_mass[1] = 1.0 / p->M; s->inv_mass[2] = 1.0 / p->I_n;
    s->emf_gain = p->K_v * p->l / p->r;
    s->inv_R_a = 1.0 / p->R_a;
    s->force_gain = p->l * p->K_t / p->r;
    s->inv_r = 1.0 / p->r;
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
        out[i] = (u[i] - s->emf_gain * rim[i]) * s->inv_R_a;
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

/* Motors.current's weights for a step h: the current's mean over the step ([1]) and its
 * value after it ([0]); the same for every substep of a sample, so computed once per sample */
static void current_weights(const omc_plant *s, double h, double w[2])
{
    double tau = s->p.L_a / s->p.R_a;
    double decay = tau > 0.0 ? exp(-h / tau) : 0.0;
    w[1] = tau / h * (1.0 - decay);
    w[0] = decay;
}

/* The substep's forces and currents as affine maps, built once per sample (u and h are
 * held over a sample).  Body forces F = G f (eqs. 7-9) of the wheel forces f (eqs. 10-12):
 *   without armature: f = k_u u - k_d G' x, so F = Fu + Fx x;
 *   with it (Plant._current, eq. 11 solved exactly): the mean current over the substep is
 *   i = (1 - w) i_ss(x) + w i0 with i_ss(x) = (u - K_v l G' x / r) / R_a, f = (l K_t / r) i,
 *   so F = Fu + Fx x + Fc i0, and the current after the substep is Ju + Jx x + w_end i0.
 * Wheel angles grow by W mean over a substep (W = G' h / r). */
typedef struct {
    double Fu[3], Fx[3][3], Fc[3][3];
    double Ju[3], Jx[3][3], w_end;
    double W[3][3];
} sample_maps;

static void build_maps(const omc_plant *s, const double u[3], double h, const double wts[2],
                       sample_maps *m)
{
    int i, j, k;
    double f_u[3];
    const double (*G)[3] = s->G;
    if (s->cfg.electrical) {
        const double wm = wts[1], we = wts[0];
        double iu[3], ix[3][3]; /* i_ss = iu + ix x */
        for (i = 0; i < 3; i++) {
            iu[i] = u[i] * s->inv_R_a;
            for (k = 0; k < 3; k++)
                ix[i][k] = -s->emf_gain * s->inv_R_a * G[k][i];
        }
        for (j = 0; j < 3; j++) {
            m->Fu[j] = 0.0;
            for (k = 0; k < 3; k++) {
                m->Fx[j][k] = 0.0;
                m->Fc[j][k] = G[j][k] * s->force_gain * wm;
            }
            for (i = 0; i < 3; i++) {
                double gi = G[j][i] * s->force_gain * (1.0 - wm);
                m->Fu[j] += gi * iu[i];
                for (k = 0; k < 3; k++)
                    m->Fx[j][k] += gi * ix[i][k];
            }
        }
        for (i = 0; i < 3; i++) {
            m->Ju[i] = (1.0 - we) * iu[i];
            for (k = 0; k < 3; k++)
                m->Jx[i][k] = (1.0 - we) * ix[i][k];
        }
        m->w_end = we;
    } else {
        for (i = 0; i < 3; i++)
            f_u[i] = s->k_u * u[i];
        for (j = 0; j < 3; j++) {
            m->Fu[j] = G[j][0] * f_u[0] + G[j][1] * f_u[1] + G[j][2] * f_u[2];
            for (k = 0; k < 3; k++) {
                m->Fx[j][k] = -s->k_d * (G[j][0] * G[k][0] + G[j][1] * G[k][1]
                                         + G[j][2] * G[k][2]);
                m->Fc[j][k] = 0.0;
            }
        }
        for (i = 0; i < 3; i++) {
            m->Ju[i] = 0.0;
            for (k = 0; k < 3; k++)
                m->Jx[i][k] = 0.0;
        }
        m->w_end = 0.0;
    }
    for (i = 0; i < 3; i++)
        for (k = 0; k < 3; k++)
            m->W[i][k] = G[k][i] * s->inv_r * h;
}

static void mat_vec_add(const double A[3][3], const double x[3], const double b[3],
                        double out[3])
{
    int i;
    for (i = 0; i < 3; i++)
        out[i] = b[i] + A[i][0] * x[0] + A[i][1] * x[1] + A[i][2] * x[2];
}

/* Plant._accel: body accelerations from the forces F with the friction direction regime
 * held (0: stuck), eqs. (4)-(6) */
static void accel(const omc_plant *s, const double F[3], const double x[3],
                  const double regime[3], double acc[3])
{
    int j;
    for (j = 0; j < 3; j++)
        acc[j] = regime[j] != 0.0
                     ? (F[j] - s->B[j] * x[j] - s->C[j] * regime[j]) * s->inv_mass[j]
                     : 0.0;
}

/* sin(x)/x and (1 - cos x)/x from their Taylor series to x^10 and x^9: for |x| <= 0.1
 * the first term left out is below 2e-22 (relative), so the sums are exact to rounding */
#define OMC_SMALL_ANGLE 0.1
static void sinc_cosc(double x, double *sx, double *cx)
{
    double x2 = x * x;
    *sx = 1.0 - x2 * (1.0 / 6.0) * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0)
          * (1.0 - x2 * (1.0 / 72.0) * (1.0 - x2 * (1.0 / 110.0)))));
    *cx = 0.5 * x * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2
          * (1.0 / 56.0) * (1.0 - x2 * (1.0 / 90.0)))));
}

/* model.integrate_pose: the exact flow of eq. (1) under a constant body twist, with
 * cos/sin of the heading carried in s (omc_plant_step sets them from pose[2]) */
static void integrate_pose(omc_plant *s, const double tw[3], double dt)
{
    double v = tw[0], vn = tw[1], w = tw[2];
    double wt = w * dt, s_over, c_over, dxb, dyb, cw, sw;
    double c = s->cos_theta, sn = s->sin_theta;
    if (fabs(wt) <= OMC_SMALL_ANGLE) { /* sin(wt)/w = dt sinc, (1 - cos(wt))/w = dt cosc */
        double sx, cx;
        sinc_cosc(wt, &sx, &cx);
        s_over = dt * sx;
        c_over = dt * cx;
        sw = wt * sx;
        cw = 1.0 - wt * cx;
    } else {
        sw = sin(wt);
        cw = cos(wt);
        s_over = sw / w;
        c_over = (1.0 - cw) / w;
    }
    dxb = s_over * v - c_over * vn;
    dyb = c_over * v + s_over * vn;
    s->pose[0] = s->pose[0] + c * dxb - sn * dyb;
    s->pose[1] = s->pose[1] + sn * dxb + c * dyb;
    s->pose[2] = s->pose[2] + wt;
    s->cos_theta = c * cw - sn * sw;
    s->sin_theta = sn * cw + c * sw;
}

/* Plant._substep: Heun's method with the friction direction held over h */
static void substep(omc_plant *s, const sample_maps *m, double h)
{
    double x_old[3], regime[3], a1[3], a2[3], base[3], F[3], x_pred[3], x_new[3], mean[3];
    double cur[3];
    int j;
    for (j = 0; j < 3; j++) {
        x_old[j] = s->x[j];
        cur[j] = s->current[j];
        regime[j] = x_old[j] != 0.0 ? copysign(1.0, x_old[j]) : 0.0;
    }
    /* both stages use the current's mean over the step from the same start current (it
     * settles in L_a/R_a = 66 us, much faster than the step) */
    mat_vec_add(m->Fc, cur, m->Fu, base);
    mat_vec_add(m->Fx, x_old, base, F);
    for (j = 0; j < 3; j++) {
        if (regime[j] == 0.0 && fabs(F[j]) > s->Cs[j]) {
            regime[j] = copysign(1.0, F[j]); /* net drive beats static friction */
        }
    }
    accel(s, F, x_old, regime, a1);
    for (j = 0; j < 3; j++)
        x_pred[j] = x_old[j] + h * a1[j];
    mat_vec_add(m->Fx, x_pred, base, F);
    accel(s, F, x_pred, regime, a2);
    for (j = 0; j < 3; j++) {
        double nxt = x_old[j] + 0.5 * h * (a1[j] + a2[j]);
        /* Coulomb friction cannot drive the velocity through zero: stick */
        x_new[j] = nxt * regime[j] > 0.0 ? nxt : 0.0;
        mean[j] = (x_old[j] + x_new[j]) * 0.5;
    }
    integrate_pose(s, mean, h);
    for (j = 0; j < 3; j++) {
        s->wheel_angle[j] += m->W[j][0] * mean[0] + m->W[j][1] * mean[1]
                             + m->W[j][2] * mean[2];
        s->x[j] = x_new[j];
    }
    if (s->cfg.electrical) {
        double ij[3];
        mat_vec_add(m->Jx, x_new, m->Ju, ij);
        for (j = 0; j < 3; j++)
            s->current[j] = ij[j] + m->w_end * cur[j];
    }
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
    double u[3], ua[3], omega[3], h, wts[2];
    sample_maps maps;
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
    wts[0] = wts[1] = 0.0;
    if (s->cfg.electrical)
        current_weights(s, h, wts);
    build_maps(s, ua, h, wts, &maps);
    s->cos_theta = cos(s->pose[2]);
    s->sin_theta = sin(s->pose[2]);
    for (k = 0; k < n_sub; k++)
        substep(s, &maps, h);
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
