/*
 * loop.c - see omnimpc_sim/loop.h.  Each function names the Python code it ports
 * (src/omnimpc/guidance.py, cascade.py, loop.py and the metrics of
 * src/omnimpc/sweep/metrics.py), operation for operation.
 */
#include "omnimpc_sim/loop.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#define OMS_PI 3.14159265358979323846
#define OMS_DEG (180.0 / OMS_PI)

unsigned long oms_sizeof_run(void) { return (unsigned long)sizeof(oms_run); }
unsigned long oms_sizeof_metrics(void) { return (unsigned long)sizeof(oms_metrics); }
unsigned long oms_sizeof_controller(void) { return (unsigned long)sizeof(oms_controller); }
unsigned long oms_sizeof_pid(void) { return (unsigned long)sizeof(oms_pid); }

/* ---- the MPC adapter: omc_step of core/src/mpc.c -------------------------------- */

static void mpc_config(const oms_mpc_spec *s, omc_config *c)
{
    int i;
    omc_default_config(c);
    c->hp = s->hp;
    c->hu = s->hu;
    c->bound_all = s->bound_all;
    c->compensate = s->compensate;
    c->sign_mode = s->sign_mode;
    c->ubar_mode = s->ubar_mode;
    c->sign_threshold[0] = s->sign_threshold[0];
    c->sign_threshold[1] = s->sign_threshold[1];
    c->sign_threshold[2] = s->sign_threshold[2];
    c->u_max = s->u_max;
    c->qp.method = s->method;
    c->qp.max_iter = s->max_iter;
    c->qp.tol = s->tol;
    c->qp.tau = s->tau;
    c->qp.polish = s->polish;
    for (i = 0; i < 3; i++) {
        c->sign_on[i] = s->sign_on[i];
        c->sign_off[i] = s->sign_off[i];
        c->sign_ref[i] = s->sign_ref[i];
    }
    c->observer = s->observer;
    c->d_max = s->d_max;
}

size_t oms_mpc_size(const oms_mpc_spec *spec)
{
    omc_config c;
    if (spec == NULL)
        return 0;
    mpc_config(spec, &c);
    return omc_calculate_size(&c);
}

static int mpc_step(void *self, const double x[3], const double *xbar, oms_control *out)
{
    omc_result r;
    int i, rc = omc_step((omc_controller *)self, x, xbar, NULL, &r);
    for (i = 0; i < 3; i++) {
        out->u[i] = r.u[i];
        out->u_c[i] = r.u_c[i];
        out->u_f[i] = r.u_f[i];
    }
    out->status = r.status;
    out->iterations = r.iterations;
    out->fallback = r.fallback;
    return rc;
}

static void mpc_reset(void *self) { omc_reset((omc_controller *)self); }

int oms_mpc_init(const oms_mpc_spec *spec, void *memory, size_t size, oms_controller *out)
{
    omc_config c;
    omc_controller *ctrl = NULL;
    omc_data d;
    int err;
    if (spec == NULL || out == NULL)
        return OMC_ERR_NULL;
    if (spec->ubar_mode == OMC_UBAR_GIVEN) /* the loop has no input references to give */
        return OMC_ERR_DATA;
    mpc_config(spec, &c);
    err = omc_assign(&c, memory, size, &ctrl);
    if (err != OMC_OK)
        return err;
    d.F = spec->F;
    d.Mss = spec->Mss;
    d.Hr = spec->Hr;
    d.Gr = spec->Gr;
    d.Pz = spec->Pz;
    d.Pp = spec->Pp;
    d.S = spec->S;
    d.Ad = spec->Ad;
    d.Bd = spec->Bd;
    d.L = spec->L;
    err = omc_setup(ctrl, &d);
    if (err != OMC_OK)
        return err;
    out->hp = spec->hp;
    out->self = ctrl;
    out->step = mpc_step;
    out->reset = mpc_reset;
    return OMC_OK;
}

/* ---- the PID adapter: omnimpc.baselines.pid.PID.step, operation for operation ---- */

