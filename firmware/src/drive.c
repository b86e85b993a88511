/*
 * drive.c - H-bridge mapping and encoder arithmetic (robot.h).
 */
#include "omnimpc_fw/robot.h"

void fw_config_default(fw_config *c)
{
    c->period_ms = 50;            /* T_s, Table I */
    c->watchdog_periods = 3;      /* docs/protocol.md sec. 6 */
    c->counts_per_rev = 512u * 4u * 19u;
    c->baud = 57600u;             /* docs/protocol.md sec. 1 */
    c->u_max_mV = 6000;           /* u_max, eq. (23) */
    c->supply_mV = 12000;
    c->pwm_top = 12000;
    c->battery_comp = 0;
    c->emulated = 0;
#ifdef FW_INSECURE
    c->allow_unkeyed = 1; /* an explicit build flag: the unauthenticated link of version 1 */
#else
    c->allow_unkeyed = 0;
#endif
}

fw_hbridge_out fw_hbridge_map(int16_t u_mV, const fw_config *c, uint16_t battery_mV)
{
    fw_hbridge_out o;
    int32_t u = u_mV;
    uint32_t mag, supply, duty;
    o.saturated = 0;
    if (u > c->u_max_mV) {
        u = c->u_max_mV;
        o.saturated = 1;
    } else if (u < -(int32_t)c->u_max_mV) {
        u = -(int32_t)c->u_max_mV;
        o.saturated = 1;
    }
    o.reverse = (uint8_t)(u < 0);
    mag = (uint32_t)(u < 0 ? -u : u);
    supply = (c->battery_comp && battery_mV > 0) ? battery_mV : c->supply_mV;
    if (supply == 0u) { /* no supply: nothing to drive with */
        o.duty = 0;
        o.saturated = (uint8_t)(o.saturated || mag > 0u);
        o.u_mV = 0;
        return o;
    }
    /* the mean voltage of a PWM H-bridge is duty / top x supply */
    duty = (mag * c->pwm_top + supply / 2u) / supply;
    if (duty > c->pwm_top) {
        duty = c->pwm_top;
        mag = supply > 32767u ? 32767u : supply;
        o.saturated = 1;
    }
    o.duty = (uint16_t)duty;
    o.u_mV = (int16_t)(o.reverse ? -(int32_t)mag : (int32_t)mag);
    return o;
}

void fw_enc_init(fw_encoder *e, uint16_t raw)
{
    e->last_raw = raw;
    e->count = 0;
}

int32_t fw_enc_update(fw_encoder *e, uint16_t raw)
{
    /* the counter moved by less than half its range: the difference mod 2^16 */
    int16_t d = (int16_t)(uint16_t)(raw - e->last_raw);
    e->last_raw = raw;
    e->count = (int32_t)(uint32_t)((uint32_t)e->count + (uint32_t)(int32_t)d);
    return e->count;
}

int32_t fw_enc_delta(int32_t now, int32_t then)
{
    return (int32_t)((uint32_t)now - (uint32_t)then);
}

float fw_enc_speed(int32_t delta, uint32_t cpr, float dt_s)
{
    /* omega = dcounts 2 pi / counts_per_rev / dt (docs/protocol.md sec. 4) */
    return (float)delta * (6.28318530717958647692f / (float)cpr) / dt_s;
}
