/*
 * test_fw.c - unit tests of the firmware's application logic on a fake HAL:
 * PWM mapping, encoder arithmetic, time base, framing (frames built and
 * checked byte by byte from docs/protocol.md, CRC by its bitwise definition),
 * watchdog (docs/protocol.md sec. 6), signing (docs/protocol.md sec. 8: signed
 * frames built byte by byte from its layout, the tag by oml_hmac_sha256, which
 * is checked here against RFC 4231 test case 2).
 */
#include <math.h>
#include <string.h>

#include "../../core/tests/testkit.h"
#include "fake_hal.h"
#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"

/* CRC_EXTRA of each type, docs/protocol.md sec. 2 (table) */
#define EXTRA_COMMAND 0xB5u
#define EXTRA_PING 0x28u
#define EXTRA_STATUS 0xEBu
#define EXTRA_PONG 0x7Cu
#define EXTRA_POSE 0x8Fu
#define EXTRA_SESSION 0xECu

static unsigned rd16(const uint8_t *p) { return (unsigned)p[0] | (unsigned)p[1] << 8; }
static unsigned long rd32(const uint8_t *p)
{
    return (unsigned long)p[0] | (unsigned long)p[1] << 8 | (unsigned long)p[2] << 16
           | (unsigned long)p[3] << 24;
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

/* A 32-byte frame from the doc's layout: markers, type, seq, payload, CRC. */
static void make_frame(uint8_t f[32], unsigned type, unsigned seq, const uint8_t payload[25],
                       unsigned extra)
{
    unsigned crc;
    uint8_t e = (uint8_t)extra;
    f[0] = 0xFD;
    f[1] = 0x4F;
    f[2] = (uint8_t)type;
    wr16(f + 3, seq);
    memcpy(f + 5, payload, 25);
    crc = bitwise_crc(f + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&e, 1, crc);
    wr16(f + 30, crc);
}

static int frame_ok(const uint8_t f[32], unsigned extra)
{
    uint8_t e = (uint8_t)extra;
    unsigned crc = bitwise_crc(f + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&e, 1, crc);
    return f[0] == 0xFD && f[1] == 0x4F && rd16(f + 30) == crc;
}

static void feed(fw_robot *r, const uint8_t *b, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        fw_robot_rx_byte(r, b[i]);
}

static void send_command(fw_robot *r, unsigned seq, int u1, int u2, int u3, unsigned flags)
{
    uint8_t p[25], f[32];
    memset(p, 0, sizeof p);
    wr16(p + 0, (unsigned)(u1 & 0xFFFF));
    wr16(p + 2, (unsigned)(u2 & 0xFFFF));
    wr16(p + 4, (unsigned)(u3 & 0xFFFF));
    wr16(p + 6, 0);
    p[8] = (uint8_t)flags;
    wr32(p + 9, r->tick * 50u); /* answers the newest STATUS (docs/protocol.md "Freshness") */
    make_frame(f, 0x3C, seq, p, EXTRA_COMMAND);
    feed(r, f, 32);
}

static const uint8_t *last_status(void) /* the newest STATUS frame sent */
{
    size_t off;
    const uint8_t *found = NULL;
    for (off = 0; off + 32 <= fake_tx_n; off += 32)
        if (fake_tx[off + 2] == 0xC3)
            found = fake_tx + off;
    return found;
}

static void test_hbridge(void)
{
    fw_config c;
    fw_hbridge_out o;
    fw_config_default(&c);
    c.supply_mV = 12000;
    c.pwm_top = 1000;
    /* duty = |u| / supply x top: 3 V of 12 V is a quarter */
    o = fw_hbridge_map(3000, &c, 0);
    CHECK(o.duty == 250 && o.reverse == 0 && !o.saturated && o.u_mV == 3000);
    o = fw_hbridge_map(-3000, &c, 0);
    CHECK(o.duty == 250 && o.reverse == 1 && o.u_mV == -3000);
    o = fw_hbridge_map(0, &c, 0);
    CHECK(o.duty == 0 && o.reverse == 0);
    /* rounding to the nearest step: 1 mV of 12 V at top 1000 is 0.083 -> 0; 6 mV is 0.5 -> 1 */
    CHECK(fw_hbridge_map(1, &c, 0).duty == 0 && fw_hbridge_map(6, &c, 0).duty == 1);
    /* clip at u_max (6 V): half the supply, SATURATED */
    o = fw_hbridge_map(7500, &c, 0);
    CHECK(o.duty == 500 && o.saturated && o.u_mV == 6000);
    o = fw_hbridge_map(-32768, &c, 0);
    CHECK(o.duty == 500 && o.saturated && o.u_mV == -6000 && o.reverse);
    /* battery compensation: 3 V of a measured 10 V is 0.3 */
    c.battery_comp = 1;
    o = fw_hbridge_map(3000, &c, 10000);
    CHECK(o.duty == 300 && !o.saturated);
    /* a measurement of 0 (no ADC): the nominal supply */
    CHECK(fw_hbridge_map(3000, &c, 0).duty == 250);
    /* a flat battery (5 V) cannot give 6 V: full duty, saturated, 5 V reported */
    o = fw_hbridge_map(6000, &c, 5000);
    CHECK(o.duty == 1000 && o.saturated && o.u_mV == 5000);
    /* 1 mV per step at top = supply in mV (the default) */
    fw_config_default(&c);
    CHECK(fw_hbridge_map(1234, &c, 0).duty == 1234);
}

static void test_encoder(void)
{
    fw_encoder e;
    const double pi = 3.14159265358979323846;
    float w;
    fw_enc_init(&e, 65530);
    CHECK(e.count == 0);
    CHECK(fw_enc_update(&e, 5) == 11);        /* forward through the 16-bit wrap */
    CHECK(fw_enc_update(&e, 65535) == 5);     /* backward through it: -6 */
    CHECK(fw_enc_update(&e, 65535) == 5);
    CHECK(fw_enc_update(&e, (uint16_t)(65535 + 32767)) == 5 + 32767); /* largest forward step */
    /* 32-bit wrap of the cumulative count (docs/protocol.md: differences mod 2^32) */
    CHECK(fw_enc_delta((int32_t)-2147483647 - 1, 2147483647) == 1);
    CHECK(fw_enc_delta(-5, 10) == -15);
    e.count = 2147483647;
    e.last_raw = 0;
    CHECK(fw_enc_update(&e, 3) == (int32_t)-2147483647 - 1 + 2);
    /* mean speed: 1 revolution (38 912 counts) in 50 ms is 2 pi / 0.05 rad/s */
    w = fw_enc_speed(38912, 38912, 0.05f);
    CHECK(fabs(w - 2.0 * pi / 0.05) < 1e-4 * (2.0 * pi / 0.05));
    w = fw_enc_speed(-1946, 38912, 0.05f); /* omnimpc.plant: dcounts q / T, q = 2 pi / cpr */
    CHECK(fabs(w - (-1946.0 * (2.0 * pi / 38912.0) / 0.05)) < 1e-5);
}

static void test_timebase(void)
{
    fw_timebase tb;
    uint16_t raw[3];
    fake_reset();
    fw_timebase_init(&tb);
    CHECK(fw_timebase_take(&tb, raw) == 0);
    fake_enc[0] = 10;
    fake_enc[1] = 20;
    fake_enc[2] = 30;
    fw_timebase_isr(&tb);
    fake_enc[0] = 11; /* moves after the tick: not in this sample */
    CHECK(fw_timebase_take(&tb, raw) == 1 && tb.handled == 1);
    CHECK(raw[0] == 10 && raw[1] == 20 && raw[2] == 30);
    CHECK(fw_timebase_take(&tb, raw) == 0);
    /* three ticks before the loop gets there: one sample (the latest), two overruns */
    fw_timebase_isr(&tb);
    fake_enc[0] = 12;
    fw_timebase_isr(&tb);
    fake_enc[0] = 13;
    fw_timebase_isr(&tb);
    CHECK(fw_timebase_take(&tb, raw) == 1 && tb.handled == 4 && tb.overruns == 2);
    CHECK(raw[0] == 13);
}

static fw_robot g_r;

static void start(fw_config *c)
{
    uint16_t raw[3] = {0, 0, 0};
    fake_reset();
    fw_config_default(c);
    fw_robot_init(&g_r, c, raw);
    fw_robot_tick(&g_r, 0, raw);
}

static void test_framing(void)
{
    fw_config c;
    uint8_t p[25], f[32];
    const uint8_t *st, *pong;
    uint16_t raw[3] = {100, 65535, 7};
    start(&c);
    /* tick 0: STATUS t = 0, WATCHDOG (power-up) and STALE, seq 0 */
    CHECK(fake_tx_n == 32);
    st = fake_tx;
    CHECK(frame_ok(st, EXTRA_STATUS) && st[2] == 0xC3 && rd16(st + 3) == 0);
    CHECK(rd32(st + 5) == 0 && st[29] == (0x02 | 0x04));
    /* PING token 0xDEADBEEF -> PONG at once with the robot's description */
    memset(p, 0, sizeof p);
    p[0] = 0xEF; p[1] = 0xBE; p[2] = 0xAD; p[3] = 0xDE;
    make_frame(f, 0x5A, 7, p, EXTRA_PING);
    fake_subtick_us = 12000;
    feed(&g_r, f, 32);
    CHECK(fake_tx_n == 64);
    pong = fake_tx + 32;
    CHECK(frame_ok(pong, EXTRA_PONG) && pong[2] == 0xA5 && rd16(pong + 3) == 1);
    CHECK(rd32(pong + 5) == 0xDEADBEEFul);         /* token */
    CHECK(rd32(pong + 9) == 12);                     /* t_ms: 0 x 50 + 12 ms into the period */
    CHECK(pong[13] == 3);                            /* version (docs/protocol.md: 3) */
    CHECK(rd16(pong + 14) == 50 && rd16(pong + 16) == 150); /* period, watchdog 3 x 50 ms */
    CHECK(rd32(pong + 18) == 38912ul);               /* counts per rev */
    CHECK(rd16(pong + 22) == 1 && rd16(pong + 24) == 0 && rd16(pong + 26) == 0);
    /* a frame with one flipped bit is a CRC error, and not answered */
    f[12] ^= 0x10u;
    feed(&g_r, f, 32);
    CHECK(fake_tx_n == 64 && g_r.dec.count.crc_errors == 1);
    /* a COMMAND with a non-zero reserved byte is invalid (sec. 4): ignored */
    memset(p, 0, sizeof p);
    wr16(p, 1000);
    p[8] = 1;
    p[20] = 1;
    make_frame(f, 0x3C, 8, p, EXTRA_COMMAND);
    feed(&g_r, f, 32);
    CHECK(g_r.state == FW_WATCHDOG && fake_pwm[0] == 0);
    /* a valid COMMAND (seq 9, 1.5 V, -0.25 V, 7 V clipped), then tick 1 with the counters */
    send_command(&g_r, 9, 1500, -250, 7000, 1);
    CHECK(fake_pwm[0] == 1500 && fake_pwm[1] == 250 && fake_dir[1] == 1 && fake_pwm[2] == 6000);
    fake_has_pose = 1;
    fw_robot_tick(&g_r, 1, raw);
    st = last_status();
    CHECK(st != NULL && frame_ok(st, EXTRA_STATUS));
    CHECK(rd32(st + 5) == 50);                                   /* t_ms = 1 x 50 */
    CHECK(rd32(st + 9) == 100 && rd32(st + 13) == 0xFFFFFFFFul && rd32(st + 17) == 7); /* -1 */
    CHECK(rd16(st + 21) == 1500 && rd16(st + 23) == (unsigned)(65536 - 250)
          && rd16(st + 25) == 6000);                             /* applied, after clipping */
    CHECK(rd16(st + 27) == 9);                                   /* cmd_seq */
    CHECK(st[29] == (0x01 | 0x08));                              /* ENABLED, SATURATED */
    /* POSE right after, tick 1, floats as given by the board */
    CHECK(frame_ok(st + 32, EXTRA_POSE) && st[32 + 2] == 0x96 && st[32 + 29] == 1);
    {
        float x;
        memcpy(&x, st + 32 + 5, 4);
        CHECK(x == 0.5f);
    }
    /* seq +1 per frame sent, any type: STATUS 0, PONG 1, STATUS 2, POSE 3 */
    CHECK(rd16(st + 3) == 2 && rd16(st + 32 + 3) == 3);
    /* robot -> PC frames coming back are counted, not obeyed */
    feed(&g_r, st, 32);
    CHECK(g_r.unexpected == 1);
}

static void test_watchdog(void)
{
    fw_config c;
    uint16_t raw[3] = {0, 0, 0};
    uint32_t k;
    const uint8_t *st;
    start(&c);
    /* start-up: motors off, WATCHDOG in every STATUS until a command comes */
    for (k = 1; k <= 5; k++) {
        fw_robot_tick(&g_r, k, raw);
        st = last_status();
        CHECK(st[29] == (0x02 | 0x04) && fake_pwm[0] == 0 && fake_pwm[1] == 0);
    }
    /* a COMMAND during period 5 drives at once */
    send_command(&g_r, 1, 2000, 2000, 2000, 1);
    CHECK(fake_pwm[0] == 2000 && g_r.state == FW_DRIVE);
    fw_robot_tick(&g_r, 6, raw);
    CHECK(last_status()[29] == 0x01); /* ENABLED, fresh */
    /* no more commands: held for watchdog_periods (3) periods, STALE ... */
    for (k = 7; k <= 9; k++) {
        CHECK(fake_pwm[0] == 2000);
        fw_robot_tick(&g_r, k, raw);
        st = last_status();
        CHECK(st[29] == (0x01 | 0x04) && rd16(st + 21) == 2000);
    }
    /* ... and zeroed at the tick that ends the third: period 9 on is off */
    CHECK(fake_pwm[0] == 0 && fake_pwm[1] == 0 && fake_pwm[2] == 0 && g_r.state == FW_WATCHDOG);
    fw_robot_tick(&g_r, 10, raw);
    st = last_status();
    CHECK(st[29] == (0x02 | 0x04) && rd16(st + 21) == 0 && rd16(st + 27) == 1);
    /* motors-off COMMAND: zero, not WATCHDOG; it resets the watchdog count */
    send_command(&g_r, 2, 1000, 1000, 1000, 1);
    fw_robot_tick(&g_r, 11, raw);
    send_command(&g_r, 3, 1000, 1000, 1000, 0);
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_OFF);
    fw_robot_tick(&g_r, 12, raw);
    CHECK(last_status()[29] == 0x00);
    /* a direction change goes through duty 0 first */
    send_command(&g_r, 4, 1000, 1000, 1000, 1);
    fw_robot_tick(&g_r, 13, raw); /* one command per STATUS (docs/protocol.md "Freshness") */
    fake_n_events = 0;
    send_command(&g_r, 5, -1000, 1000, 1000, 1);
    CHECK(fake_n_events >= 3 && fake_events[0].ch == 0 && fake_events[0].what == 'p'
          && fake_events[0].value == 0 && fake_events[1].what == 'd' && fake_events[1].value == 1
          && fake_events[2].what == 'p' && fake_events[2].value == 1000);
    /* watchdog of 1 period: zero after one period without a command */
    start(&c);
    g_r.cfg.watchdog_periods = 1;
    send_command(&g_r, 1, 500, 500, 500, 1);
    fw_robot_tick(&g_r, 1, raw);
    CHECK(fake_pwm[0] == 500);
    fw_robot_tick(&g_r, 2, raw);
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_WATCHDOG);
}