static double sign_of(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); } /* np.sign */

/* mix @ v for a row-major 3x3 */
static void mat3_vec(const double *A, const double v[3], double out[3])
{
    int i;
    for (i = 0; i < 3; i++)
        out[i] = A[3 * i] * v[0] + A[3 * i + 1] * v[1] + A[3 * i + 2] * v[2];
}

static int pid_step(void *self, const double x[3], const double *xbar, oms_control *out)
{
    oms_pid *p = (oms_pid *)self;
    const oms_pid_spec *s = &p->spec;
    double e[3], de[3], c[3], sg[3], u_f[3], u_c[3], u_raw[3];
    int i, j, saturated[3], any = 0;
    memset(out, 0, sizeof(*out));
    for (i = 0; i < 3; i++)
        if (!isfinite(x[i]) || !isfinite(xbar[i])) {
            out->status = OMC_STATUS_INVALID_INPUT;
            out->fallback = 1;
            return 0;
        }
    for (i = 0; i < 3; i++) {
        e[i] = xbar[i] - x[i];
        de[i] = p->have_prev ? (e[i] - p->e_prev[i]) / s->T_s : 0.0;
        p->e_prev[i] = e[i];
    }
    p->have_prev = 1;
    for (i = 0; i < 3; i++) {
        c[i] = s->Kp[i] * e[i] + s->Ki[i] * p->integral[i] + s->Kd[i] * de[i];
        sg[i] = sign_of(x[i]);
    }
    if (s->friction_feedforward)
        mat3_vec(s->F, sg, u_f);
    else
        u_f[0] = u_f[1] = u_f[2] = 0.0;
    mat3_vec(s->mix, c, u_c);
    for (i = 0; i < 3; i++) {
        u_raw[i] = u_c[i] + u_f[i];
        out->u[i] = u_raw[i] < -s->u_max ? -s->u_max : (u_raw[i] > s->u_max ? s->u_max : u_raw[i]);
        saturated[i] = fabs(u_raw[i]) > s->u_max;
        any |= saturated[i];
    }
    if (any) { /* integrate only axes whose error does not push a saturated wheel further */
        for (j = 0; j < 3; j++) {
            double push = 0.0;
            for (i = 0; i < 3; i++)
                if (saturated[i])
                    push += s->mix[3 * i + j] * sign_of(u_raw[i]);
            p->integral[j] += s->T_s * e[j] * (sign_of(e[j]) * sign_of(push) <= 0.0 ? 1.0 : 0.0);
        }
    } else {
        for (j = 0; j < 3; j++)
            p->integral[j] += s->T_s * e[j];
    }
    for (i = 0; i < 3; i++) {
        out->u_c[i] = out->u[i] - u_f[i];
        out->u_f[i] = u_f[i];
    }
    return 0;
}

static void pid_reset(void *self)
{
    oms_pid *p = (oms_pid *)self;
    int i;
    for (i = 0; i < 3; i++)
        p->integral[i] = p->e_prev[i] = 0.0;
    p->have_prev = 0;
}

int oms_pid_init(const oms_pid_spec *spec, oms_pid *pid, oms_controller *out)
{
    if (spec == NULL || pid == NULL || out == NULL)
        return OMS_ERR_NULL;
    if (!(spec->u_max > 0.0) || !(spec->T_s > 0.0))
        return OMS_ERR_PARAM;
    pid->spec = *spec;
    pid_reset(pid);
    out->hp = 1;
    out->self = pid;
    out->step = pid_step;
    out->reset = pid_reset;
    return OMS_OK;
}

/* ---- guidance (omnimpc.guidance) ---------------------------------------------- */

typedef struct {
    int index;        /* GoalGuidance.index */
} guide_state;

/* body_references: world rows [vx, vy, w] -> body by R_o(theta), eq. (30) */
static void to_body(double theta, const double world[3], double out[3])
{
    double c = cos(theta), s = sin(theta);
    out[0] = c * world[0] + s * world[1];
    out[1] = -s * world[0] + c * world[1];
    out[2] = world[2];
}

