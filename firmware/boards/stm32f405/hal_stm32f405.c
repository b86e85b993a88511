/*
 * hal_stm32f405.c - hal.h for an STM32F405/407 at register level (no vendor
 * library): the clock tree to 168 MHz from an 8 MHz crystal (HSI fallback), SysTick
 * as the 50 ms time base and the tick/watchdog interrupt, USART1 at 8N1 with a
 * receive ring filled by its RXNE interrupt and a transmit ring drained by its TXE
 * interrupt (hal_uart_write never waits), the motor side of stm32_periph.c (TIM1
 * PWM, direction pins, encoder timers, battery ADC), the IWDG refreshed by the tick
 * behind the firmware's own watchdog, and the session nonce from the RNG.
 *
 * -DSTM32_SIM_ROBOT (the QEMU netduinoplus2 image, README.md "Bring-up"): the
 * simulated robot (sim_robot.h) in place of PWM, encoders and ADC, and no clock
 * set-up (QEMU has no RCC model; its netduinoplus2 runs the core at 168 MHz), and
 * the weak entropy of boards/weak_entropy.c (QEMU has no RNG model either).
 */
#include <stdint.h>

#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"
#include "stm32_periph.h"
#include "stm32f405_regs.h"

#include "../armv7m_regs.h"

#define HSE_HZ 8000000u
#define HSI_HZ 16000000u
#define SUPPLY_MV 12000u
#define READY_SPINS 200000u /* ~10 ms at 16 MHz: a crystal starts within 2 ms (datasheet) */

/* Which clock the core runs on (README.md "Bring-up": read it with the debugger,
 * `print g_clock`): the HSI is 1 % accurate, enough for the UART, not for a clock. */
enum { CLOCK_PLL_HSE = 1, CLOCK_PLL_HSI = 2, CLOCK_HSI = 3, CLOCK_EMULATED = 4 };
volatile uint32_t g_clock;
static uint32_t g_sysclk = HSI_HZ, g_pclk2 = HSI_HZ;

#ifdef STM32_SIM_ROBOT
#include "sim_robot.h"
static sim_robot g_sim;
#endif

static uint32_t g_reload, g_period_us = 50000u;
static volatile uint8_t g_rx[256];
static volatile uint8_t g_rx_head, g_rx_tail;
static volatile uint32_t g_event, g_rx_overrun;
#define TX_SIZE 512u
static volatile uint8_t g_tx[TX_SIZE];
static volatile uint16_t g_tx_head, g_tx_tail;

static uint32_t irq_save(void)
{
    uint32_t primask;
    __asm volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

static void irq_restore(uint32_t primask) { __asm volatile("msr primask, %0" ::"r"(primask) : "memory"); }

#ifndef STM32_SIM_ROBOT /* the clock and the RNG of real silicon */
static int wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    uint32_t n;
    for (n = 0; n < READY_SPINS; n++)
        if ((*reg & mask) == want)
            return 1;
    return 0;
}
#endif

/* RM0090 sec. 6.3.2-6.3.3 and 7.2: VCO in = 1 MHz (M = source / 1 MHz), VCO =
 * 336 MHz, SYSCLK = VCO / 2 = 168 MHz, 48 MHz = VCO / 7; AHB 168, APB1 42, APB2 84
 * MHz; five flash wait states at 168 MHz and 3.3 V (sec. 3.5.1, Table 10). */
static void clock_init(void)
{
#ifdef STM32_SIM_ROBOT
    g_sysclk = 168000000u;
    g_pclk2 = 84000000u;
    g_clock = CLOCK_EMULATED;
#else
    uint32_t src = RCC_PLLCFGR_SRC_HSE, m = HSE_HZ / 1000000u;
    RCC_CR |= RCC_CR_HSEON;
    if (!wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY)) { /* no crystal: the HSI */
        RCC_CR &= ~RCC_CR_HSEON;
        src = 0u;
        m = HSI_HZ / 1000000u;
    }
    RCC_APB1ENR |= RCC_APB1ENR_PWR;
    PWR_CR |= PWR_CR_VOS;
    FLASH_ACR = FLASH_ACR_5WS_CACHES;
    RCC_PLLCFGR = m | (336u << 6) | (0u << 16) | src | (7u << 24);
    RCC_CFGR = RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2; /* before the switch */
    RCC_CR |= RCC_CR_PLLON;
    if (wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        RCC_CFGR |= RCC_CFGR_SW_PLL;
        if (wait_set(&RCC_CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL)) {
            g_sysclk = 168000000u;
            g_pclk2 = 84000000u;
            g_clock = src ? CLOCK_PLL_HSE : CLOCK_PLL_HSI;
            return;
        }
    }
    RCC_CFGR = 0u; /* the PLL did not lock: 16 MHz HSI, buses undivided */
    g_clock = CLOCK_HSI;
