/* test_mpc.c - the controller step (mpc.h) on problems with a known solution. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "omnimpc/omnimpc.h"

#include "testkit.h"

static double mem[4096];

/* hp = hu = 1: g = -2 xbar, Hr = 2 I, so u_c = xbar clipped to the bounds
 * -u_max - u_f <= u_c <= u_max - u_f, with u_f = F sgn(x), F = 0.5 I. */
static omc_controller *make(int method, double u_max)
{
    static double F[9], Mss[9], Hr[9], Gr[3 * 12];
    omc_config c;
    omc_controller *ctrl;
    omc_data d;
    int i;
    omc_default_config(&c);
    c.hp = 1;
    c.hu = 1;
    c.u_max = u_max;
    c.qp.method = method;
    memset(F, 0, sizeof F);
    memset(Mss, 0, sizeof Mss);
    memset(Hr, 0, sizeof Hr);
    memset(Gr, 0, sizeof Gr);
    for (i = 0; i < 3; ++i) {
        F[4 * i] = 0.5;
        Hr[4 * i] = 2.0;
        Gr[12 * i + 6 + i] = -2.0; /* p = [x; u_f; xbar; ubar] */
    }
    if (omc_assign(&c, mem, sizeof mem, &ctrl) != OMC_OK) return NULL;
    d.F = F;
    d.Mss = Mss;
    d.Hr = Hr;
    d.Gr = Gr;
    d.Pz = NULL;
    d.Pp = NULL;
    if (omc_setup(ctrl, &d) != OMC_OK) return NULL;
    return ctrl;
}

static double clip(double a, double lo, double hi) { return a < lo ? lo : (a > hi ? hi : a); }

static void known_solution(int method)
{
    omc_controller *ctrl = make(method, 6.0);
    omc_result r;
    double x[3] = {0.2, 0.0, -1.0}, xbar[3] = {1.0, -9.0, 4.0};
    double uf[3] = {0.5, 0.0, -0.5};
    int i;
    CHECK(ctrl != NULL);
    if (!ctrl) return;
    CHECK(omc_step(ctrl, x, xbar, NULL, &r) == OMC_STATUS_SOLVED);
    for (i = 0; i < 3; ++i) {
        double uc = clip(xbar[i], -6.0 - uf[i], 6.0 - uf[i]);
        CHECK(fabs(r.u_f[i] - uf[i]) < 1e-15);
        CHECK(fabs(r.u_c[i] - uc) < 1e-9);
        CHECK(fabs(r.u[i] - (uc + uf[i])) < 1e-9);
        CHECK(fabs(r.u[i]) <= 6.0);
    }
    CHECK(r.sgn[0] == 1.0 && r.sgn[1] == 0.0 && r.sgn[2] == -1.0);
    CHECK(r.fallback == 0);
}

static void fallback_and_bad_input(void)
{
    omc_controller *ctrl = make(OMQ_METHOD_IPM, 6.0);
    omc_result r;
    double x[3] = {0.1, 0.1, 0.1}, xbar[3] = {1.0, 2.0, 3.0};
    double nanx[3] = {0.1, NAN, 0.1}, huge[3] = {1e9, 0.0, 0.0}, infx[3] = {INFINITY, 0, 0};
    int i;
    CHECK(ctrl != NULL);
    if (!ctrl) return;
    /* no plan yet: zero volts */
    CHECK(omc_step(ctrl, nanx, xbar, NULL, &r) == OMC_STATUS_INVALID_INPUT);
    CHECK(r.fallback == 1 && r.u[0] == 0.0 && r.u[1] == 0.0 && r.u[2] == 0.0);
    CHECK(omc_step(ctrl, x, xbar, NULL, &r) == OMC_STATUS_SOLVED);
    /* hu = 1: the plan holds one move; after it, zero volts, always finite */
    CHECK(omc_step(ctrl, x, huge, NULL, &r) == OMC_STATUS_INVALID_INPUT);
    CHECK(r.fallback == 1);
    for (i = 0; i < 3; ++i) CHECK(r.u[i] == 0.0);
    CHECK(omc_step(ctrl, infx, xbar, NULL, &r) == OMC_STATUS_INVALID_INPUT);
    for (i = 0; i < 3; ++i) CHECK(isfinite(r.u[i]) && fabs(r.u[i]) <= 6.0);
    CHECK(omc_step(ctrl, NULL, xbar, NULL, &r) == OMC_STATUS_INVALID_INPUT);
}

