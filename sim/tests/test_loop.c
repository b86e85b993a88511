/* test_loop.c - the C closed loop (sim/src/loop.c) on its own: runs with simple
 * controllers whose outcome follows from the definitions (a robot given 0 V stays
 * at rest; a goal the robot starts on is reached at t = 0; NaN voltages are replaced
 * by 0 V), and the errors of every bad input.  The agreement with the Python loop
 * is tests/test_fastloop.py. */
#include <math.h>
#include <string.h>

#include "omnimpc_sim/loop.h"
#include "testkit.h"

typedef struct { double u[3]; int calls; } const_ctrl;

static int const_step(void *self, const double x[3], const double *xbar, oms_control *out)
{
    const_ctrl *c = (const_ctrl *)self;
    int i;
    (void)x;
    (void)xbar;
    c->calls++;
    memset(out, 0, sizeof(*out));
    for (i = 0; i < 3; i++)
        out->u[i] = out->u_c[i] = c->u[i];
    return 0;
}

static void const_reset(void *self) { ((const_ctrl *)self)->calls = 0; }

static void square_run(oms_run *r)
{
    static const double g[4][4] = {{1.0, 0.0, 1.5707963267948966, 0.2},
                                   {1.0, 1.0, 3.141592653589793, 0.5},
                                   {0.0, 1.0, 4.71238898038469, 0.2},
                                   {0.0, 0.0, 6.283185307179586, 0.5}};
    memset(r, 0, sizeof(*r));
    omc_plant_params_table1(&r->plant);
    omc_plant_config_default(&r->config);
    r->config.electrical = 1;
    r->config.encoder_cpr = 38912;
    r->guide.kind = OMS_GUIDE_GOALS;
    r->guide.T_s = r->plant.T_s;
    r->guide.n_goals = 4;
    memcpy(r->guide.goals, g, sizeof(g));
    r->guide.tolerance = 0.02;
    r->duration = 40.0;
    r->stop_when_done = 1;
    r->settle_time = 1.0;
}

static double log_buf[800 * OMS_LOG_COLUMNS];

