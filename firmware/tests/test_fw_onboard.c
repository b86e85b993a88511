/*
 * test_fw_onboard.c - onboard mode of robot.c (FW_ONBOARD; docs/protocol.md
 * REFERENCE and sec. 6) on the fake HAL, with a stand-in controller that
 * records its inputs (onboard_stub/omnimpc_robot.h): REFERENCE frames built
 * byte by byte from the document, the rows each step gets (shifted by the
 * ticks since the frame), x from the wheel speeds, u driven, the watchdog,
 * ENABLE clear, and a COMMAND returning to voltage mode.
 */
#include <math.h>
#include <string.h>

#include "../../core/tests/testkit.h"
#include "fake_hal.h"
#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"
#include "omnimpc_robot.h"

#define EXTRA_COMMAND 0xB5u
#define EXTRA_REFERENCE 0xA8u

/* ---- the stand-in controller: u = 10 V/(m/s) x the first reference row's v, -v_n,
 * and 1 V/(rad/s) x w; it records the step's inputs */
static int g_steps, g_resets, g_setups, g_again;
static double g_x[3], g_xbar[9], g_omega[3];

int omnimpc_robot_setup(void)
{
    g_setups++;
    return 0;
}
void omnimpc_robot_reset(void) { g_resets++; }
int omnimpc_robot_step(const double x[3], const double xbar[], double u[3])
{
    memcpy(g_x, x, sizeof g_x);
    memcpy(g_xbar, xbar, sizeof g_xbar);
    u[0] = 10.0 * xbar[0];
    u[1] = -10.0 * xbar[1];
    u[2] = xbar[2];
    g_steps++;
    return 0;
}
int omnimpc_robot_step_again(const double x[3], const double xbar[], double u[3])
{
    g_again++;
    return omnimpc_robot_step(x, xbar, u);
}
void omnimpc_robot_body_twist(const double omega[3], double x[3])
{
    memcpy(g_omega, omega, sizeof g_omega);
    x[0] = omega[0] + 100.0; /* recognisable */
    x[1] = omega[1];
    x[2] = omega[2];
}

static void wr16(uint8_t *p, unsigned v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
}

static void wr32(uint8_t *p, unsigned long v)
{
    wr16(p, (unsigned)(v & 0xFFFFu));
    wr16(p + 2, (unsigned)(v >> 16));
}

static void frame(fw_robot *r, unsigned type, unsigned seq, const uint8_t payload[25],
                  unsigned extra)
{
    uint8_t f[32], e = (uint8_t)extra;
    unsigned crc, i;
    f[0] = 0xFD;
    f[1] = 0x4F;
    f[2] = (uint8_t)type;
    wr16(f + 3, seq);
    memcpy(f + 5, payload, 25);
    crc = bitwise_crc(f + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&e, 1, crc);
    wr16(f + 30, crc);
    for (i = 0; i < 32; i++)
        fw_robot_rx_byte(r, f[i]);
}

/* REFERENCE by the document: row i = (v, v_n, w) = (0.1 (i+1), -0.01 (i+1), 0.5 (i+1))
 * + base, in 0.1 mm/s and 1 mrad/s */
static void send_reference(fw_robot *r, unsigned seq, int base_mm_s, unsigned flags)
{
    uint8_t p[25];
    int i;
    memset(p, 0, sizeof p);
    for (i = 0; i < 3; i++) {
        wr16(p + 6 * i, (unsigned)((1000 * (i + 1) + 10 * base_mm_s) & 0xFFFF));
        wr16(p + 6 * i + 2, (unsigned)((-100 * (i + 1)) & 0xFFFF));
        wr16(p + 6 * i + 4, (unsigned)(500 * (i + 1)));
    }
    wr32(p + 20, r->tick * 50u); /* answers the newest STATUS (docs/protocol.md "Freshness") */
    p[24] = (uint8_t)flags;
    frame(r, 0x66, seq, p, EXTRA_REFERENCE);
}

static void send_command(fw_robot *r, unsigned seq, int u_mV, unsigned flags)
{
    uint8_t p[25];
    memset(p, 0, sizeof p);
    wr16(p, (unsigned)(u_mV & 0xFFFF));
    wr16(p + 2, (unsigned)(u_mV & 0xFFFF));
    wr16(p + 4, (unsigned)(u_mV & 0xFFFF));
    p[8] = (uint8_t)flags;
    wr32(p + 9, r->tick * 50u);
    frame(r, 0x3C, seq, p, EXTRA_COMMAND);
}

static const uint8_t *last_status(void)
{
    size_t off;
    const uint8_t *found = NULL;
    for (off = 0; off + 32 <= fake_tx_n; off += 32)
        if (fake_tx[off + 2] == 0xC3)
            found = fake_tx + off;
    return found;
}

static fw_robot g_r;

static int near(double a, double b) { return fabs(a - b) < 1e-9; }

