/*
 * hal.h - everything the robot firmware needs from the hardware.  Porting the
 * firmware to a new board means writing one C file that implements these
 * functions (see README.md, "Bring-up"); nothing else touches registers.
 *
 * Channels 0, 1, 2 are wheels 1, 2, 3 of the paper (Fig. 1, eqs. 7-9): the
 * voltage u_i and the encoder of wheel i.  Positive voltage drives the wheel
 * so that its encoder counts up (positive rim speed of G' x, eqs. 7-9).
 *
 * Implementations in this tree: boards/host/hal_host.c (a POSIX process, a
 * pty as the UART, the simulated robot as motors and encoders) and
 * boards/mps2/hal_mps2.c (QEMU's mps2-an386 / mps2-an500: SysTick, CMSDK
 * UART0, the simulated robot), boards/stm32f405/hal_stm32f405.c (an STM32F405/407
 * at register level; README.md "Bring-up"); tests/fake_hal.c for the unit tests.
 */
#ifndef OMNIMPC_FW_HAL_H
#define OMNIMPC_FW_HAL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- time base -------------------------------------------------------- */
/* Clocks, pins, UART (8N1 at baud), PWM timers (all outputs at duty 0),
 * encoder counters; interrupts enabled on return. */
void hal_init(uint32_t baud);
/* Start the periodic interrupt: every period_ms it must call fw_tick_isr()
 * (robot.h).  Typically SysTick or a hardware timer at the highest priority: the
 * tick interrupt also runs the watchdog (fw_robot_watchdog_isr), so it must preempt
 * anything the main loop may be busy with. */
void hal_tick_start(uint32_t period_ms);
/* Microseconds since the last tick (0 if the board cannot tell). */
uint32_t hal_subtick_us(void);
/* Sleep until the next interrupt (WFI); may return at once. */
void hal_idle(void);

/* ---- H-bridges ---------------------------------------------------------- */
/* PWM duty of channel ch, 0 (off) ... top (always on); top is
 * fw_config.pwm_top, the value the board's PWM timer counts to. */
void hal_pwm_set(unsigned ch, uint16_t duty);
/* Direction pin of channel ch: 0 forward (positive voltage), 1 reverse. */
void hal_dir_set(unsigned ch, unsigned reverse);

/* ---- encoders ----------------------------------------------------------- */
/* Free-running quadrature counter of channel ch (x4 decoding), 16 bits, counting
 * up when the wheel turns forward.  The firmware extends it to 32 bits at each
 * tick, so it must not move by 32768 counts or more within one period.
 * Called from fw_tick_isr(). */
uint16_t hal_encoder_count(unsigned ch);

/* ---- UART ------------------------------------------------------------------ */
/* Take one received byte: 1 and *byte set, or 0 when none is waiting.  Boards
 * buffer received bytes in their RX interrupt (a ring of >= 64 bytes). */
int hal_uart_getc(uint8_t *byte);
/* Queue n bytes (one frame) for sending; never blocks (docs/protocol.md sec. 9,
 * "Availability": a byte stream must not hold up the control path).  The board keeps
 * a transmit ring (>= 256 bytes) drained by its TX interrupt or DMA at the line rate.
 * Returns n when all n bytes were queued, 0 when the ring had not room for all of them
 * (nothing queued: a frame is dropped whole, never torn). */
size_t hal_uart_write(const uint8_t *data, size_t n);

/* ---- link security (docs/protocol.md sections 8 and 9) ------------------------ */
/* The robot's 32-byte link key: 1 and key[0..32) set if the board has one,
 * 0 if not (then the link is unauthenticated, as protocol version 1).  Keep it
 * in read-protected flash (section 9, "Provisioning keys"); the firmware copies
 * it into its HMAC states once at start-up and wipes its copy. */
int hal_link_key(uint8_t key[32]);
/* n random bytes for the session nonce (section 8: a new one at every start-up).
 * Called once per start, before the tick starts.  A real board uses its TRNG;
 * a board without one must say what it does instead (boards/mps2/hal_mps2.c:
 * a weak fallback, README.md "Bring-up"). */
void hal_random(uint8_t *buf, size_t n);

/* ---- optional --------------------------------------------------------------- */
/* Battery (H-bridge supply) voltage [mV] from the ADC: 1 and *mV set, 0 if the
 * board has no such measurement (then the nominal supply is assumed). */
int hal_battery_mV(uint16_t *mV);
/* The robot's pose estimate at the last tick (x, y [m], theta [rad]) and twist
 * (v, v_n [m/s], w [rad/s]), sent as POSE: 1 if the board has one, else 0 (no
 * POSE frames).  The simulation HAL gives the simulated robot's true pose. */
int hal_pose(float pose[3], float twist[3]);

#ifdef __cplusplus
}
#endif
#endif