static void test_battery_in_robot(void)
{
    fw_config c;
    start(&c);
    g_r.cfg.battery_comp = 1;
    fake_has_battery = 1;
    fake_battery_mV = 8000; /* 3 V of 8 V at top 12 000: 4500 */
    send_command(&g_r, 1, 3000, 0, 0, 1);
    CHECK(fake_pwm[0] == 4500);
}

/* ---- signing (docs/protocol.md sec. 8) ------------------------------------- */
static const uint8_t KEY_A[32] = {
    0x60, 0x3d, 0xeb, 0x10, 0x15, 0xca, 0x71, 0xbe, 0x2b, 0x73, 0xae, 0xf0, 0x85, 0x7d, 0x77, 0x81,
    0x1f, 0x35, 0x2c, 0x07, 0x3b, 0x61, 0x08, 0xd7, 0x2d, 0x98, 0x10, 0xa3, 0x09, 0x14, 0xdf, 0xf4};
static const uint8_t ZERO_NONCE[8] = {0};

/* The 8-byte tag of sec. 8: HMAC-SHA256(key, N || bytes 0..37)[0..8). */
static void doc_tag(const uint8_t key[32], const uint8_t nonce[8], const uint8_t head[38],
                    uint8_t tag[8])
{
    uint8_t msg[46], mac[32];
    memcpy(msg, nonce, 8);
    memcpy(msg + 8, head, 38);
    oml_hmac_sha256(key, 32, msg, sizeof msg, mac);
    memcpy(tag, mac, 8);
}

