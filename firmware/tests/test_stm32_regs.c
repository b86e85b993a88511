/*
 * test_stm32_regs.c - the STM32F405's motor-side code (boards/stm32f405/stm32_periph.c)
 * against its registers: the same source built for the host with the peripheral
 * base STM32_APB_BASE redirected to a register file in RAM (stm32f405_regs.h).
 * Every expected value is derived here from RM0090's definitions of the register
 * (section given at each test), not from the code under test:
 *   PWM mode 1 duty (sec. 17.3.10: OCxREF high while CNT < CCRx, so the on-time is
 *   CCRx / (ARR + 1) of the period), the output enables (CCER, sec. 17.4.9), the
 *   dead time (BDTR.DTG, sec. 17.4.18), the direction pins (BSRR, sec. 8.4.7), the
 *   encoder mode (SMCR.SMS = 011, CCMR1.CCxS = 01, sec. 18.3.12 / 18.4), the ADC's
 *   12-bit code (sec. 13.1: V = code VREF / 4095), the IWDG's key sequence (sec.
 *   21.3: 0x5555 opens PR / RLR, 0xCCCC starts, 0xAAAA reloads) and its timeout.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "omnimpc_fw/robot.h"
#include "stm32_periph.h"
#include "stm32f405_regs.h"
#include "testkit.h"

uint32_t stm32_regfile[STM32_APB_SPAN / 4u];
static uint32_t g_keys[16];
static unsigned g_n_keys;

void test_iwdg_key(uint32_t k)
{
    if (g_n_keys < 16u)
        g_keys[g_n_keys++] = k;
    IWDG_KR = k;
}

static uint32_t reg(uint32_t addr) { return stm32_regfile[(addr - 0x40000000u) / 4u]; }
static void reg_set(uint32_t addr, uint32_t v) { stm32_regfile[(addr - 0x40000000u) / 4u] = v; }

/* RM0090 sec. 17.4.18, DTG[7:0]: the dead time it encodes, in tDTS periods */
static uint32_t dtg_periods(uint32_t dtg)
{
    if ((dtg & 0x80u) == 0u)
        return dtg; /* 0xx: DTG x tDTS */
    if ((dtg & 0xC0u) == 0x80u)
        return (64u + (dtg & 0x3Fu)) * 2u; /* 10x: (64 + DTG[5:0]) x 2 tDTS */
    if ((dtg & 0xE0u) == 0xC0u)
        return (32u + (dtg & 0x1Fu)) * 8u; /* 110: (32 + DTG[4:0]) x 8 tDTS */
    return (32u + (dtg & 0x1Fu)) * 16u;    /* 111: (32 + DTG[4:0]) x 16 tDTS */
}

static void test_dead_time(void)
{
    /* every time the DTG field can encode, sorted: the encoder must pick the least
     * one >= the request (never a shorter dead time: shoot-through) */
    const uint32_t hz = 168000000u;
    uint32_t ns;
    for (ns = 0; ns <= 6200u; ns += 7u) {
        uint64_t need = (uint64_t)ns * hz; /* p periods suffice when p x 1e9 >= ns x hz */
        uint32_t best = 0xFFFFFFFFu, d;
        uint8_t got = stm32_dtg(ns, hz);
        for (d = 0; d < 256u; d++) {
            uint32_t p = dtg_periods(d);
            if ((uint64_t)p * 1000000000u >= need && p < best)
                best = p;
        }
        if (best == 0xFFFFFFFFu)
            CHECK(got == 0xFFu);
        else
            CHECK(dtg_periods(got) == best);
    }
    /* 500 ns at 168 MHz: 84 tDTS <= 127, the 0xx range: DTG = 84 */
    CHECK(stm32_dtg(500u, hz) == 84u);
    /* 1 us: 168 tDTS -> 10x range, (64 + 20) x 2 = 168: DTG = 0x80 | 20 */
    CHECK(stm32_dtg(1000u, hz) == (0x80u | 20u));
    /* 2 us: 336 tDTS -> 110 range, (32 + 10) x 8 = 336: DTG = 0xC0 | 10 */
    CHECK(stm32_dtg(2000u, hz) == (0xC0u | 10u));
}