static void setup_errors(void)
{
    omc_config c;
    omc_controller *ctrl;
    omc_default_config(&c);
    CHECK(omc_assign(&c, mem, 16, &ctrl) == OMC_ERR_MEMORY);
    CHECK(omc_assign(&c, NULL, sizeof mem, &ctrl) == OMC_ERR_MEMORY);
    CHECK(omc_assign(&c, (char *)mem + 1, sizeof mem - 8, &ctrl) == OMC_ERR_MEMORY);
    c.hu = 0;
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_ERR_DIMENSION);
    CHECK(omc_calculate_size(&c) == 0);
    omc_default_config(&c);
    c.hp = 2; /* hp < hu = 3 */
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_ERR_DIMENSION);
    omc_default_config(&c);
    c.u_max = -1.0;
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_ERR_DATA);
    c.u_max = NAN;
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_ERR_DATA);
    CHECK(make(OMQ_METHOD_IPM, 0.0) == NULL);
    CHECK(strcmp(omc_status_string(OMC_STATUS_MAX_ITER), "max_iter") == 0);
    CHECK(strcmp(omc_error_string(OMC_ERR_SOLVER), "solver") == 0);
}

static void not_pd_rejected(void)
{
    double F[9] = {0}, Mss[9] = {0}, Hr[9] = {1, 0, 0, 0, -1, 0, 0, 0, 1}, Gr[36] = {0};
    omc_config c;
    omc_controller *ctrl;
    omc_data d = {F, Mss, Hr, Gr, NULL, NULL, NULL, NULL, NULL, NULL};
    omc_default_config(&c);
    c.hp = 1;
    c.hu = 1;
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_OK);
    CHECK(omc_setup(ctrl, &d) == OMC_ERR_SOLVER);
    Hr[4] = NAN;
    CHECK(omc_setup(ctrl, &d) == OMC_ERR_DATA);
}

/* The version string is the numeric macros joined (firmware compares the
 * numbers, pyproject.toml reads the string), and the default configuration
 * is the paper's tuning (Sec. IV: H_p = H_u = 3, 6 V). */
#define STR2(x) #x
#define STR(x) STR2(x)
/* data_in_place: the controller reads the caller's arrays (const data in
 * flash, omnimpc export); its memory is smaller by exactly the data. */
static void data_in_place(void)
{
    static double mem2[4096];
    static double F[9], Mss[9], Hr[9], Gr[3 * 12];
    omc_config c;
    omc_controller *a, *b;
    omc_data d;
    omc_result ra, rb;
    double x[3] = {0.2, 0.0, -1.0}, xbar[3] = {1.0, -9.0, 4.0};
    size_t copied, in_place;
    int i;
    omc_default_config(&c);
    CHECK(c.data_in_place == 0);
    c.hp = 1;
    c.hu = 1;
    for (i = 0; i < 3; ++i) {
        F[4 * i] = 0.5;
        Hr[4 * i] = 2.0;
        Gr[12 * i + 6 + i] = -2.0;
    }
    d.F = F;
    d.Mss = Mss;
    d.Hr = Hr;
    d.Gr = Gr;
    d.Pz = NULL;
    d.Pp = NULL;
    copied = omc_calculate_size(&c);
    CHECK(omc_assign(&c, mem, sizeof mem, &a) == OMC_OK && omc_setup(a, &d) == OMC_OK);
    c.data_in_place = 1;
    in_place = omc_calculate_size(&c);
    /* 9 + 9 + 9 + 36 doubles of data and 9 + 9 + 9 + 18 for S, Ad, Bd, L, the work
     * block rounded to 8 bytes */
    CHECK(copied - in_place == (9 + 9 + 9 + 36 + 9 + 9 + 9 + 18) * sizeof(double));
    CHECK(omc_assign(&c, mem2, in_place, &b) == OMC_OK && omc_setup(b, &d) == OMC_OK);
    CHECK(omc_step(a, x, xbar, NULL, &ra) == OMC_STATUS_SOLVED);
    CHECK(omc_step(b, x, xbar, NULL, &rb) == OMC_STATUS_SOLVED);
    for (i = 0; i < 3; ++i) CHECK(ra.u[i] == rb.u[i]);
    F[0] = 1.0; /* read in place: b sees the change, a (a copy) does not */
    CHECK(omc_step(a, x, xbar, NULL, &ra) == OMC_STATUS_SOLVED);
    CHECK(omc_step(b, x, xbar, NULL, &rb) == OMC_STATUS_SOLVED);
    CHECK(ra.u_f[0] == 0.5 && rb.u_f[0] == 1.0);
    c.data_in_place = 2;
    CHECK(omc_assign(&c, mem2, sizeof mem2, &b) == OMC_ERR_DATA);
}