/* GoalGuidance._reached */
static int goal_reached(const oms_guidance *g, int index, const double pose[3])
{
    const double *goal = g->goals[index];
    double dx = goal[0] - pose[0], dy = goal[1] - pose[1], sx, sy, lx, ly;
    if (hypot(dx, dy) <= g->tolerance)
        return 1;
    sx = index == 0 ? g->start[0] : g->goals[index - 1][0];
    sy = index == 0 ? g->start[1] : g->goals[index - 1][1];
    lx = goal[0] - sx;
    ly = goal[1] - sy;
    return (lx * lx + ly * ly) > 0.0
           && (pose[0] - sx) * lx + (pose[1] - sy) * ly > (lx * lx + ly * ly);
}

/* CirclePath.pose / rate and FigureEightPath.pose / rate */
static void path_pose(const oms_guidance *g, double t, double p[3])
{
    if (g->kind == OMS_GUIDE_CIRCLE) {
        double omega = g->speed / g->radius, a = omega * t - OMS_PI / 2;
        p[0] = g->centre[0] + g->radius * cos(a);
        p[1] = g->centre[1] + g->radius * sin(a);
        p[2] = g->tangent ? a + OMS_PI / 2 : 0.0;
    } else {
        double a = 2 * OMS_PI / g->period;
        p[0] = g->size * sin(a * t);
        p[1] = 0.5 * g->size * sin(2 * a * t);
        p[2] = 0.0;
    }
}

static void path_rate(const oms_guidance *g, double t, double r[3])
{
    if (g->kind == OMS_GUIDE_CIRCLE) {
        double omega = g->speed / g->radius, a = omega * t - OMS_PI / 2;
        r[0] = -g->radius * omega * sin(a);
        r[1] = g->radius * omega * cos(a);
        r[2] = g->tangent ? omega : 0.0;
    } else {
        double a = 2 * OMS_PI / g->period;
        r[0] = g->size * a * cos(a * t);
        r[1] = g->size * a * cos(2 * a * t);
        r[2] = 0.0;
    }
}

/* the profiles of omnimpc.experiments.fig5.reference and fig4.step_profile */
static void profile(const oms_guidance *g, double t, double out[3])
{
    int i;
    if (g->kind == OMS_GUIDE_SINE) {
        out[0] = g->amplitude * sin(2.0 * OMS_PI * t / g->period);
        out[1] = 0.0;
        out[2] = 0.0;
    } else {
        for (i = 0; i < 3; i++)
            out[i] = t < g->step_s ? g->first[i] : g->second[i];
    }
}

static int guide_done(const oms_guidance *g, const guide_state *st)
{
    return g->kind == OMS_GUIDE_GOALS && st->index >= g->n_goals;
}

/* Guidance.references: xbar (hp rows) for the pose at time t; arrival times into m */
static void references(const oms_guidance *g, guide_state *st, double t, const double pose[3],
                       int hp, double *xbar, oms_metrics *m)
{
    int j;
    if (g->kind == OMS_GUIDE_GOALS) {
        const double *goal;
        double theta = pose[2], e[3], b[3];
        while (st->index < g->n_goals && goal_reached(g, st->index, pose)) {
            m->arrivals[m->n_arrivals++] = t;
            st->index++;
        }
        goal = g->goals[st->index < g->n_goals ? st->index : g->n_goals - 1];
        if (st->index >= g->n_goals) {
            e[0] = 0.0;
            e[1] = 0.0;
        } else {
            double phi = atan2(goal[1] - pose[1], goal[0] - pose[0]); /* eq. (32) */
            e[0] = goal[3] * cos(phi);                                 /* eq. (31) */
            e[1] = goal[3] * sin(phi);
        }
        e[2] = goal[2] - theta;
        to_body(theta, e, b); /* eq. (30), one goal for all j */
        for (j = 0; j < hp; j++) {
            xbar[3 * j] = b[0];
            xbar[3 * j + 1] = b[1];
            xbar[3 * j + 2] = b[2];
        }
    } else if (g->kind == OMS_GUIDE_CIRCLE || g->kind == OMS_GUIDE_FIGURE8) {
        const double gains[3] = {g->k_p, g->k_p, g->k_theta};
        for (j = 1; j <= hp; j++) {
            double tj = t + j * g->T_s, r[3], pd[3], w[3];
            int i;
            path_rate(g, tj, r);
            path_pose(g, tj, pd);
            for (i = 0; i < 3; i++)
                w[i] = r[i] + gains[i] * (pd[i] - pose[i]);
            to_body(pose[2], w, xbar + 3 * (j - 1));
        }
    } else {
        for (j = 1; j <= hp; j++)
            profile(g, t + j * g->T_s, xbar + 3 * (j - 1));
    }
}