int main(void)
{
    oms_run r;
    oms_metrics m;
    const_ctrl cc = {{0.0, 0.0, 0.0}, 0};
    oms_controller ctrl = {3, &cc, const_step, const_reset};
    long k;
    int ok;

    /* 0 V: the robot never leaves the origin; 800 periods, stuck the whole time */
    square_run(&r);
    CHECK(oms_run_one(&r, &ctrl, log_buf, 800, &m) == OMS_OK);
    CHECK(m.rows == 800 && cc.calls == 800);
    CHECK(!m.completed && m.n_arrivals == 0 && m.max_abs_u == 0.0);
    CHECK(m.stalled && fabs(m.stall_s - 40.0) < 1e-12);
    /* the heading never turns, so the 90 deg transition never settles: no orientation error */
    CHECK(m.peak_position_error == 0.0 && isnan(m.max_orientation_error_deg));
    CHECK(isnan(m.settling_time[0]) && isnan(m.error_at_arrival_deg[0]));
    for (k = 0; k < 800; k++) {
        const double *row = log_buf + k * OMS_LOG_COLUMNS;
        CHECK(row[0] == (double)k * 0.05);
        CHECK(row[1] == 0.0 && row[2] == 0.0 && row[7] == 0.0);
    }
    /* the first row's reference: v_nav 0.2 m/s towards G1 = +x, heading error pi/2 */
    CHECK(fabs(log_buf[10] - 0.2) < 1e-15 && fabs(log_buf[11]) < 1e-15);
    CHECK(fabs(log_buf[12] - 1.5707963267948966) < 1e-15);

    /* a robot placed on G1 reaches it at once */
    r.pose0[0] = 1.0;
    CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_OK);
    CHECK(m.n_arrivals == 1 && m.arrivals[0] == 0.0);

    /* NaN voltages never reach the plant: counted, 0 V applied and logged */
    square_run(&r);
    r.duration = 1.0;
    cc.u[0] = nan("");
    CHECK(oms_run_one(&r, &ctrl, log_buf, 20, &m) == OMS_OK);
    CHECK(m.nonfinite == 20 && m.max_abs_u == 0.0);
    CHECK(log_buf[19] == 0.0 && log_buf[20] == 0.0 && log_buf[21] == 0.0);

    /* 3 V on wheels 2 and 3 against each other drives +v; saturation at u_max */
    cc.u[0] = 0.0;
    cc.u[1] = 9.0;
    cc.u[2] = -9.0;
    r.guide.kind = OMS_GUIDE_SINE;
    r.guide.amplitude = 0.3;
    r.guide.period = 16.0;
    r.duration = 2.0;
    r.stop_when_done = 0;
    CHECK(oms_run_one(&r, &ctrl, log_buf, 40, &m) == OMS_OK);
    CHECK(m.rows == 40 && m.max_abs_u == 6.0);
    CHECK(log_buf[39 * OMS_LOG_COLUMNS + 7] > 0.1);                /* v_true */
    CHECK(fabs(log_buf[39 * OMS_LOG_COLUMNS + 8]) < 1e-12);        /* vn_true */
    CHECK(isfinite(m.deadzone_width) && isfinite(m.deadzone_span));

    /* the batch runs each run with its controller, and reports each status */
    {
        oms_run runs[2];
        oms_controller cs[2];
        oms_metrics ms[2];
        int st[2];
        runs[0] = r;
        runs[1] = r;
        runs[1].guide.T_s = 0.1; /* not the plant's T_s */
        cs[0] = ctrl;
        cs[1] = ctrl;
        ok = oms_run_batch(2, runs, cs, NULL, 0, ms, st);
        CHECK(ok == 1 && st[0] == OMS_OK && st[1] == OMS_ERR_PARAM);
    }

    /* errors */
    CHECK(oms_run_one(NULL, &ctrl, NULL, 0, &m) == OMS_ERR_NULL);
    CHECK(oms_run_one(&r, NULL, NULL, 0, &m) == OMS_ERR_NULL);
    square_run(&r);
    r.guide.n_goals = 0;
    CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_ERR_PARAM);
    r.guide.n_goals = OMS_MAX_GOALS + 1;
    CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_ERR_PARAM);
    square_run(&r);
    r.guide.kind = 9;
    CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_ERR_PARAM);
    square_run(&r);
    r.plant.M = -1.0;
    CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_ERR_PLANT);
    square_run(&r);
    {
        static const double noise[3] = {0.0, 0.0, 0.0};
        r.noise = noise;
        r.noise_rows = 1;
        CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_ERR_NOISE);
    }
    ctrl.hp = OMC_HP_MAX + 1;
    square_run(&r);
    CHECK(oms_run_one(&r, &ctrl, NULL, 0, &m) == OMS_ERR_PARAM);
    CHECK(oms_sizeof_run() == sizeof(oms_run));

    /* PID: zero gains and no feed-forward give 0 V (the robot stays at rest); NaN in is
     * no output and a fallback; bad u_max / T_s are refused */
    {
        oms_pid_spec ps;
        oms_pid pid;
        oms_controller pc;
        oms_control out;
        const double x_nan[3] = {NAN, 0.0, 0.0}, ref[3] = {0.1, 0.0, 0.0};
        memset(&ps, 0, sizeof(ps));
        ps.u_max = 6.0;
        ps.T_s = 0.05;
        CHECK(oms_pid_init(&ps, &pid, &pc) == OMS_OK && pc.hp == 1);
        square_run(&r);
        r.duration = 2.0;
        CHECK(oms_run_one(&r, &pc, NULL, 0, &m) == OMS_OK);
        CHECK(m.max_abs_u == 0.0 && m.n_arrivals == 0 && m.rows == 40);
        CHECK(pc.step(pc.self, x_nan, ref, &out) == 0 && out.fallback == 1
              && out.status == OMC_STATUS_INVALID_INPUT && out.u[0] == 0.0);
        /* a pure integrator: Ki = 1/s, error 0.1 m/s on v for 2 steps -> c = 0.1 * 0.05 */
        ps.Ki[0] = 1.0;
        ps.mix[0] = 1.0;
        CHECK(oms_pid_init(&ps, &pid, &pc) == OMS_OK);
        {
            const double x0[3] = {0.0, 0.0, 0.0};
            CHECK(pc.step(pc.self, x0, ref, &out) == 0 && out.u[0] == 0.0);
            CHECK(pc.step(pc.self, x0, ref, &out) == 0 && out.u[0] == 0.1 * 0.05);
        }
        ps.u_max = 0.0;
        CHECK(oms_pid_init(&ps, &pid, &pc) == OMS_ERR_PARAM);
        CHECK(oms_pid_init(NULL, &pid, &pc) == OMS_ERR_NULL);
        CHECK(oms_sizeof_pid() == sizeof(oms_pid));
    }

    printf("test_loop: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