static void version_and_defaults(void)
{
    omc_config c;
    CHECK(strcmp(omnimpc_version(), STR(OMNIMPC_VERSION_MAJOR) "." STR(OMNIMPC_VERSION_MINOR) "."
                 STR(OMNIMPC_VERSION_PATCH)) == 0);
    CHECK(strcmp(omnimpc_version(), OMNIMPC_VERSION) == 0);
    omc_default_config(&c);
    CHECK(c.hp == 3 && c.hu == 3 && c.u_max == 6.0 && c.sign_mode == OMC_SIGN_ZERO);
    CHECK(c.sign_threshold[0] == OMC_DEFAULT_SIGN_THRESHOLD_V &&
          c.sign_threshold[1] == OMC_DEFAULT_SIGN_THRESHOLD_VN &&
          c.sign_threshold[2] == OMC_DEFAULT_SIGN_THRESHOLD_W);
    CHECK(3 * OMC_HU_MAX == OMQ_NMAX);
}

/* OMC_SIGN_ROBUST (docs/mpc.md sec. 11) with z = x (no S): motion above sign_on,
 * hysteresis down to sign_off, the reference's sign at rest above sign_ref. */
static void robust_sign(void)
{
    static double F[9], Mss[9], Hr[9], Gr[3 * 12];
    omc_config c;
    omc_controller *ctrl;
    omc_data d;
    omc_result r;
    int i;
    double x1[3] = {0.5, 0.0, 0.0}, x2[3] = {0.2, 0.2, 0.0}, x3[3] = {0.05, 0.0, 0.0};
    double rest[3] = {0.0, 0.0, 0.0}, ref[3] = {-1.0, 0.2, 0.01};
    omc_default_config(&c);
    c.hp = c.hu = 1;
    c.sign_mode = OMC_SIGN_ROBUST;
    for (i = 0; i < 3; ++i) {
        c.sign_on[i] = 0.3;
        c.sign_off[i] = 0.1;
        c.sign_ref[i] = 0.05;
    }
    memset(F, 0, sizeof F);
    memset(Mss, 0, sizeof Mss);
    memset(Hr, 0, sizeof Hr);
    memset(Gr, 0, sizeof Gr);
    memset(&d, 0, sizeof d);
    for (i = 0; i < 3; ++i) {
        F[4 * i] = 0.5;
        Hr[4 * i] = 2.0;
        Gr[12 * i + 6 + i] = -2.0;
    }
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_OK);
    d.F = F;
    d.Mss = Mss;
    d.Hr = Hr;
    d.Gr = Gr;
    CHECK(omc_setup(ctrl, &d) == OMC_OK);
    CHECK(omc_step(ctrl, x1, rest, NULL, &r) == OMC_STATUS_SOLVED);
    CHECK(r.sgn[0] == 1.0 && r.sgn[1] == 0.0 && r.sgn[2] == 0.0);
    CHECK(omc_step(ctrl, x2, rest, NULL, &r) == OMC_STATUS_SOLVED);
    CHECK(r.sgn[0] == 1.0 && r.sgn[1] == 0.0); /* still moving; not yet moving */
    CHECK(omc_step(ctrl, x3, ref, NULL, &r) == OMC_STATUS_SOLVED);
    CHECK(r.sgn[0] == -1.0 && r.sgn[1] == 1.0 && r.sgn[2] == 0.0); /* at rest: reference */
    CHECK(fabs(r.u_f[0] + 0.5) < 1e-15 && fabs(r.u_f[1] - 0.5) < 1e-15);
    c.sign_off[0] = 0.4; /* off above on */
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_ERR_DATA);
}