/* ---- metrics (omnimpc.sweep.metrics) ------------------------------------------ */

typedef struct {
    /* goals: per leg */
    int leg_rows[OMS_MAX_GOALS], leg_settled[OMS_MAX_GOALS];
    double leg_post[OMS_MAX_GOALS], leg_min_signed[OMS_MAX_GOALS], leg_last_err[OMS_MAX_GOALS];
    /* paths */
    double sum_d2;
    /* sine: the current episode at rest */
    int ep_open, ep_stuck;
    double ep_min, ep_max;
    /* steps */
    int tail_n[2];
    double tail_sum[2][3], last_out[2];
    int any_out[2];
    /* stall */
    long stall_run, stall_max;
} metric_state;

static double nan_value(void) { return nan(""); }

static void metrics_init(oms_metrics *m, metric_state *s, const oms_run *run)
{
    int i;
    const double nanv = nan_value();
    memset(m, 0, sizeof(*m));
    memset(s, 0, sizeof(*s));
    m->peak_position_error = run->guide.kind == OMS_GUIDE_GOALS ? 0.0 : nanv;
    m->max_orientation_error_deg = nanv;
    for (i = 0; i < OMS_MAX_GOALS; i++) {
        m->arrivals[i] = nanv;
        m->heading_step_deg[i] = nanv;
        m->settling_time[i] = nanv;
        m->error_at_arrival_deg[i] = nanv;
        m->overshoot_deg[i] = nanv;
    }
    m->rms_position_error = m->max_position_error = m->max_heading_error_deg = nanv;
    if (run->guide.kind == OMS_GUIDE_CIRCLE || run->guide.kind == OMS_GUIDE_FIGURE8)
        m->max_position_error = m->max_heading_error_deg = 0.0;
    m->deadzone_width = m->deadzone_span = run->guide.kind == OMS_GUIDE_SINE ? 0.0 : nanv;
    for (i = 0; i < 2; i++) {
        m->steady_error[i][0] = m->steady_error[i][1] = m->steady_error[i][2] = nanv;
        m->settling_time_step[i] = nanv;
    }
}

/* fig6.segment_distance for one point */
static double segment_distance(const double p[2], const double a[2], const double b[2])
{
    double d0 = b[0] - a[0], d1 = b[1] - a[1], dd = d0 * d0 + d1 * d1, s;
    s = ((p[0] - a[0]) * d0 + (p[1] - a[1]) * d1) / (dd > 1e-300 ? dd : 1e-300);
    s = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
    return hypot(p[0] - (a[0] + s * d0), p[1] - (a[1] + s * d1));
}

static void close_episode(oms_metrics *m, metric_state *s)
{
    if (s->ep_open && s->ep_stuck && s->ep_max - s->ep_min > m->deadzone_span)
        m->deadzone_span = s->ep_max - s->ep_min;
    s->ep_open = 0;
    s->ep_stuck = 0;
}

