/*
 * robot.h - the robot side of docs/protocol.md: the paper's "microprocessor
 * system responsible for the implementation of the system's instrumentation
 * and the time base generation module (sample time of 50 ms)" (Sec. IV-A).
 *
 * Pieces, each testable on the host with a fake HAL (tests/test_fw.c):
 *   fw_hbridge_*  voltage [mV] -> PWM duty + direction (clip to u_max, supply
 *                 voltage nominal or measured by the ADC)
 *   fw_enc_*      16-bit quadrature counters -> cumulative 32-bit counts ->
 *                 mean wheel speed over the sample
 *   fw_timebase   the tick interrupt: counts ticks, latches the encoders
 *   fw_robot      the protocol (frames through core/src/link.c), the watchdog
 *                 (main loop, and a backstop in the tick interrupt), STATUS / POSE
 *                 at every tick, PONG to at most one PING per period
 *   fw_app_*      the main loop a board runs: init, then poll + hal_idle()
 * C99, no heap, no stdio.
 */
#ifndef OMNIMPC_FW_ROBOT_H
#define OMNIMPC_FW_ROBOT_H

#include <stdint.h>

#include "omnimpc/link.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint16_t period_ms;        /* time base [ms]: T_s of Table I, 50 */
    uint8_t watchdog_periods;  /* zero the motors after this many periods without a
                                  valid COMMAND (docs/protocol.md sec. 6: 3) */
    uint32_t counts_per_rev;   /* encoder counts per wheel revolution (PONG) */
    uint32_t baud;             /* UART bit rate (57 600, docs/protocol.md sec. 1) */
    int16_t u_max_mV;          /* motor voltage limit (u_max of Table I, 6 V) */
    uint16_t supply_mV;        /* nominal H-bridge supply voltage [mV] */
    uint16_t pwm_top;          /* PWM counter top: duty pwm_top = supply on the motor */
    uint8_t battery_comp;      /* scale the duty by the measured supply (hal_battery_mV) */
    uint8_t emulated;          /* STATUS flag EMULATED: the motors are the simulation */
    uint8_t allow_unkeyed;     /* without a link key (hal_link_key 0): 1 drive anyway,
                                  unauthenticated; 0 never drive (docs/protocol.md sec. 9:
                                  no silent unauthenticated mode).  Default: 1 only in a
                                  firmware built with -DFW_INSECURE */
} fw_config;

/* The defaults: 50 ms, watchdog 3 periods, 38 912 counts/rev (512-line
 * encoders x4 x gear 19, src/omnimpc/experiments/setup.py), 57 600 b/s, 6 V,
 * a 12 V supply, PWM top 12 000 (1 mV per duty step), no compensation. */
void fw_config_default(fw_config *c);

/* ---- H-bridge ------------------------------------------------------------- */
typedef struct {
    uint16_t duty;     /* 0 .. pwm_top */
    uint8_t reverse;   /* direction pin */
    uint8_t saturated; /* clipped to u_max, or the supply could not give it */
    int16_t u_mV;      /* the voltage this duty puts on the motor [mV] (reported) */
} fw_hbridge_out;

/* u_mV clipped to +-u_max_mV; duty = round(|u| pwm_top / supply), supply =
 * supply_mV (battery_mV = 0) or the measured battery_mV; a duty above
 * pwm_top is limited to it (saturated, u_mV = +-supply). */
fw_hbridge_out fw_hbridge_map(int16_t u_mV, const fw_config *c, uint16_t battery_mV);

/* ---- encoders --------------------------------------------------------------- */
typedef struct {
    uint16_t last_raw;   /* hardware counter at the last update */
    int32_t count;       /* cumulative counts (wraps mod 2^32, docs/protocol.md sec. 4) */
} fw_encoder;

void fw_enc_init(fw_encoder *e, uint16_t raw);
/* Extend the 16-bit counter: count += (int16)(raw - last_raw) (mod 2^16). */
int32_t fw_enc_update(fw_encoder *e, uint16_t raw);
/* Counts between two cumulative readings, mod 2^32 (docs/protocol.md sec. 4). */
int32_t fw_enc_delta(int32_t now, int32_t then);
/* Mean wheel speed over the sample [rad/s]: delta 2 pi / cpr / dt
 * (docs/protocol.md sec. 4, the arithmetic of omnimpc.plant's encoders). */
float fw_enc_speed(int32_t delta, uint32_t cpr, float dt_s);

/* ---- time base ------------------------------------------------------------------ */
typedef struct {
    volatile uint32_t ticks;      /* ticks since start (written by the ISR only) */
    volatile uint16_t raw[3];     /* encoder counters latched at the last tick */
    uint32_t handled;             /* ticks handled by the main loop */
    uint32_t overruns;            /* ticks the main loop missed (handled late, merged) */
} fw_timebase;

void fw_timebase_init(fw_timebase *tb);
/* The tick interrupt's work: latch the encoders, count the tick. */
void fw_timebase_isr(fw_timebase *tb);
/* Main loop: 1 if a tick is pending (raw set to the latched counters), else 0.
 * When several are pending (the loop was late) they are merged into one and
 * counted in overruns. */
int fw_timebase_take(fw_timebase *tb, uint16_t raw[3]);

/* ---- the robot ------------------------------------------------------------------- */
enum { FW_DRIVE = 0, FW_OFF = 1, FW_WATCHDOG = 2 };

