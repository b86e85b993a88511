/*
 * robot.c - the robot's side of docs/protocol.md (robot.h).  Frames are
 * encoded and decoded by core/src/link.c only.
 */
#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"

#ifdef FW_ONBOARD
#include "omnimpc_robot.h" /* omnimpc export: the controller of onboard mode */
#endif

/* Signing time [10 us units] (docs/protocol.md sec. 8, "Timestamps"): the
 * robot's time since start-up, which the session nonce makes per session;
 * oml_frame_sign keeps it strictly increasing. */
static uint64_t robot_timestamp(const fw_robot *r, uint32_t tick)
{
    return (uint64_t)tick * r->cfg.period_ms * 100u + hal_subtick_us() / 10u;
}

static void send_frame(fw_robot *r, oml_frame *f, uint32_t tick)
{
    uint8_t bytes[OML_SIGNED_FRAME_SIZE];
    size_t n = OML_FRAME_SIZE;
    f->seq = r->tx_seq;
    if (r->keyed) { /* with a key every frame sent is signed (sec. 8, "Rules") */
        if (oml_frame_sign(&r->auth, f, robot_timestamp(r, tick), bytes) != OML_OK)
            return;
        n = OML_SIGNED_FRAME_SIZE;
    } else if (oml_frame_encode(f, bytes) != OML_OK) {
        return;
    }
    if (hal_uart_write(bytes, n) != n) { /* never waits: a full ring drops the frame */
        r->tx_dropped++;
        return;
    }
    r->tx_seq = (uint16_t)(r->tx_seq + 1u); /* +1 per frame sent (sec. 2) */
}

static void motors_zero(fw_robot *r)
{
    unsigned i;
    r->wd_armed = 0;
    for (i = 0; i < 3; i++) {
        hal_pwm_set(i, 0);
        r->u_mV[i] = 0;
    }
}

/* A driving frame was applied: feed the tick interrupt's watchdog, before the motors
 * are driven, so an interrupt in the middle sees a fresh frame. */
static void feed_watchdog(fw_robot *r)
{
    r->wd_fed = r->tick;
    r->wd_armed = 1;
}

/* Drive u [mV]; 1 if a voltage was clipped. */
static int motors_drive(fw_robot *r, const int16_t u[3])
{
    uint16_t battery = 0;
    unsigned i;
    int sat = 0;
    if (r->cfg.battery_comp && !hal_battery_mV(&battery))
        battery = 0;
    for (i = 0; i < 3; i++) {
        fw_hbridge_out o = fw_hbridge_map(u[i], &r->cfg, battery);
        if (o.reverse != r->dir[i]) { /* never switch a bridge's direction under drive */
            hal_pwm_set(i, 0);
            hal_dir_set(i, o.reverse);
            r->dir[i] = o.reverse;
        }
        hal_pwm_set(i, o.duty);
        r->u_mV[i] = o.u_mV;
        sat |= o.saturated;
    }
    return sat;
}

void fw_robot_init(fw_robot *r, const fw_config *c, const uint16_t raw[3])
{
    unsigned i;
    r->cfg = *c;
    oml_decoder_init(&r->dec);
    for (i = 0; i < 3; i++) {
        fw_enc_init(&r->enc[i], raw[i]);
        r->dir[i] = 0;
        hal_dir_set(i, 0);
        r->wheel_speed[i] = 0.0f;
    }
    r->tick = 0;
    r->tx_seq = 0;
    r->state = FW_WATCHDOG; /* power-up: off until the supervisor enables (sec. 6) */
    r->cmd_seq = 0;
    r->cmd_saturated = 0;
    r->fresh = 0;
    r->saturated = 0;
    r->missed = 0;
    r->pings = 0;
    r->unexpected = 0;
    oml_fresh_init(&r->freshness);
    r->late = 0;
    r->wd_armed = 0;
    r->wd_fed = 0;
    r->wd_isr_trips = 0;
    r->wd_trip_tick = 0;
    r->ping_answered = 0;
    r->ping_tick = 0;
    r->pings_dropped = 0;
    r->tx_dropped = 0;
#ifdef FW_ONBOARD
    r->onboard = 0;
    r->ctrl_ok = (uint8_t)(omnimpc_robot_setup() == 0);
    r->ref_tick = 0;
    r->steps = 0;
    r->step_errors = 0;
    r->step_tick = 0;
    r->stepped = 0;
    for (i = 0; i < 3; i++)
        r->x[i] = 0.0;
#endif
    r->keyed = 0;
    oml_auth_clear(&r->auth); /* no key of an earlier start stays (sec. 8, "Rules") */
    {
        uint8_t key[OML_KEY_SIZE], nonce[OML_NONCE_SIZE];
        if (hal_link_key(key)
            && oml_auth_init(&r->auth, key, sizeof key, (uint8_t)FW_LINK_ID) == OML_OK) {
            /* a start-up is a new session: a fresh nonce (sec. 8, "Timestamps and
             * the session nonce"), so frames recorded before it fail their tag */
            hal_random(nonce, sizeof nonce);
            oml_auth_set_nonce(&r->auth, nonce);
            oml_decoder_set_auth(&r->dec, &r->auth);
            r->keyed = 1;
            oml_wipe(nonce, sizeof nonce);
        }
        oml_wipe(key, sizeof key); /* only the HMAC states stay (sec. 8, "Rules") */
    }
    /* no key: drive only if the build says so (sec. 9, no silent unauthenticated mode) */
    r->locked = (uint8_t)(!r->keyed && !r->cfg.allow_unkeyed);
    r->locked_rejected = 0;
    motors_zero(r);
}