/* one log row's contribution; leg: the guidance's goal index after this row's update */
static void metrics_row(const oms_run *run, oms_metrics *m, metric_state *s, double t,
                        const double pose[3], const double x[3], const double x_true[3],
                        const double xbar0[3], const double u[3], const oms_control *c,
                        int leg)
{
    const oms_guidance *g = &run->guide;
    int i;
    for (i = 0; i < 3; i++)
        if (fabs(u[i]) > m->max_abs_u)
            m->max_abs_u = fabs(u[i]);
    if (c->fallback)
        m->fallbacks++;
    if (c->iterations > m->max_iterations)
        m->max_iterations = c->iterations;
    if (c->status > m->max_status)
        m->max_status = c->status;
    if (fabs(x_true[2]) > m->max_abs_w)
        m->max_abs_w = fabs(x_true[2]);
    if (fabs(xbar0[2]) > m->max_abs_wbar)
        m->max_abs_wbar = fabs(xbar0[2]);
    {
        int moving_ref = hypot(xbar0[0], xbar0[1]) >= 0.05 || fabs(xbar0[2]) >= 0.1;
        int at_rest = x_true[0] == 0.0 && x_true[1] == 0.0 && x_true[2] == 0.0;
        s->stall_run = (moving_ref && at_rest) ? s->stall_run + 1 : 0;
        if (s->stall_run > s->stall_max)
            s->stall_max = s->stall_run;
    }
    if (g->kind == OMS_GUIDE_GOALS) {
        if (leg < g->n_goals) {
            const double *goal = g->goals[leg];
            double a[2], b[2], prev, step, err, sign, d;
            a[0] = leg == 0 ? g->start[0] : g->goals[leg - 1][0];
            a[1] = leg == 0 ? g->start[1] : g->goals[leg - 1][1];
            b[0] = goal[0];
            b[1] = goal[1];
            d = segment_distance(pose, a, b);
            if (d > m->peak_position_error)
                m->peak_position_error = d;
            prev = leg == 0 ? run->pose0[2] : g->goals[leg - 1][2];
            err = (goal[2] - pose[2]) * OMS_DEG;
            step = fabs((goal[2] - prev) * OMS_DEG);
            sign = step > 0.0 ? copysign(1.0, goal[2] - prev) : 1.0;
            if (s->leg_rows[leg] == 0 || err * sign < s->leg_min_signed[leg])
                s->leg_min_signed[leg] = err * sign;
            s->leg_rows[leg]++;
            s->leg_last_err[leg] = err;
            if (!s->leg_settled[leg] && (step > 0.0 ? fabs(err) <= 0.02 * step : 1)) {
                s->leg_settled[leg] = 1;
                m->settling_time[leg] = t - (leg == 0 ? 0.0 : m->arrivals[leg - 1]);
                s->leg_post[leg] = 0.0;
            }
            if (s->leg_settled[leg] && fabs(err) > s->leg_post[leg])
                s->leg_post[leg] = fabs(err);
        }
    } else if (g->kind == OMS_GUIDE_CIRCLE || g->kind == OMS_GUIDE_FIGURE8) {
        double ref[3], d, h;
        path_pose(g, t, ref);
        d = hypot(pose[0] - ref[0], pose[1] - ref[1]);
        s->sum_d2 += d * d;
        if (d > m->max_position_error)
            m->max_position_error = d;
        h = fabs(pose[2] - ref[2]) * OMS_DEG;
        if (h > m->max_heading_error_deg)
            m->max_heading_error_deg = h;
    } else if (g->kind == OMS_GUIDE_SINE) {
        double vb[3];
        profile(g, t, vb);
        if (x_true[0] == 0.0) {
            int stuck = vb[0] != 0.0;
            if (stuck && fabs(vb[0]) > m->deadzone_width)
                m->deadzone_width = fabs(vb[0]);
            if (!s->ep_open) {
                s->ep_open = 1;
                s->ep_min = s->ep_max = vb[0];
            }
            if (vb[0] < s->ep_min) s->ep_min = vb[0];
            if (vb[0] > s->ep_max) s->ep_max = vb[0];
            s->ep_stuck |= stuck;
        } else {
            close_episode(m, s);
        }
    } else {
        int j;
        for (j = 0; j < 2; j++) {
            const double *ref = j == 0 ? g->first : g->second;
            double start = j * g->step_s;
            int inside = 1;
            if (t >= start + g->step_s - 1.0 && t < start + g->step_s) {
                for (i = 0; i < 3; i++)
                    s->tail_sum[j][i] += fabs(x[i] - ref[i]);
                s->tail_n[j]++;
            }
            for (i = 0; i < 3; i++)
                if (!(fabs(x[i] - ref[i]) <= 0.02 * fabs(ref[i]) + 0.005))
                    inside = 0;
            if (t >= start && t < start + g->step_s && !inside) {
                s->last_out[j] = t;
                s->any_out[j] = 1;
            }
        }
    }
}