int main(void)
{
    fw_config c;
    uint16_t raw[3] = {0, 0, 0};
    const uint8_t *st;
    uint32_t k;
    fake_reset();
    fw_config_default(&c);
    fw_robot_init(&g_r, &c, raw);
    CHECK(g_setups == 1 && g_r.ctrl_ok == 1);
    fw_robot_tick(&g_r, 0, raw);
    CHECK(g_steps == 0 && fake_pwm[0] == 0); /* off until enabled */
    /* a REFERENCE during period 0: a new run (reset), a step at once with rows 1..3 */
    send_reference(&g_r, 7, 0, 1);
    CHECK(g_resets == 1 && g_steps == 1 && g_r.state == FW_DRIVE && g_r.onboard == 1);
    CHECK(g_again == 0); /* no step in period 0 before it */
    CHECK(near(g_xbar[0], 0.1) && near(g_xbar[1], -0.01) && near(g_xbar[2], 0.5));
    CHECK(near(g_xbar[6], 0.3) && near(g_xbar[8], 1.5));
    /* u = (1 V, 0.1 V, 0.5 V): duty = mV at the default 12 V / top 12 000 */
    CHECK(fake_pwm[0] == 1000 && fake_pwm[1] == 100 && fake_pwm[2] == 500);
    /* tick 1: STATUS reports it (cmd_seq 7, ENABLED, fresh), then x(1) from the
     * wheels and the step with the rows shifted by one: rows 2, 3, 3 (the last held) */
    raw[0] = 100; /* counts in period 0 */
    fw_robot_tick(&g_r, 1, raw);
    st = last_status();
    CHECK(st[29] == 0x01 && (st[27] | st[28] << 8) == 7);
    CHECK(g_steps == 2 && near(g_xbar[0], 0.2) && near(g_xbar[3], 0.3) && near(g_xbar[6], 0.3));
    CHECK(fabs(g_omega[0] - 100.0 * 2.0 * 3.14159265358979 / 38912.0 / 0.05) < 1e-4);
    CHECK(near(g_x[0], g_omega[0] + 100.0) && g_omega[1] == 0.0);
    CHECK(fake_pwm[0] == 2000);
    /* tick 2 without a new REFERENCE: rows 3, 3, 3 (the last held), STALE */
    fw_robot_tick(&g_r, 2, raw);
    CHECK(last_status()[29] == (0x01 | 0x04));
    CHECK(g_steps == 3 && near(g_xbar[0], 0.3) && near(g_xbar[3], 0.3) && near(g_xbar[6], 0.3));
    /* a new REFERENCE: no reset (the run goes on), rows from its own tick */
    send_reference(&g_r, 8, 5, 1); /* v + 5 mm/s */
    CHECK(g_resets == 1 && g_steps == 4 && near(g_xbar[0], 0.105));
    CHECK(g_again == 1); /* the tick stepped period 2 already: the same period again */
    /* another answering the same STATUS: refused, each STATUS is answered once
     * (freshness, docs/protocol.md sec. 6): no step, the period's step stands */
    send_reference(&g_r, 80, 5, 1);
    CHECK(g_again == 1 && g_steps == 4);
    /* watchdog: periods 3, 4, 5 without a REFERENCE: zero at the tick ending the third,
     * and the controller stops */
    for (k = 3; k <= 5; k++) {
        fw_robot_tick(&g_r, k, raw);
        CHECK(g_r.state == FW_DRIVE && fake_pwm[0] != 0);
    }
    fw_robot_tick(&g_r, 6, raw);
    CHECK(g_r.state == FW_WATCHDOG && fake_pwm[0] == 0 && fake_pwm[1] == 0);
    k = (uint32_t)g_steps;
    fw_robot_tick(&g_r, 7, raw);
    CHECK((uint32_t)g_steps == k && (last_status()[29] & 0x02));
    /* REFERENCE again: a new run (reset); ENABLE clear: motors off, no step */
    k = (uint32_t)g_again;
    send_reference(&g_r, 9, 0, 1);
    CHECK(g_resets == 2 && g_r.state == FW_DRIVE && fake_pwm[0] == 1000);
    CHECK((uint32_t)g_again == k); /* after a reset: a first step, not again */
    k = (uint32_t)g_steps;
    send_reference(&g_r, 10, 0, 0);
    CHECK(g_r.state == FW_OFF && fake_pwm[0] == 0 && (uint32_t)g_steps == k);
    fw_robot_tick(&g_r, 8, raw);
    CHECK((uint32_t)g_steps == k && last_status()[29] == 0x00);
    /* a COMMAND returns to voltage mode: the tick no longer overrides u */
    send_reference(&g_r, 11, 0, 1);
    fw_robot_tick(&g_r, 9, raw); /* one frame per STATUS (docs/protocol.md "Freshness") */
    send_command(&g_r, 12, 3000, 1);
    CHECK(g_r.onboard == 0 && fake_pwm[0] == 3000);
    k = (uint32_t)g_steps;
    fw_robot_tick(&g_r, 10, raw);
    CHECK((uint32_t)g_steps == k && fake_pwm[0] == 3000);
    /* reserved flag bits: the frame is invalid, ignored */
    send_reference(&g_r, 13, 0, 0x03);
    CHECK(g_r.onboard == 0 && fake_pwm[0] == 3000);
    printf("test_fw_onboard: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