/* A 48-byte signed frame from the layout of sec. 8. */
static void make_signed(uint8_t f[48], unsigned type, unsigned seq, const uint8_t payload[25],
                        unsigned extra, unsigned link_id, unsigned long long ts,
                        const uint8_t key[32], const uint8_t nonce[8])
{
    unsigned crc, i;
    uint8_t e = (uint8_t)extra;
    f[0] = 0xFD;
    f[1] = 0xB0;
    f[2] = (uint8_t)type;
    wr16(f + 3, seq);
    memcpy(f + 5, payload, 25);
    f[30] = 3;
    f[31] = (uint8_t)link_id;
    for (i = 0; i < 6; i++)
        f[32 + i] = (uint8_t)((ts >> (8 * i)) & 0xFFu);
    doc_tag(key, nonce, f, f + 38);
    crc = bitwise_crc(f + 2, 44, 0xFFFFu);
    crc = bitwise_crc(&e, 1, crc);
    wr16(f + 46, crc);
}

/* Is f a good signed frame of the robot (link 1) under key and nonce? */
static int signed_ok(const uint8_t f[48], unsigned extra, const uint8_t key[32],
                     const uint8_t nonce[8])
{
    uint8_t e = (uint8_t)extra, tag[8];
    unsigned crc = bitwise_crc(f + 2, 44, 0xFFFFu);
    crc = bitwise_crc(&e, 1, crc);
    doc_tag(key, nonce, f, tag);
    return f[0] == 0xFD && f[1] == 0xB0 && f[30] == 3 && f[31] == 1 && rd16(f + 46) == crc
           && memcmp(tag, f + 38, 8) == 0;
}