#endif
}

void hal_init(uint32_t baud)
{
    clock_init();
#ifdef STM32_SIM_ROBOT
    (void)sim_robot_init(&g_sim, SUPPLY_MV, STM32_PWM_TOP);
#else
    stm32_pwm_init();
    stm32_enc_init();
    stm32_adc_init();
#endif
    /* USART1 on PA9 (TX), PA10 (RX), AF7 (sec. 8.3.2); BRR = f_PCLK2 / baud at
     * 16x oversampling (sec. 30.3.4: mantissa and fraction in sixteenths) */
    RCC_AHB1ENR |= 1u << PORT_A;
    RCC_APB2ENR |= RCC_APB2ENR_USART1;
    GPIO_AFR(PORT_A, 9u) = (GPIO_AFR(PORT_A, 9u) & ~0xFF0u) | (7u << 4) | (7u << 8);
    GPIO_PUPDR(PORT_A) = (GPIO_PUPDR(PORT_A) & ~(3u << 20)) | (1u << 20); /* RX pull-up */
    GPIO_MODER(PORT_A) = (GPIO_MODER(PORT_A) & ~(0xFu << 18)) | (0xAu << 18);
    USART_BRR = (g_pclk2 + baud / 2u) / baud;
    USART_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR_BYTE(USART1_IRQ) = 0x40u; /* below the tick (SysTick: 0, hal_tick_start) */
    NVIC_ISER(USART1_IRQ / 32u) = 1u << (USART1_IRQ % 32u);
    __asm volatile("cpsie i" ::: "memory");
}

void hal_tick_start(uint32_t period_ms)
{
    g_period_us = period_ms * 1000u;
    g_reload = g_sysclk / 1000u * period_ms - 1u; /* 8 399 999 < 2^24 at 168 MHz, 50 ms */
    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu);          /* SysTick: highest priority */
    SYST_RVR = g_reload;
    SYST_CVR = 0;
    SYST_CSR = 0x7u; /* core clock, interrupt, enable */
    stm32_iwdg_start(); /* from now on only the tick keeps the chip out of reset */
}

