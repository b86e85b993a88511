/*
 * hal_mps2.c - hal.h for QEMU's mps2-an386 (Cortex-M4F) and mps2-an500
 * (Cortex-M7): SysTick on the 25 MHz core clock as the time base, CMSDK APB
 * UART0 at 0x40004000 (RX interrupt into a ring; TX from a ring refilled by the TX
 * interrupt, so hal_uart_write never waits: hal.h), and the
 * simulated robot (sim_robot.h) standing in for H-bridges, motors and
 * encoders.  A real board replaces the sim_robot calls with its PWM timers,
 * GPIOs, quadrature timers and ADC (README.md, "Bring-up").
 *
 * Link key (docs/protocol.md sec. 9): boards/link_key.c.
 * Entropy: these boards have no TRNG; hal_random() is a WEAK fallback (timer
 * jitter through SHA-256, boards/weak_entropy.c).  A real board must use its TRNG.
 */
#include <stdint.h>

#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"
#include "sim_robot.h"

#define SYSCLK_HZ 25000000u
#define SUPPLY_MV 12000u
#define PWM_TOP 12000u

#include "mps2_regs.h"

#define STATE_TXFULL 0x1u
#define STATE_RXFULL 0x2u
#define CTRL_TXEN 0x1u
#define CTRL_RXEN 0x2u
#define CTRL_TXINTEN 0x4u
#define CTRL_RXINTEN 0x8u
#define INT_TX 0x1u
#define INT_RX 0x2u

static sim_robot g_sim;
static uint32_t g_reload = SYSCLK_HZ / 20u - 1u, g_period_us = 50000u;
static volatile uint8_t g_rx[256];
static volatile uint8_t g_rx_head, g_rx_tail;
static volatile uint32_t g_event, g_rx_overrun;
static void tx_pump(void);
/* Two periods of signed traffic (STATUS + POSE, 96 bytes) and a PONG + SESSION: a
 * transmitter that falls behind drops frames rather than queue STATUS frames until
 * they are too old to answer (docs/protocol.md sec. 6 "Freshness"). */
#define TX_SIZE 288u
static volatile uint8_t g_tx[TX_SIZE];
static volatile uint16_t g_tx_head, g_tx_tail;

static uint32_t irq_save(void)
{
    uint32_t primask;
    __asm volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

static void irq_restore(uint32_t primask)
{
    __asm volatile("msr primask, %0" ::"r"(primask) : "memory");
}

void hal_init(uint32_t baud)
{
    (void)sim_robot_init(&g_sim, SUPPLY_MV, PWM_TOP);
    UART_BAUDDIV = SYSCLK_HZ / baud;
    UART_CTRL = CTRL_TXEN | CTRL_RXEN | CTRL_TXINTEN | CTRL_RXINTEN;
    NVIC_IPR0 = (NVIC_IPR0 & ~0xFFFFu) | 0x4040u; /* UART RX and TX below the tick */
    NVIC_ISER0 = (1u << 0) | (1u << 1);           /* UART0 RX: IRQ 0, TX: IRQ 1 */
    __asm volatile("cpsie i" ::: "memory");
}

void hal_tick_start(uint32_t period_ms)
{
    g_period_us = period_ms * 1000u;
    g_reload = SYSCLK_HZ / 1000u * period_ms - 1u; /* 1 249 999 < 2^24 at 50 ms */
    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu);          /* SysTick: highest priority */
    SYST_RVR = g_reload;
    SYST_CVR = 0;
    SYST_CSR = 0x7u; /* core clock, interrupt, enable */
}

/* Hardware time [us since start]; at most the next tick while it is pending. */
static uint64_t hw_now_us(void)
{
    uint32_t s = irq_save();
    uint64_t tick = (uint64_t)fw_app_timebase()->ticks;
    uint32_t cvr = SYST_CVR;
    uint64_t t;
    if (SCB_ICSR & ICSR_PENDSTSET)
        t = (tick + 1u) * g_period_us;
    else
        t = tick * g_period_us + (uint64_t)(g_reload - cvr) / (SYSCLK_HZ / 1000000u);
    irq_restore(s);
    return t;
}

uint32_t hal_subtick_us(void)
{
    uint64_t now = hw_now_us(), tick = (uint64_t)fw_app_timebase()->ticks * g_period_us;
    return now > tick ? (uint32_t)(now - tick) : 0u;
}