static unsigned long long rd48(const uint8_t *p)
{
    unsigned long long v = 0;
    int i;
    for (i = 5; i >= 0; i--)
        v = v << 8 | p[i];
    return v;
}

static void signed_command(fw_robot *r, unsigned seq, int u, unsigned long long ts,
                           const uint8_t key[32], const uint8_t nonce[8], uint8_t out[48])
{
    uint8_t p[25], f[48];
    memset(p, 0, sizeof p);
    wr16(p + 0, (unsigned)(u & 0xFFFF));
    wr16(p + 2, (unsigned)(u & 0xFFFF));
    wr16(p + 4, (unsigned)(u & 0xFFFF));
    p[8] = 1; /* ENABLE */
    wr32(p + 9, r->tick * 50u); /* answers the newest STATUS */
    make_signed(f, 0x3C, seq, p, EXTRA_COMMAND, 0, ts, key, nonce);
    feed(r, f, 48);
    if (out)
        memcpy(out, f, 48);
}

static void start_keyed(fw_config *c, const uint8_t key[32])
{
    uint16_t raw[3] = {0, 0, 0};
    fake_reset();
    fake_has_key = 1;
    memcpy(fake_key, key, 32);
    fw_config_default(c);
    fw_robot_init(&g_r, c, raw);
    fw_robot_tick(&g_r, 0, raw);
}