/* Hardware time [us since start]; at most the next tick while it is pending. */
static uint64_t hw_now_us(void)
{
    uint32_t s = irq_save();
    uint64_t tick = (uint64_t)fw_app_timebase()->ticks, t;
    uint32_t cvr = SYST_CVR;
    if (SCB_ICSR & ICSR_PENDSTSET)
        t = (tick + 1u) * g_period_us;
    else
        t = tick * g_period_us + (uint64_t)(g_reload - cvr) / (g_sysclk / 1000000u);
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

/* Hand the transmitter what it takes now (interrupts masked or in an ISR); TXEIE on
 * while bytes wait, off when the ring is empty (TXE would interrupt forever). */
static void tx_pump(void)
{
    while (g_tx_tail != g_tx_head && (USART_SR & USART_SR_TXE)) {
        USART_DR = g_tx[g_tx_tail];
        g_tx_tail = (uint16_t)((g_tx_tail + 1u) % TX_SIZE);
    }
    if (g_tx_tail != g_tx_head)
        USART_CR1 |= USART_CR1_TXEIE;
    else
        USART_CR1 &= ~USART_CR1_TXEIE;
}

static void rx_drain(void)
{
    uint32_t sr;
    while ((sr = USART_SR) & (USART_SR_RXNE | USART_SR_ORE)) {
        uint8_t b = (uint8_t)USART_DR; /* SR then DR read: clears RXNE and ORE */
        uint8_t next = (uint8_t)(g_rx_head + 1u);
        if (sr & USART_SR_ORE)
            g_rx_overrun++;
        if (!(sr & USART_SR_RXNE))
            continue;
        if (next != g_rx_tail) {
            g_rx[g_rx_head] = b;
            g_rx_head = next;
        } else {
            g_rx_overrun++;
        }
    }
}

void USART1_IRQHandler(void)
{
    rx_drain();
    tx_pump();
    g_event = 1;
}

void SysTick_Handler(void)
{
#ifdef STM32_SIM_ROBOT
    sim_robot_advance(&g_sim, ((uint64_t)fw_app_timebase()->ticks + 1u) * g_period_us);
    sim_robot_latch(&g_sim);
#endif
    fw_tick_isr();
    stm32_iwdg_refresh(); /* the tick ran: a stuck tick or a fault resets the chip */
    g_event = 1;
}

int hal_uart_getc(uint8_t *byte)
{
    if (g_rx_tail == g_rx_head) {
        uint32_t s = irq_save();
        rx_drain(); /* a byte whose interrupt has not run yet (as boards/mps2) */
        irq_restore(s);
        if (g_rx_tail == g_rx_head)
            return 0;
    }
    *byte = g_rx[g_rx_tail];
    g_rx_tail = (uint8_t)(g_rx_tail + 1u);
    return 1;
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

#ifdef STM32_SIM_ROBOT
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
#else
void hal_pwm_set(unsigned ch, uint16_t duty) { stm32_pwm_set(ch, duty); }
void hal_dir_set(unsigned ch, unsigned reverse) { stm32_dir_set(ch, reverse); }
uint16_t hal_encoder_count(unsigned ch) { return stm32_enc_count(ch); }

int hal_battery_mV(uint16_t *mV)
{
    static uint16_t last;
    uint16_t v;
    if (stm32_battery_mV(&v))
        last = v;
    *mV = last;
    return last != 0u;
}

int hal_pose(float pose[3], float twist[3])
{
    (void)pose;
    (void)twist;
    return 0;
}
#endif

#ifndef STM32_SIM_ROBOT /* QEMU has no RNG: boards/weak_entropy.c there */
/* The session nonce from the RNG (RM0090 sec. 24.3): 32-bit words, each after
 * DRDY; the first word after RNGEN only seeds the continuous test (each word must
 * differ from the one before, sec. 24.3.1); a seed or clock error restarts it.  No
 * number in time (a dead RNG, or QEMU, which has none): the board stops here, motors
 * off, and the IWDG is not started, so a debugger finds it waiting (fail closed: a
 * predictable nonce would let old frames replay, docs/protocol.md sec. 8). */
static uint32_t rng_word(void)
{
    for (;;) {
        uint32_t sr;
        if (wait_set(&RNG_SR, RNG_SR_DRDY, RNG_SR_DRDY)) {
            sr = RNG_SR;
            if (!(sr & (RNG_SR_SECS | RNG_SR_CECS)))
                return RNG_DR;
        }
        RNG_CR = 0u; /* an error or no number: restart it */
        RNG_CR = RNG_CR_RNGEN;
    }
}

void hal_random(uint8_t *buf, size_t n)
{
    uint32_t prev, w = 0;
    size_t k = 0;
    RCC_AHB2ENR |= RCC_AHB2ENR_RNGEN; /* 48 MHz from the PLL (clock_init) */
    RNG_CR = RNG_CR_RNGEN;
    prev = rng_word();
    while (k < n) {
        w = rng_word();
        if (w == prev)
            continue; /* the continuous test failed: not used */
        prev = w;
        buf[k++] = (uint8_t)w;
        if (k < n)
            buf[k++] = (uint8_t)(w >> 8);
        if (k < n)
            buf[k++] = (uint8_t)(w >> 16);
        if (k < n)
            buf[k++] = (uint8_t)(w >> 24);
    }
    prev = w = 0;
    RNG_CR = 0u;
}
#endif

int main(void)
{
    fw_config cfg;
    fw_config_default(&cfg);
    cfg.supply_mV = SUPPLY_MV;
    cfg.pwm_top = STM32_PWM_TOP;
    cfg.battery_comp = 1;
#ifdef STM32_SIM_ROBOT
    cfg.emulated = 1;
#endif
    fw_app_init(&cfg);
    for (;;) {
        fw_app_poll();
        hal_idle();
    }
}