typedef struct {
    fw_config cfg;
    oml_decoder dec;
    fw_encoder enc[3];
    uint32_t tick;            /* index of the last tick (STATUS t_ms = tick period_ms) */
    uint16_t tx_seq;          /* next seq to send */
    uint8_t state;            /* FW_DRIVE / FW_OFF / FW_WATCHDOG */
    int16_t u_mV[3];          /* voltages on the motors now [mV] */
    uint16_t cmd_seq;         /* seq of the COMMAND in effect */
    uint8_t cmd_saturated;    /* that command was clipped */
    uint8_t fresh;            /* a COMMAND arrived during the current period */
    uint8_t saturated;        /* a voltage was clipped during the current period */
    uint8_t missed;           /* periods in a row without a COMMAND (saturates at 255) */
    uint8_t dir[3];           /* direction pins as set */
    uint32_t pings, unexpected;
    /* the watchdog of the tick interrupt (fw_robot_watchdog_isr): a backstop that no
     * byte stream can starve, since the main loop may be kept busy */
    volatile uint8_t wd_armed;    /* motors driven: the tick interrupt watches */
    volatile uint32_t wd_fed;     /* r->tick when the last driving frame was applied */
    volatile uint32_t wd_isr_trips; /* times the tick interrupt zeroed the motors itself */
    volatile uint32_t wd_trip_tick; /* the tick at which it last did */
    uint8_t ping_answered;    /* a PING was answered in period ping_tick */
    uint32_t ping_tick;
    uint32_t pings_dropped;   /* PINGs not answered: at most one per period */
    uint32_t tx_dropped;      /* frames not queued: the transmit ring was full */
    oml_freshness freshness;  /* the last STATUS sent, the last answered ("Freshness") */
    uint32_t late;            /* driving frames ignored: not answering a recent STATUS */
    uint8_t locked;           /* no key and unkeyed driving not allowed: never drives */
    uint32_t locked_rejected; /* driving frames ignored for that */
    float wheel_speed[3];     /* mean wheel speeds over the last period [rad/s] */
#ifdef FW_ONBOARD
    /* onboard mode (docs/protocol.md REFERENCE): the exported controller runs here */
    uint8_t onboard;          /* the last enabling frame was a REFERENCE */
    uint8_t ctrl_ok;          /* omnimpc_robot_setup() succeeded */
    uint32_t ref_tick;        /* the tick before the last REFERENCE arrived */
    double xbar[OML_REF_ROWS][3]; /* its rows x(ref_tick+1..ref_tick+4) */
    double x[3];              /* body twist measured at the last tick */
    uint32_t steps, step_errors; /* controller steps run, and those not solved */
    uint32_t step_tick;       /* the period of the last step ... */
    uint8_t stepped;          /* ... if one ran since the last reset: a REFERENCE in that
                               * period steps it again (omnimpc_robot_step_again), so the
                               * observer and the robust sign count each period once */
#endif
    /* signing (docs/protocol.md sec. 8): keyed = hal_link_key() gave a key; then
     * every frame sent is signed (link id FW_LINK_ID), the decoder delivers only
     * verified fresh frames and counts the others (dec.count.bad_signature,
     * .stale, .unsigned_rejected, reported in SESSION), and auth.nonce is the
     * session nonce drawn from hal_random() at fw_robot_init */
    uint8_t keyed;
    oml_auth auth;
} fw_robot;

/* The robot's link id in signed frames (docs/protocol.md sec. 8: 0 the PC, 1 the robot). */
#define FW_LINK_ID 1u

/* Start-up: motors off (watchdog state until an ENABLE command), encoders
 * zeroed at the counters' present values; with a key (hal_link_key) a new
 * session: nonce from hal_random (docs/protocol.md sec. 8). */
void fw_robot_init(fw_robot *r, const fw_config *c, const uint16_t raw[3]);
/* One received byte: a COMMAND drives the motors at once (docs/protocol.md
 * sec. 6, "--apply arrival") if it answers one of the last OML_FRESH_STATUSES
 * STATUS frames (sec. 6 "Freshness"; else it is counted in r->late), a PING is
 * answered by a PONG (and, with a key, a SESSION right after it, sec. 8).  With
 * a key only signed, verified, fresh frames get here (sec. 8 "Rules").  Built with
 * FW_ONBOARD (an exported controller, omnimpc_robot.h), a REFERENCE switches
 * to onboard mode: the controller's step runs at once for the current period
 * (again, in place of the tick's step, if the tick already ran it) and at every
 * tick (fw_robot_tick) with the references shifted. */
void fw_robot_rx_byte(fw_robot *r, uint8_t byte);
/* Tick k (k = 0 at start-up): end period k-1, send STATUS (t_ms = k period)
 * and POSE, then apply the watchdog to period k. */
void fw_robot_tick(fw_robot *r, uint32_t k, const uint16_t raw[3]);
/* From the tick interrupt, ticks = the time base's tick count: zero the motors when
 * the last driving frame came watchdog_periods + 1 ticks ago or more (the tick at
 * which fw_robot_tick would zero them), however far behind the main loop is. */
void fw_robot_watchdog_isr(fw_robot *r, uint32_t ticks);

/* ---- the application ---------------------------------------------------------------- */
/* The one robot of the firmware: hal_init, fw_robot_init, tick 0, hal_tick_start. */
void fw_app_init(const fw_config *c);
/* Handle the received bytes and a pending tick; then the board calls hal_idle(). */
void fw_app_poll(void);
/* The robot and time base of the application (for boards and diagnostics). */
fw_robot *fw_app_robot(void);
fw_timebase *fw_app_timebase(void);
/* The board's tick interrupt handler calls this every period. */
void fw_tick_isr(void);

#ifdef __cplusplus
}
#endif
#endif