static uint32_t robot_ms(const fw_robot *r)
{
    return r->tick * r->cfg.period_ms + hal_subtick_us() / 1000u;
}

/* A frame that drives must answer one of the last STATUS frames of this start-up, each
 * at most once and in order (docs/protocol.md sec. 6, "Freshness"): a command held back
 * by the radio, or recorded and replayed, is dead within OML_FRESH_STATUSES periods. */
static int answers_status(fw_robot *r, uint32_t status_t_ms)
{
    if (r->locked) { /* no key, and unkeyed driving not allowed */
        r->locked_rejected++;
        return 0;
    }
    if (!oml_fresh_accept(&r->freshness, status_t_ms)) {
        r->late++;
        return 0;
    }
    return 1;
}

static void on_command(fw_robot *r, const oml_frame *f)
{
    oml_command m;
    if (oml_unpack_command(f, &m) != OML_OK)
        return;
    /* motors off is always obeyed (stopping is safe); driving must be fresh */
    if ((m.flags & OML_CMD_ENABLE) && !answers_status(r, m.status_t_ms))
        return;
    r->fresh = 1;
    r->missed = 0;
    r->cmd_seq = f->seq; /* echoed in STATUS.cmd_seq */
#ifdef FW_ONBOARD
    r->onboard = 0; /* voltages again */
#endif
    if (m.flags & OML_CMD_ENABLE) {
        feed_watchdog(r);
        r->cmd_saturated = (uint8_t)motors_drive(r, m.u_mV);
        r->saturated |= r->cmd_saturated;
        r->state = FW_DRIVE;
    } else {
        motors_zero(r);
        r->cmd_saturated = 0;
        r->state = FW_OFF;
    }
}

#ifdef FW_ONBOARD
/* The controller's step for period `tick`: x measured at the tick, the rows of
 * the last REFERENCE shifted by the ticks since (docs/protocol.md sec. 6).  A
 * second step in the same period replaces the first (step_again): the
 * controller's state (observer, robust sign) advances once per period. */
static void onboard_step(fw_robot *r, uint32_t tick)
{
    int status, again = r->stepped && r->step_tick == tick;
    double xbar[OMNIMPC_ROBOT_XBAR_LEN], u[3];
    int16_t mV[3];
    uint32_t age = tick - r->ref_tick;
    unsigned i, j;
    for (i = 0; i < (unsigned)OMNIMPC_ROBOT_HP; i++) {
        uint32_t row = age + i;
        if (row >= OML_REF_ROWS)
            row = OML_REF_ROWS - 1; /* the last row held */
        for (j = 0; j < 3; j++)
            xbar[3 * i + j] = r->xbar[row][j];
    }
    status = again ? omnimpc_robot_step_again(r->x, xbar, u) : omnimpc_robot_step(r->x, xbar, u);
    if (status > 1) /* not solved: u is the fallback */
        r->step_errors++;
    r->steps++;
    r->step_tick = tick;
    r->stepped = 1;
    for (i = 0; i < 3; i++)
        if (oml_volts_to_mV(u[i], &mV[i]) != OML_OK) /* u is finite, |u| <= u_max */
            mV[i] = 0;
    r->cmd_saturated = (uint8_t)motors_drive(r, mV);
    r->saturated |= r->cmd_saturated;
}