void hal_idle(void)
{
    __asm volatile("cpsid i" ::: "memory");
    if (!g_event)
        __asm volatile("wfi"); /* a pending interrupt wakes it even masked */
    g_event = 0;
    __asm volatile("cpsie i" ::: "memory");
}

void SysTick_Handler(void)
{
    /* the simulated hardware reaches the tick, then the firmware's tick */
    sim_robot_advance(&g_sim, ((uint64_t)fw_app_timebase()->ticks + 1u) * g_period_us);
    sim_robot_latch(&g_sim);
    fw_tick_isr();
    g_event = 1;
}

/* Move the received bytes into the ring (interrupts masked or in the ISR). */
static void rx_drain(void)
{
    while (UART_STATE & STATE_RXFULL) {
        uint8_t b = (uint8_t)UART_DATA;
        uint8_t next = (uint8_t)(g_rx_head + 1u);
        if (next != g_rx_tail) {
            g_rx[g_rx_head] = b;
            g_rx_head = next;
        } else {
            g_rx_overrun++;
        }
    }
}

void UART0RX_Handler(void)
{
    /* clear first, then drain: a byte arriving after the drain raises it again */
    UART_INTCLEAR = INT_RX;
    rx_drain();
    g_event = 1;
}

int hal_uart_getc(uint8_t *byte)
{
    if (g_rx_tail == g_rx_head) {
        uint32_t s = irq_save();
        rx_drain(); /* belt and braces: a byte whose interrupt was missed */
        tx_pump();  /* and a transmitter whose interrupt was */
        irq_restore(s);
        if (g_rx_tail == g_rx_head)
            return 0;
    }
    *byte = g_rx[g_rx_tail];
    g_rx_tail = (uint8_t)(g_rx_tail + 1u);
    return 1;
}

/* Hand the transmitter what it takes now (interrupts masked or in the ISR); the TX
 * interrupt, raised when a byte has left, calls it again. */
static void tx_pump(void)
{
    while (g_tx_tail != g_tx_head && !(UART_STATE & STATE_TXFULL)) {
        UART_DATA = g_tx[g_tx_tail];
        g_tx_tail = (uint16_t)((g_tx_tail + 1u) % TX_SIZE);
    }
}

void UART0TX_Handler(void)
{
    UART_INTCLEAR = INT_TX;
    tx_pump();
}

size_t hal_uart_write(const uint8_t *data, size_t n)
{
    uint32_t s = irq_save();
    size_t i, used = (g_tx_head + TX_SIZE - g_tx_tail) % TX_SIZE;
    if (used + n >= TX_SIZE) { /* no room for the whole frame: dropped, never torn */
        irq_restore(s);
        return 0;
    }
    for (i = 0; i < n; i++) {
        g_tx[g_tx_head] = data[i];
        g_tx_head = (uint16_t)((g_tx_head + 1u) % TX_SIZE);
    }
    tx_pump(); /* an idle transmitter starts at once */
    irq_restore(s);
    return n;
}

/* The simulated drive is shared with the tick interrupt: masked while it integrates. */
void hal_pwm_set(unsigned ch, uint16_t duty)
{
    uint32_t s = irq_save();
    sim_robot_pwm(&g_sim, ch, duty, hw_now_us());
    irq_restore(s);
}

void hal_dir_set(unsigned ch, unsigned reverse)
{
    uint32_t s = irq_save();
    sim_robot_dir(&g_sim, ch, reverse, hw_now_us());
    irq_restore(s);
}

uint16_t hal_encoder_count(unsigned ch) { return sim_robot_encoder(&g_sim, ch); }

int hal_battery_mV(uint16_t *mV)
{
    *mV = SUPPLY_MV;
    return 1;
}

int hal_pose(float pose[3], float twist[3])
{
    unsigned i;
    for (i = 0; i < 3; i++) {
        pose[i] = g_sim.pose[i];
        twist[i] = g_sim.twist[i];
    }
    return 1;
}

/* Entropy (docs/protocol.md sec. 8): these boards have no TRNG, hal_random() is the
 * WEAK fallback of boards/weak_entropy.c; the key: boards/link_key.c. */

int main(void)
{
    fw_config cfg;
    fw_config_default(&cfg);
    cfg.supply_mV = SUPPLY_MV;
    cfg.pwm_top = PWM_TOP;
    cfg.battery_comp = 1;
    cfg.emulated = 1;
    fw_app_init(&cfg);
    for (;;) {
        fw_app_poll();
        hal_idle();
    }
}