static void test_signing(void)
{
    fw_config c;
    uint8_t nonce[8], old_nonce[8], key_b[32], p[25], f[48], cmd_a[48], mac[32];
    const uint8_t *pong, *ses;
    uint16_t raw[3] = {0, 0, 0};
    size_t calls;
    uint32_t k;
    /* the HMAC the tags are computed with: RFC 4231 test case 2 */
    {
        static const uint8_t want[32] = {
            0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60, 0x75, 0x4e, 0x6a, 0x04, 0x24, 0x26, 0x08, 0x95,
            0x75, 0xc7, 0x5a, 0x00, 0x3f, 0x08, 0x9d, 0x27, 0x39, 0x83, 0x9d, 0xec, 0x58, 0xb9,
            0x64, 0xec, 0x38, 0x43};
        const char *msg = "what do ya want for nothing?";
        oml_hmac_sha256((const uint8_t *)"Jefe", 4, (const uint8_t *)msg, strlen(msg), mac);
        CHECK(memcmp(mac, want, 32) == 0);
    }
    /* without a key: no nonce drawn, 32-byte unsigned frames (version 1 behaviour) */
    calls = fake_random_calls;
    start(&c);
    CHECK(!g_r.keyed && fake_random_calls == calls && fake_tx_n == 32 && fake_tx[1] == 0x4F);
    /* ... and a signed COMMAND's tag is not checked (sec. 8 "Rules"): obeyed */
    signed_command(&g_r, 1, 1000, 5, KEY_A, ZERO_NONCE, NULL);
    CHECK(fake_pwm[0] == 1000);

    /* with a key: a nonce of 8 bytes from hal_random at start-up */
    start_keyed(&c, KEY_A);
    CHECK(g_r.keyed && fake_random_calls == calls + 1 && fake_random_n == 8);
    memcpy(nonce, fake_random_last, 8);
    /* tick 0: a signed STATUS, 48 bytes, link 1, its tag over the session nonce */
    CHECK(fake_tx_n == 48 && signed_ok(fake_tx, EXTRA_STATUS, KEY_A, nonce));
    CHECK(fake_tx[2] == 0xC3 && rd16(fake_tx + 3) == 0 && fake_tx[29] == (0x02 | 0x04));
    CHECK(!signed_ok(fake_tx, EXTRA_STATUS, KEY_A, ZERO_NONCE));
    /* signed PING (handshake: zero nonce) -> signed PONG, then SESSION (sec. 8) */
    memset(p, 0, sizeof p);
    p[0] = 0x78; p[1] = 0x56; p[2] = 0x34; p[3] = 0x12;
    make_signed(f, 0x5A, 0, p, EXTRA_PING, 0, 100, KEY_A, ZERO_NONCE);
    feed(&g_r, f, 48);
    CHECK(fake_tx_n == 3 * 48);
    pong = fake_tx + 48;
    ses = fake_tx + 96;
    CHECK(signed_ok(pong, EXTRA_PONG, KEY_A, ZERO_NONCE) && pong[2] == 0xA5);
    CHECK(rd32(pong + 5) == 0x12345678ul && pong[13] == 3 && rd16(pong + 3) == 1);
    CHECK(signed_ok(ses, EXTRA_SESSION, KEY_A, ZERO_NONCE) && ses[2] == 0x69);
    CHECK(rd16(ses + 3) == 2 && rd32(ses + 5) == 0x12345678ul);  /* seq, token */
    CHECK(memcmp(ses + 9, nonce, 8) == 0);                        /* the nonce */
    CHECK(rd16(ses + 17) == 0 && rd16(ses + 19) == 0 && rd16(ses + 21) == 0);
    {
        static const uint8_t zero5[5] = {0};
        CHECK(rd16(ses + 23) == 0 && memcmp(ses + 25, zero5, 5) == 0); /* rx_late, zero */
    }
    /* timestamps strictly increase over the frames sent (sec. 8) */
    CHECK(rd48(fake_tx + 32) < rd48(pong + 32) && rd48(pong + 32) < rd48(ses + 32));
    /* an unsigned PING is not answered, counted as unsigned */
    {
        uint8_t u[32];
        make_frame(u, 0x5A, 1, p, EXTRA_PING);
        feed(&g_r, u, 32);
        CHECK(fake_tx_n == 3 * 48 && g_r.dec.count.unsigned_rejected == 1);
    }
    /* a signed, fresh COMMAND in the session drives the motors */
    signed_command(&g_r, 2, 1500, 1000, KEY_A, nonce, cmd_a);
    CHECK(fake_pwm[0] == 1500 && g_r.state == FW_DRIVE && g_r.cmd_seq == 2);
    fw_robot_tick(&g_r, 1, raw); /* one command per STATUS (docs/protocol.md "Freshness") */
    signed_command(&g_r, 3, 800, 2000, KEY_A, nonce, NULL);
    CHECK(fake_pwm[0] == 800 && g_r.cmd_seq == 3);
    /* rejected, each counted by its reason, none obeyed: */
    send_command(&g_r, 4, 3000, 3000, 3000, 1);                 /* unsigned */
    CHECK(fake_pwm[0] == 800 && g_r.dec.count.unsigned_rejected == 2);
    memcpy(key_b, KEY_A, 32);
    key_b[31] ^= 0x01u;
    signed_command(&g_r, 5, 3000, 3000, key_b, nonce, NULL);    /* another key */
    CHECK(fake_pwm[0] == 800 && g_r.dec.count.bad_signature == 1);
    feed(&g_r, cmd_a, 48);                                      /* replayed */
    CHECK(fake_pwm[0] == 800 && g_r.dec.count.stale == 1 && g_r.cmd_seq == 3);
    signed_command(&g_r, 6, 3000, 1500, KEY_A, nonce, NULL);    /* older timestamp */
    CHECK(fake_pwm[0] == 800 && g_r.dec.count.stale == 2);
    signed_command(&g_r, 7, 3000, 2000, KEY_A, nonce, NULL);    /* same timestamp */
    CHECK(fake_pwm[0] == 800 && g_r.dec.count.stale == 3);
    signed_command(&g_r, 8, 3000, 9000, KEY_A, ZERO_NONCE, NULL); /* without the nonce */
    CHECK(fake_pwm[0] == 800 && g_r.dec.count.bad_signature == 2);
    /* rejected commands do not feed the watchdog: the last good one came in
     * period 1, so period 5 on is off (3 periods without one, sec. 6) */
    for (k = 2; k <= 5; k++) {
        CHECK(fake_pwm[0] == 800);
        fw_robot_tick(&g_r, k, raw);
        feed(&g_r, cmd_a, 48);
        send_command(&g_r, (unsigned)(10 + k), 3000, 3000, 3000, 1);
    }
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_WATCHDOG);
    CHECK(g_r.dec.count.stale == 7 && g_r.dec.count.unsigned_rejected == 6);
    /* the next PING's SESSION reports the counters (sec. 4 "SESSION") */
    fake_tx_n = 0;
    make_signed(f, 0x5A, 9, p, EXTRA_PING, 0, 10000, KEY_A, ZERO_NONCE);
    feed(&g_r, f, 48);
    CHECK(fake_tx_n == 96 && fake_tx[48 + 2] == 0x69);
    CHECK(rd16(fake_tx + 48 + 17) == 2 && rd16(fake_tx + 48 + 19) == 7
          && rd16(fake_tx + 48 + 21) == 6);
    /* a restart is a new session: another nonce; the old session's frames fail */
    memcpy(old_nonce, nonce, 8);
    start_keyed(&c, KEY_A);
    memcpy(nonce, fake_random_last, 8);
    CHECK(memcmp(nonce, old_nonce, 8) != 0 && signed_ok(fake_tx, EXTRA_STATUS, KEY_A, nonce));
    signed_command(&g_r, 20, 1200, 50000, KEY_A, old_nonce, NULL);
    CHECK(fake_pwm[0] == 0 && g_r.dec.count.bad_signature == 1);
    signed_command(&g_r, 21, 1200, 50001, KEY_A, nonce, NULL);
    CHECK(fake_pwm[0] == 1200 && g_r.state == FW_DRIVE);
    /* the robot's frames after that are signed in the new session */
    fw_robot_tick(&g_r, 1, raw);
    CHECK(fake_tx_n == 2 * 48 && signed_ok(fake_tx + 48, EXTRA_STATUS, KEY_A, nonce)
          && fake_tx[48 + 29] == 0x01);
}