/* Observer (config observer = 1): a plant x+ = Ad x + Bd (u - u_f + d) with a
 * constant d; the estimate converges to d and u = u_c + u_f - d_hat. */
static void observer_offset_free(void)
{
    static double F[9], Mss[9], Hr[9], Gr[3 * 12], Ad[9], Bd[9], L[18];
    static double mem2[4096];
    omc_config c;
    omc_controller *ctrl, *inplace;
    omc_data d;
    omc_result r, r2;
    int i, k;
    double x[3] = {0.0, 0.0, 0.0}, xbar[3] = {0.3, -0.2, 0.1}, dist[3] = {0.7, -0.4, 1.1};
    omc_default_config(&c);
    c.hp = c.hu = 1;
    c.observer = 1;
    c.d_max = 6.0;
    memset(F, 0, sizeof F);
    memset(Mss, 0, sizeof Mss);
    memset(Hr, 0, sizeof Hr);
    memset(Gr, 0, sizeof Gr);
    memset(Ad, 0, sizeof Ad);
    memset(Bd, 0, sizeof Bd);
    memset(L, 0, sizeof L);
    memset(&d, 0, sizeof d);
    for (i = 0; i < 3; ++i) {
        F[4 * i] = 0.5;
        Hr[4 * i] = 2.0;
        Gr[12 * i + 6 + i] = -2.0;
        Ad[4 * i] = 0.5;
        Bd[4 * i] = 1.0;
        L[3 * (3 + i) + i] = 0.5; /* d_hat += 0.5 (x - x_pred) */
    }
    CHECK(omc_assign(&c, mem, sizeof mem, &ctrl) == OMC_OK);
    d.F = F;
    d.Mss = Mss;
    d.Hr = Hr;
    d.Gr = Gr;
    CHECK(omc_setup(ctrl, &d) == OMC_ERR_NULL); /* the observer needs Ad, Bd, L */
    d.Ad = Ad;
    d.Bd = Bd;
    d.L = L;
    CHECK(omc_setup(ctrl, &d) == OMC_OK);
    /* the same controller on the caller's arrays (data_in_place): the observer's
     * model and gain are read in place, its state stays in the work area */
    c.data_in_place = 1;
    CHECK(omc_calculate_size(&c) <= sizeof mem2);
    CHECK(omc_assign(&c, mem2, sizeof mem2, &inplace) == OMC_OK);
    CHECK(omc_setup(inplace, &d) == OMC_OK);
    for (k = 0; k < 200; ++k) {
        CHECK(omc_step(ctrl, x, xbar, NULL, &r) == OMC_STATUS_SOLVED);
        CHECK(omc_step(inplace, x, xbar, NULL, &r2) == OMC_STATUS_SOLVED);
        for (i = 0; i < 3; ++i) {
            CHECK(r.u[i] == r2.u[i] && r.d_hat[i] == r2.d_hat[i]);
            CHECK(fabs(r.u[i]) <= 6.0);
            CHECK(fabs(r.u[i] - (r.u_c[i] + r.u_f[i] - r.d_hat[i])) < 1e-12);
            x[i] = 0.5 * x[i] + (r.u[i] - r.u_f[i] + dist[i]);
        }
    }
    for (i = 0; i < 3; ++i) CHECK(fabs(r.d_hat[i] - dist[i]) < 1e-9);
}

int main(void)
{
    version_and_defaults();
    known_solution(OMQ_METHOD_IPM);
    known_solution(OMQ_METHOD_ACTIVE_SET);
    fallback_and_bad_input();
    setup_errors();
    not_pd_rejected();
    robust_sign();
    observer_offset_free();
    data_in_place();
    printf("test_mpc: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed ? 1 : 0;
}
