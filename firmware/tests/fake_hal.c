/* fake_hal.c - see fake_hal.h. */
#include "fake_hal.h"

#include <string.h>

#include "omnimpc_fw/hal.h"

uint16_t fake_pwm[3];
unsigned fake_dir[3];
uint16_t fake_enc[3];
uint8_t fake_tx[8192];
size_t fake_tx_n;
int fake_tx_full;
int fake_has_battery;
uint16_t fake_battery_mV;
uint32_t fake_subtick_us;
int fake_has_pose;
fake_event fake_events[256];
size_t fake_n_events;
int fake_has_key;
uint8_t fake_key[32];
uint8_t fake_random_last[64];
size_t fake_random_n, fake_random_calls;
static uint32_t g_rng = 0x9E3779B9u;

void fake_reset(void)
{
    memset(fake_pwm, 0, sizeof fake_pwm);
    memset(fake_dir, 0, sizeof fake_dir);
    memset(fake_enc, 0, sizeof fake_enc);
    fake_tx_n = 0;
    fake_tx_full = 0;
    fake_has_battery = 0;
    fake_battery_mV = 0;
    fake_subtick_us = 0;
    fake_has_pose = 0;
    fake_n_events = 0;
    fake_has_key = 0;
}

static void event(unsigned ch, char what, unsigned value)
{
    if (fake_n_events < sizeof fake_events / sizeof fake_events[0]) {
        fake_events[fake_n_events].ch = ch;
        fake_events[fake_n_events].what = what;
        fake_events[fake_n_events].value = value;
        fake_n_events++;
    }
}

void hal_init(uint32_t baud) { (void)baud; }
void hal_tick_start(uint32_t period_ms) { (void)period_ms; }
uint32_t hal_subtick_us(void) { return fake_subtick_us; }
void hal_idle(void) {}
void hal_pwm_set(unsigned ch, uint16_t duty)
{
    fake_pwm[ch] = duty;
    event(ch, 'p', duty);
}
void hal_dir_set(unsigned ch, unsigned reverse)
{
    fake_dir[ch] = reverse;
    event(ch, 'd', reverse);
}
uint16_t hal_encoder_count(unsigned ch) { return fake_enc[ch]; }
int hal_uart_getc(uint8_t *byte)
{
    (void)byte;
    return 0;
}
size_t hal_uart_write(const uint8_t *data, size_t n)
{
    size_t i;
    if (fake_tx_n + n > sizeof fake_tx || fake_tx_full)
        return 0; /* the ring is full: nothing queued */
    for (i = 0; i < n; i++)
        fake_tx[fake_tx_n++] = data[i];
    return n;
}
int hal_battery_mV(uint16_t *mV)
{
    *mV = fake_battery_mV;
    return fake_has_battery;
}
int hal_pose(float pose[3], float twist[3])
{
    unsigned i;
    for (i = 0; i < 3; i++) {
        pose[i] = 0.5f * (float)(i + 1);
        twist[i] = -0.25f * (float)(i + 1);
    }
    return fake_has_pose;
}
int hal_link_key(uint8_t key[32])
{
    if (fake_has_key)
        memcpy(key, fake_key, sizeof fake_key);
    return fake_has_key;
}
void hal_random(uint8_t *buf, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        g_rng ^= g_rng << 13; /* xorshift32 */
        g_rng ^= g_rng >> 17;
        g_rng ^= g_rng << 5;
        buf[i] = (uint8_t)(g_rng >> 24);
        if (i < sizeof fake_random_last)
            fake_random_last[i] = buf[i];
    }
    fake_random_n = n;
    fake_random_calls++;
}
