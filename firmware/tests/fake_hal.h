/* fake_hal.h - hal.h for the unit tests: records outputs, scripted inputs. */
#ifndef FAKE_HAL_H
#define FAKE_HAL_H
#include <stddef.h>
#include <stdint.h>

extern uint16_t fake_pwm[3];
extern unsigned fake_dir[3];
extern uint16_t fake_enc[3];
extern uint8_t fake_tx[8192];
extern size_t fake_tx_n;
extern int fake_tx_full; /* 1: hal_uart_write queues nothing (a full transmit ring) */
extern int fake_has_battery;
extern uint16_t fake_battery_mV;
extern uint32_t fake_subtick_us;
extern int fake_has_pose;
/* every hal_pwm_set / hal_dir_set in order: ch, 'p' or 'd', value */
typedef struct { unsigned ch; char what; unsigned value; } fake_event;
extern fake_event fake_events[256];
extern size_t fake_n_events;
/* link key (hal_link_key) and entropy (hal_random: a xorshift generator whose
 * state fake_reset does not touch, so each start draws other bytes) */
extern int fake_has_key;
extern uint8_t fake_key[32];
extern uint8_t fake_random_last[64];
extern size_t fake_random_n, fake_random_calls;
void fake_reset(void);
#endif