static void on_reference(fw_robot *r, const oml_frame *f)
{
    oml_reference m;
    unsigned i;
    if (oml_unpack_reference(f, &m) != OML_OK)
        return;
    if ((m.flags & OML_REF_ENABLE) && !answers_status(r, m.status_t_ms))
        return;
    r->fresh = 1; /* feeds the watchdog like a COMMAND */
    r->missed = 0;
    r->cmd_seq = f->seq;
    if (!(m.flags & OML_REF_ENABLE) || !r->ctrl_ok) {
        motors_zero(r);
        r->cmd_saturated = 0;
        r->onboard = 0;
        r->state = FW_OFF;
        return;
    }
    if (!r->onboard || r->state != FW_DRIVE) {
        omnimpc_robot_reset(); /* a new run: no plan, sign or estimate from an old one */
        r->stepped = 0;
    }
    for (i = 0; i < OML_REF_ROWS; i++)
        oml_reference_row_get(&m, (int)i, r->xbar[i]);
    r->ref_tick = r->tick; /* computed from the STATUS of this tick */
    r->onboard = 1;
    r->state = FW_DRIVE;
    feed_watchdog(r);
    onboard_step(r, r->tick); /* this period, at once */
}
#endif

static void on_ping(fw_robot *r, const oml_frame *f)
{
    oml_ping ping;
    oml_pong pong;
    oml_frame out;
    uint32_t wd = (uint32_t)r->cfg.watchdog_periods * r->cfg.period_ms;
    if (oml_unpack_ping(f, &ping) != OML_OK)
        return;
    r->pings++;
    /* at most one answer per period: a flood of (recorded) PINGs costs the line at most
     * 2 frames per period and cannot crowd out STATUS (docs/protocol.md sec. 9) */
    if (r->ping_answered && r->ping_tick == r->tick) {
        r->pings_dropped++;
        return;
    }
    r->ping_answered = 1;
    r->ping_tick = r->tick;
    pong.token = ping.token;
    pong.t_ms = robot_ms(r);
    pong.version = OML_PROTOCOL_VERSION;
    pong.period_ms = r->cfg.period_ms;
    pong.watchdog_ms = (uint16_t)(wd > 0xFFFFu ? 0xFFFFu : wd);
    pong.counts_per_rev = r->cfg.counts_per_rev;
    pong.rx_frames = (uint16_t)r->dec.count.frames;
    pong.rx_crc_errors = (uint16_t)r->dec.count.crc_errors;
    pong.rx_framing_errors = (uint16_t)r->dec.count.framing_errors;
    pong.rx_lost = (uint16_t)r->dec.count.seq_lost;
    if (oml_pack_pong(&pong, &out) == OML_OK)
        send_frame(r, &out, r->tick); /* at once (sec. 6) */
    if (r->keyed) {
        /* a (verified) PING starts a PC session: its timestamps start afresh, so a PC
         * whose clock is behind an earlier one's is not rejected as stale until a
         * reboot (sec. 8); a replayed command this would let through is dead by
         * freshness (sec. 6) */
        oml_auth_forget(&r->auth);
        /* right after the PONG: the same token, the nonce, the reject counters
         * (sec. 4 "SESSION", sec. 8 "Handshake with a key") */
        oml_session ses;
        unsigned i;
        ses.token = ping.token;
        for (i = 0; i < OML_NONCE_SIZE; i++)
            ses.nonce[i] = r->auth.nonce[i];
        ses.rx_bad_signature = (uint16_t)r->dec.count.bad_signature;
        ses.rx_stale = (uint16_t)r->dec.count.stale;
        ses.rx_unsigned = (uint16_t)r->dec.count.unsigned_rejected;
        ses.rx_late = (uint16_t)r->late;
        if (oml_pack_session(&ses, &out) == OML_OK)
            send_frame(r, &out, r->tick);
    }
}

void fw_robot_rx_byte(fw_robot *r, uint8_t byte)
{
    oml_frame f;
    if (!oml_decoder_push(&r->dec, byte, &f))
        return;
    switch (f.type) {
    case OML_MSG_COMMAND:
        on_command(r, &f);
        break;
    case OML_MSG_PING:
        on_ping(r, &f);
        break;
#ifdef FW_ONBOARD
    case OML_MSG_REFERENCE:
        on_reference(r, &f);
        break;
#endif
    default: /* robot -> PC frames coming back: an echoing or crossed link */
        r->unexpected++;
        break;
    }
}