static void metrics_finish(const oms_run *run, oms_metrics *m, metric_state *s)
{
    const oms_guidance *g = &run->guide;
    int i;
    m->stall_s = (double)s->stall_max * run->plant.T_s;
    m->stalled = m->stall_s >= 1.0;
    m->spin = m->max_abs_w > m->max_abs_wbar + 1.0;
    m->completed = 1;
    if (g->kind == OMS_GUIDE_GOALS) {
        double prev = run->pose0[2];
        m->completed = m->n_arrivals == g->n_goals;
        for (i = 0; i < g->n_goals; i++) {
            m->heading_step_deg[i] = fabs((g->goals[i][2] - prev) * OMS_DEG);
            prev = g->goals[i][2];
            m->overshoot_deg[i] = 0.0;
            if (s->leg_rows[i] > 0) {
                m->overshoot_deg[i] = -s->leg_min_signed[i] > 0.0 ? -s->leg_min_signed[i] : 0.0;
                if (i < m->n_arrivals)
                    m->error_at_arrival_deg[i] = s->leg_last_err[i];
            }
            if (s->leg_settled[i] && (isnan(m->max_orientation_error_deg)
                                      || s->leg_post[i] > m->max_orientation_error_deg))
                m->max_orientation_error_deg = s->leg_post[i];
        }
    } else if (g->kind == OMS_GUIDE_CIRCLE || g->kind == OMS_GUIDE_FIGURE8) {
        m->rms_position_error = m->rows > 0 ? sqrt(s->sum_d2 / (double)m->rows) : 0.0;
        m->completed = m->max_position_error <= 0.1;
    } else if (g->kind == OMS_GUIDE_SINE) {
        close_episode(m, s);
    } else {
        int j;
        for (j = 0; j < 2; j++) {
            if (s->tail_n[j] > 0)
                for (i = 0; i < 3; i++)
                    m->steady_error[j][i] = s->tail_sum[j][i] / (double)s->tail_n[j];
            m->settling_time_step[j] = s->any_out[j]
                ? s->last_out[j] + run->plant.T_s - j * g->step_s : 0.0;
        }
    }
}

/* ---- the loop (omnimpc.loop.run_closed_loop + omnimpc.cascade.Cascade.step) ------ */