static void test_pwm(void)
{
    fw_config c;
    const uint16_t supplies[3] = {12000u, 11100u, 14800u};
    const int16_t volts[7] = {0, 1000, -1000, 6000, -6000, 3333, -2500};
    unsigned s, v, ch, sh;
    uint32_t tim_hz = 168000000u, arr;
    memset(stm32_regfile, 0, sizeof stm32_regfile);
    stm32_pwm_init();
    arr = reg(TIM1_BASE + 0x2Cu);
    /* 20 kHz edge-aligned at 168 MHz, PSC 0: ARR + 1 = f_TIM / f_PWM (sec. 17.3.10) */
    CHECK(arr + 1u == tim_hz / 20000u);
    CHECK(reg(TIM1_BASE + 0x28u) == 0u);
    CHECK(arr + 1u == STM32_PWM_TOP); /* duty pwm_top = always on (hal.h) */
    /* OC1M, OC2M (CCMR1 bits 6:4, 14:12), OC3M (CCMR2 6:4) = 110, PWM mode 1 */
    CHECK(((reg(TIM1_BASE + 0x18u) >> 4) & 7u) == 6u);
    CHECK(((reg(TIM1_BASE + 0x18u) >> 12) & 7u) == 6u);
    CHECK(((reg(TIM1_BASE + 0x1Cu) >> 4) & 7u) == 6u);
    /* CC1E CC1NE CC2E CC2NE CC3E CC3NE = bits 0 2 4 6 8 10, polarities 1 3 5 ... clear */
    CHECK((reg(TIM1_BASE + 0x20u) & 0xFFFu) == ((1u << 0) | (1u << 2) | (1u << 4) | (1u << 6)
                                                 | (1u << 8) | (1u << 10)));
    /* BDTR: MOE (bit 15) on; DTG >= 500 ns of tDTS = 1 / 168 MHz (CR1.CKD = 0, bits 9:8) */
    CHECK((reg(TIM1_BASE + 0x44u) >> 15) & 1u);
    CHECK(((reg(TIM1_BASE + 0x00u) >> 8) & 3u) == 0u);
    CHECK(dtg_periods(reg(TIM1_BASE + 0x44u) & 0xFFu) * 1e9 / tim_hz >= STM32_DEAD_NS);
    CHECK(reg(TIM1_BASE + 0x00u) & 1u); /* CEN */
    /* PE8..PE13 alternate function 1 (TIM1, datasheet Table 9), MODER = 10 */
    for (sh = 8u; sh <= 13u; sh++) {
        CHECK(((reg(GPIO_BASE(4) + 0x00u) >> (2u * sh)) & 3u) == 2u);
        CHECK(((reg(GPIO_BASE(4) + 0x24u) >> (4u * (sh - 8u))) & 0xFu) == 1u);
    }
    /* the voltages: CCRx / (ARR + 1) = |u| / supply, rounded; direction pin high for u < 0 */
    fw_config_default(&c);
    c.pwm_top = STM32_PWM_TOP;
    c.battery_comp = 1;
    for (s = 0; s < 3u; s++)
        for (v = 0; v < 7u; v++)
            for (ch = 0; ch < 3u; ch++) {
                const unsigned dir_pin[3] = {7u, 14u, 15u};
                fw_hbridge_out o = fw_hbridge_map(volts[v], &c, supplies[s]);
                double duty = fabs((double)volts[v]) / supplies[s] * (arr + 1u);
                uint32_t ccr, bsrr;
                stm32_pwm_set(ch, o.duty);
                stm32_dir_set(ch, o.reverse);
                ccr = reg(TIM1_BASE + 0x34u + 4u * ch);
                bsrr = reg(GPIO_BASE(4) + 0x18u);
                /* rounding to the nearest count: at most half a count off */
                CHECK(fabs((double)ccr - duty) <= 0.5);
                CHECK(ccr <= arr + 1u);
                /* BSRR: BSn (bit n) drives the pin high, BRn (bit n + 16) low; one only */
                if (volts[v] < 0)
                    CHECK(bsrr == (1u << dir_pin[ch]));
                else
                    CHECK(bsrr == (1u << (dir_pin[ch] + 16u)));
            }
    stm32_pwm_set(0, 65535u); /* above the top: clamped to always on */
    CHECK(reg(TIM1_BASE + 0x34u) == arr + 1u);
}