/* A COMMAND with its status_t_ms (docs/protocol.md sec. 6 "Freshness"). */
static void command_for(fw_robot *r, unsigned seq, int u, unsigned flags, unsigned long t_ms)
{
    uint8_t p[25], f[32];
    memset(p, 0, sizeof p);
    wr16(p + 0, (unsigned)(u & 0xFFFF));
    wr16(p + 2, (unsigned)(u & 0xFFFF));
    wr16(p + 4, (unsigned)(u & 0xFFFF));
    p[8] = (uint8_t)flags;
    wr32(p + 9, t_ms);
    make_frame(f, 0x3C, seq, p, EXTRA_COMMAND);
    feed(r, f, 32);
}

/* Freshness: a driving COMMAND answers one of the last 3 STATUS frames (t = 50 k ms), each
 * once and in order; a stop is always obeyed. */
static void test_freshness(void)
{
    fw_config c;
    uint16_t raw[3] = {0, 0, 0};
    uint32_t k;
    start(&c);
    for (k = 1; k <= 10; k++)
        fw_robot_tick(&g_r, k, raw); /* the newest STATUS: t = 500 ms */
    command_for(&g_r, 1, 1000, 1, 350u);  /* STATUS 7: three periods old, dead */
    command_for(&g_r, 2, 1000, 1, 510u);  /* not a STATUS time stamp */
    command_for(&g_r, 3, 1000, 1, 550u);  /* ahead of the robot */
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_WATCHDOG && g_r.late == 3);
    command_for(&g_r, 4, 1000, 1, 400u);  /* STATUS 8, two periods old: applied */
    CHECK(fake_pwm[0] == 1000 && g_r.state == FW_DRIVE && g_r.cmd_seq == 4);
    command_for(&g_r, 5, 2000, 1, 400u);  /* the same STATUS again: ignored */
    command_for(&g_r, 6, 2000, 1, 350u);  /* an older one: ignored */
    CHECK(fake_pwm[0] == 1000 && g_r.cmd_seq == 4 && g_r.late == 5);
    command_for(&g_r, 7, 3000, 1, 500u);  /* the newest: applied */
    CHECK(fake_pwm[0] == 3000 && g_r.cmd_seq == 7);
    command_for(&g_r, 8, 0, 0, 0u);       /* motors off, whatever STATUS it names */
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_OFF && g_r.late == 5);
    /* a held-back stream released later: every command answers a STATUS too old */
    for (k = 11; k <= 20; k++) {
        fw_robot_tick(&g_r, k, raw);
        command_for(&g_r, 20 + k, 4000, 1, (unsigned long)(k - 4) * 50u);
    }
    CHECK(fake_pwm[0] == 0 && g_r.late == 15);
}