int oms_run_one(const oms_run *run, oms_controller *ctrl, double *log, long log_rows,
                oms_metrics *m)
{
    omc_plant plant;
    omc_plant_meas meas;
    guide_state gs;
    metric_state ms;
    double xbar[3 * OMC_HP_MAX], meas_x[3], true_x[3], pose[3], done_at = 0.0;
    int have_done = 0, i, rc;
    long n, k;
    const double T_s = run ? run->plant.T_s : 0.0;
    if (run == NULL || ctrl == NULL || m == NULL || ctrl->step == NULL)
        return OMS_ERR_NULL;
    if (ctrl->hp < 1 || ctrl->hp > OMC_HP_MAX || !(run->duration >= 0.0)
        || !(run->guide.T_s == T_s)
        || (run->guide.kind == OMS_GUIDE_GOALS
            && (run->guide.n_goals < 1 || run->guide.n_goals > OMS_MAX_GOALS))
        || run->guide.kind < OMS_GUIDE_GOALS || run->guide.kind > OMS_GUIDE_STEPS)
        return OMS_ERR_PARAM;
    rc = omc_plant_init(&plant, &run->plant, &run->config);
    if (rc != OMC_PLANT_OK)
        return OMS_ERR_PLANT;
    n = (long)nearbyint(run->duration / T_s); /* int(round(duration / T_s)) */
    if (run->noise != NULL && run->noise_rows < n)
        return OMS_ERR_NOISE;
    omc_plant_reset(&plant, run->pose0, NULL);
    if (ctrl->reset)
        ctrl->reset(ctrl->self);
    metrics_init(m, &ms, run);
    gs.index = 0;
    for (i = 0; i < 3; i++) {
        meas_x[i] = true_x[i] = plant.x[i];
        pose[i] = plant.pose[i];
    }
    for (k = 0; k < n; k++) {
        const double t = (double)k * T_s;
        oms_control c;
        double u[3];
        const double lim = run->plant.u_max;
        int bad = 0;
        references(&run->guide, &gs, t, pose, ctrl->hp, xbar, m);
        ctrl->step(ctrl->self, meas_x, xbar, &c);
        for (i = 0; i < 3; i++) {
            u[i] = c.u[i];
            if (!isfinite(u[i]))
                bad = 1;
        }
        if (bad) { /* never let NaN/inf reach the motors: motors off instead */
            m->nonfinite++;
            u[0] = u[1] = u[2] = 0.0;
        }
        for (i = 0; i < 3; i++) /* min(max(v, -lim), lim) */
            u[i] = u[i] < -lim ? -lim : (u[i] > lim ? lim : u[i]);
        if (log != NULL && k < log_rows) {
            double *row = log + k * OMS_LOG_COLUMNS;
            row[0] = t;
            for (i = 0; i < 3; i++) {
                row[1 + i] = pose[i];
                row[4 + i] = meas_x[i];
                row[7 + i] = true_x[i];
                row[10 + i] = xbar[i];
                row[13 + i] = c.u_c[i];
                row[16 + i] = c.u_f[i];
                row[19 + i] = u[i];
            }
            row[22] = (double)c.status;
            row[23] = (double)c.iterations;
            row[24] = c.fallback ? 1.0 : 0.0;
            row[25] = 0.0;
            row[26] = 0.0;
        }
        metrics_row(run, m, &ms, t, pose, meas_x, true_x, xbar, u, &c, gs.index);
        m->rows = k + 1;
        rc = omc_plant_step(&plant, u, 0.0, &meas);
        if (rc != OMC_PLANT_OK)
            return OMS_ERR_PLANT;
        if (run->noise != NULL) {
            double omega[3];
            for (i = 0; i < 3; i++)
                omega[i] = meas.wheel_speeds[i] + run->noise[3 * k + i];
            omc_plant_body_twist(&plant, omega, meas_x);
        } else {
            for (i = 0; i < 3; i++)
                meas_x[i] = meas.x[i];
        }
        for (i = 0; i < 3; i++) {
            pose[i] = meas.pose[i];
            true_x[i] = plant.x[i];
        }
        /* Cascade.finished */
        if (run->stop_when_done && guide_done(&run->guide, &gs)) {
            if (!have_done) {
                have_done = 1;
                done_at = t;
            }
            if (t - done_at >= run->settle_time)
                break;
        }
    }
    metrics_finish(run, m, &ms);
    return OMS_OK;
}

int oms_run_batch(int n, const oms_run *runs, oms_controller *ctrl, double *const *logs,
                  long log_rows, oms_metrics *m, int *status)
{
    int i, ok = 0;
    if (runs == NULL || ctrl == NULL || m == NULL)
        return 0;
    for (i = 0; i < n; i++) {
        int rc = oms_run_one(&runs[i], &ctrl[i], logs ? logs[i] : NULL, log_rows, &m[i]);
        if (status)
            status[i] = rc;
        ok += rc == OMS_OK;
    }
    return ok;
}