static void test_encoders(void)
{
    const uint32_t tims[3] = {TIM2_BASE, TIM3_BASE, TIM4_BASE};
    unsigned ch, k;
    memset(stm32_regfile, 0, sizeof stm32_regfile);
    stm32_enc_init();
    for (ch = 0; ch < 3u; ch++) {
        uint32_t t = tims[ch];
        fw_encoder e;
        int64_t truth = 0; /* the wheel's true count since start */
        int32_t step;
        CHECK((reg(t + 0x08u) & 7u) == 3u);           /* SMS = 011: encoder mode 3 (x4) */
        CHECK((reg(t + 0x18u) & 3u) == 1u);           /* CC1S = 01: IC1 on TI1 */
        CHECK(((reg(t + 0x18u) >> 8) & 3u) == 1u);    /* CC2S = 01: IC2 on TI2 */
        CHECK(reg(t + 0x2Cu) == 0xFFFFu);             /* counts mod 2^16 */
        CHECK(reg(t + 0x00u) & 1u);                   /* CEN */
        /* start next to the top, run forward across the wrap, then back across it
         * twice: the counter is CNT = truth mod 2^16 (sec. 18.3.12) */
        reg_set(t + 0x24u, 65500u);
        truth = 65500;
        fw_enc_init(&e, stm32_enc_count(ch));
        for (k = 0; k < 400u; k++) {
            step = k < 100u ? 1234 : (k < 300u ? -2345 : 32767);
            truth += step;
            reg_set(t + 0x24u, (uint32_t)(((truth % 65536) + 65536) % 65536));
            (void)fw_enc_update(&e, stm32_enc_count(ch));
            CHECK((int64_t)e.count == truth - 65500); /* counts since the start */
        }
    }
    /* encoder pins: PA15 AF1, PB3 AF1, PB4..PB7 AF2 */
    CHECK(((reg(GPIO_BASE(0) + 0x24u) >> 28) & 0xFu) == 1u);
    CHECK(((reg(GPIO_BASE(1) + 0x20u) >> 12) & 0xFu) == 1u);
    for (k = 4u; k <= 7u; k++)
        CHECK(((reg(GPIO_BASE(1) + 0x20u) >> (4u * k)) & 0xFu) == 2u);
}

static void test_adc(void)
{
    const uint32_t codes[5] = {0u, 1u, 1365u, 2048u, 4095u};
    unsigned i;
    uint16_t mV = 0;
    memset(stm32_regfile, 0, sizeof stm32_regfile);
    stm32_adc_init();
    CHECK((reg(ADC1_BASE + 0x34u) & 0x1Fu) == 11u);      /* SQ1 = IN11 (PC1) */
    CHECK(((reg(ADC1_BASE + 0x2Cu) >> 20) & 0xFu) == 0u); /* L = 0: one conversion */
    CHECK(((reg(ADC1_BASE + 0x0Cu) >> 3) & 7u) == 7u);    /* SMP11 = 480 cycles */
    CHECK(((reg(GPIO_BASE(2) + 0x00u) >> 2) & 3u) == 3u); /* PC1 analog */
    CHECK(!stm32_battery_mV(&mV)); /* no EOC yet: nothing */
    for (i = 0; i < 5u; i++) {
        /* V_bat = code / 4095 x 3.3 V x 11 (the 100 k / 10 k divider) */
        double want = codes[i] / 4095.0 * 3300.0 * 11.0;
        reg_set(ADC1_BASE + 0x4Cu, codes[i]);
        reg_set(ADC1_BASE + 0x00u, 1u << 1); /* EOC */
        CHECK(stm32_battery_mV(&mV));
        CHECK(fabs(mV - want) <= 0.5); /* rounded to the nearest mV */
        CHECK((reg(ADC1_BASE + 0x08u) >> 30) & 1u); /* SWSTART: the next conversion */
    }
}

static void test_iwdg(void)
{
    double t_min, t_nom;
    memset(stm32_regfile, 0, sizeof stm32_regfile);
    g_n_keys = 0;
    stm32_iwdg_start();
    /* 0x5555 before PR and RLR are written (they are write-protected otherwise),
     * then 0xCCCC to start it, then a reload */
    CHECK(g_n_keys == 3u);
    CHECK(g_keys[0] == 0x5555u);
    CHECK(g_keys[1] == 0xCCCCu);
    CHECK(g_keys[2] == 0xAAAAu);
    /* timeout = 4 x 2^PR x (RLR + 1) / f_LSI (sec. 21.3.3, Table 107) */
    t_nom = 4.0 * (double)(1u << reg(IWDG_BASE + 0x04u)) * (reg(IWDG_BASE + 0x08u) + 1u) / 32000.0;
    t_min = t_nom * 32000.0 / 47000.0; /* the LSI's fastest (datasheet: 17..47 kHz) */
    CHECK(reg(IWDG_BASE + 0x04u) <= 6u && reg(IWDG_BASE + 0x08u) <= 0xFFFu);
    CHECK(t_min > 3.0 * 0.050); /* longer than three 50 ms ticks missed */
    CHECK(fabs(t_nom - 0.5) < 1e-12); /* 0.5 s nominal: 16000 / 32000 is exact */
    stm32_iwdg_refresh();
    stm32_iwdg_refresh();
    CHECK(g_n_keys == 5u && g_keys[3] == 0xAAAAu && g_keys[4] == 0xAAAAu);
}

int main(void)
{
    test_dead_time();
    test_pwm();
    test_encoders();
    test_adc();
    test_iwdg();
    printf("test_stm32_regs: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