void fw_robot_tick(fw_robot *r, uint32_t k, const uint16_t raw[3])
{
    oml_status st;
    oml_frame f;
    oml_pose pose;
    unsigned i;
    uint32_t elapsed = k - r->tick; /* periods since the last tick handled (1 normally) */
    if (r->state == FW_DRIVE && !r->wd_armed && k - r->wd_trip_tick >= 1u) {
        /* the tick interrupt zeroed the motors before the period that ends now (this
         * loop was held up): this STATUS reports them off */
        motors_zero(r);
        r->state = FW_WATCHDOG;
    }
    /* end of period k-1: the encoders at the tick */
    for (i = 0; i < 3; i++) {
        int32_t before = r->enc[i].count;
        int32_t now = fw_enc_update(&r->enc[i], raw[i]);
        st.counts[i] = now;
        if (elapsed > 0u)
            r->wheel_speed[i] = fw_enc_speed(fw_enc_delta(now, before), r->cfg.counts_per_rev,
                                             (float)(elapsed * r->cfg.period_ms) * 1e-3f);
        st.u_mV[i] = r->u_mV[i];
    }
    st.t_ms = k * r->cfg.period_ms;
    st.cmd_seq = r->cmd_seq;
    st.flags = 0;
    if (r->cfg.emulated)
        st.flags |= OML_ST_EMULATED;
    if (r->state == FW_DRIVE)
        st.flags |= OML_ST_ENABLED;
    if (r->state == FW_WATCHDOG)
        st.flags |= OML_ST_WATCHDOG;
    if (k == 0u || !r->fresh)
        st.flags |= OML_ST_STALE;
    if (r->saturated)
        st.flags |= OML_ST_SATURATED;
    if (oml_pack_status(&st, &f) == OML_OK)
        send_frame(r, &f, k);
    oml_fresh_sent(&r->freshness, st.t_ms); /* commands may answer it from now on */
    if (hal_pose(pose.pose, pose.twist)) {
        pose.tick = (uint8_t)(k & 0xFFu); /* (t_ms / period_ms) mod 256 */
        if (oml_pack_pose(&pose, &f) == OML_OK) /* refuses non-finite values */
            send_frame(r, &f, k);
    }
    /* start of period k: the watchdog (sec. 6); the tick interrupt may have zeroed the
     * motors already (fw_robot_watchdog_isr) while this loop was held up */
    if (r->state == FW_DRIVE && !r->wd_armed) {
        motors_zero(r);
        r->state = FW_WATCHDOG;
    }
    if (k > 0u && !r->fresh) {
        uint32_t m = r->missed + elapsed;
        r->missed = (uint8_t)(m > 255u ? 255u : m);
    }
    if (r->state != FW_WATCHDOG && r->missed >= r->cfg.watchdog_periods) {
        motors_zero(r);
        r->state = FW_WATCHDOG;
    }
    r->fresh = 0;
    r->saturated = (uint8_t)(r->state == FW_DRIVE && r->cmd_saturated);
    r->tick = k;
#ifdef FW_ONBOARD
    /* onboard mode: the controller closes the velocity loop at every tick */
    {
        double w[3];
        for (i = 0; i < 3; i++)
            w[i] = (double)r->wheel_speed[i];
        omnimpc_robot_body_twist(w, r->x); /* x(k): the mean twist over period k-1 */
    }
    if (r->onboard && r->state == FW_DRIVE)
        onboard_step(r, k);
#endif
}

void fw_robot_watchdog_isr(fw_robot *r, uint32_t ticks)
{
    unsigned i;
    /* ticks - wd_fed periods since the period of the last driving frame: fw_robot_tick
     * zeroes at watchdog_periods + 1 of them (its "missed" count reaches watchdog_periods) */
    if (!r->wd_armed || ticks - r->wd_fed <= (uint32_t)r->cfg.watchdog_periods)
        return;
    for (i = 0; i < 3; i++)
        hal_pwm_set(i, 0);
    r->wd_armed = 0;
    r->wd_trip_tick = ticks;
    r->wd_isr_trips = r->wd_isr_trips + 1u;
}