/* The tick interrupt's watchdog: the main loop held up (no fw_robot_tick, no bytes
 * handled) cannot keep the motors on; at most one PING answered per period; a full
 * transmit ring drops whole frames, never waits. */
static void test_watchdog_isr_and_flood(void)
{
    fw_config c;
    uint16_t raw[3] = {0, 0, 0};
    uint8_t p[25], f[32];
    uint32_t k;
    size_t n;
    start(&c);
    for (k = 1; k <= 5; k++)
        fw_robot_tick(&g_r, k, raw);
    command_for(&g_r, 1, 2000, 1, 250u); /* in period 5 */
    CHECK(fake_pwm[0] == 2000 && g_r.wd_armed);
    /* the main loop stops; only the interrupt runs: ticks 6, 7, 8 hold, 9 zeroes (the
     * tick at which fw_robot_tick zeroes: docs/protocol.md sec. 6) */
    for (k = 6; k <= 8; k++) {
        fw_robot_watchdog_isr(&g_r, k);
        CHECK(fake_pwm[0] == 2000 && fake_pwm[2] == 2000);
    }
    fw_robot_watchdog_isr(&g_r, 9);
    CHECK(fake_pwm[0] == 0 && fake_pwm[1] == 0 && fake_pwm[2] == 0 && g_r.wd_isr_trips == 1);
    fw_robot_watchdog_isr(&g_r, 10);
    CHECK(g_r.wd_isr_trips == 1);
    /* the main loop, late, merges the ticks: STATUS then says WATCHDOG, motors stay off */
    fw_robot_tick(&g_r, 10, raw);
    CHECK(g_r.state == FW_WATCHDOG && (last_status()[29] & 0x02) && fake_pwm[0] == 0);
    /* a fresh command drives again and re-arms it */
    command_for(&g_r, 2, 1000, 1, 500u);
    CHECK(fake_pwm[0] == 1000 && g_r.wd_armed);
    fw_robot_watchdog_isr(&g_r, 11);
    CHECK(fake_pwm[0] == 1000);
    /* a PING flood: 50 PINGs within period 10 get one PONG */
    memset(p, 0, sizeof p);
    n = fake_tx_n;
    for (k = 0; k < 50; k++) {
        p[0] = (uint8_t)k;
        make_frame(f, 0x5A, 100 + k, p, EXTRA_PING);
        feed(&g_r, f, 32);
    }
    CHECK(fake_tx_n == n + 32 && g_r.pings == 50 && g_r.pings_dropped == 49);
    fw_robot_tick(&g_r, 11, raw); /* the next period: one more */
    n = fake_tx_n;
    feed(&g_r, f, 32);
    feed(&g_r, f, 32);
    CHECK(fake_tx_n == n + 32 && g_r.pings_dropped == 50);
    /* the transmit ring full: STATUS dropped whole, seq not used, the tick goes on */
    fake_tx_full = 1;
    n = fake_tx_n;
    k = g_r.tx_seq;
    fw_robot_tick(&g_r, 12, raw);
    CHECK(fake_tx_n == n && g_r.tx_dropped == 1 && g_r.tx_seq == k);
    fake_tx_full = 0;
}

/* No key and no FW_INSECURE (cfg.allow_unkeyed 0): the robot never drives
 * (docs/protocol.md sec. 9, no silent unauthenticated mode), stops are still obeyed. */
static void test_locked_without_key(void)
{
    fw_config c;
    uint16_t raw[3] = {0, 0, 0};
    fake_reset();
    fw_config_default(&c);
    c.allow_unkeyed = 0;
    fw_robot_init(&g_r, &c, raw);
    fw_robot_tick(&g_r, 0, raw);
    CHECK(g_r.locked && !g_r.keyed);
    command_for(&g_r, 1, 2000, 1, 0u);
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_WATCHDOG && g_r.locked_rejected == 1);
    command_for(&g_r, 2, 0, 0, 0u);
    CHECK(fake_pwm[0] == 0 && g_r.state == FW_OFF);
    /* the same with a key: not locked */
    fake_reset();
    fake_has_key = 1;
    fw_robot_init(&g_r, &c, raw);
    CHECK(!g_r.locked && g_r.keyed);
}

int main(void)
{
    test_hbridge();
    test_encoder();
    test_timebase();
    test_framing();
    test_watchdog();
    test_freshness();
    test_watchdog_isr_and_flood();
    test_locked_without_key();
    test_battery_in_robot();
    test_signing();
    printf("test_fw: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
