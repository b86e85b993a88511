/*
 * stm32_periph.c - stm32_periph.h: TIM1 PWM, direction GPIOs, encoder timers, the
 * battery ADC and the IWDG, register by register (stm32f405_regs.h).
 */
#include "stm32_periph.h"

#include "stm32f405_regs.h"

/* The IWDG's key register, one write per call: the register tests log them. */
#ifndef STM32_IWDG_KEY
#define STM32_IWDG_KEY(k) (IWDG_KR = (k))
#endif

static const uint8_t k_dir_pin[3] = {7u, 14u, 15u}; /* PE7, PE14, PE15 */
static const uint32_t k_enc_tim[3] = {TIM2_BASE, TIM3_BASE, TIM4_BASE};

/* pin's 2-bit field of MODER/OSPEEDR/PUPDR set to v; its 4-bit AFR field to af */
static void pin_mode(unsigned port, unsigned pin, uint32_t mode, uint32_t af)
{
    uint32_t sh2 = 2u * pin, sh4 = 4u * (pin & 7u);
    GPIO_AFR(port, pin) = (GPIO_AFR(port, pin) & ~(0xFu << sh4)) | (af << sh4);
    GPIO_OSPEEDR(port) = (GPIO_OSPEEDR(port) & ~(3u << sh2)) | (2u << sh2); /* fast */
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << sh2)) | (mode << sh2);
}

uint8_t stm32_dtg(uint32_t dead_ns, uint32_t tdts_hz)
{
    /* dead time in tDTS periods, rounded up: never shorter than asked */
    uint64_t t = ((uint64_t)dead_ns * tdts_hz + 999999999u) / 1000000000u;
    if (t <= 127u)
        return (uint8_t)t; /* 0xx: DTG x tDTS */
    if (t <= 2u * 127u)
        return (uint8_t)(0x80u | ((t + 1u) / 2u - 64u)); /* 10x: (64 + DTG[5:0]) 2 tDTS */
    if (t <= 8u * 63u)
        return (uint8_t)(0xC0u | ((t + 7u) / 8u - 32u)); /* 110: (32 + DTG[4:0]) 8 tDTS */
    if (t <= 16u * 63u)
        return (uint8_t)(0xE0u | ((t + 15u) / 16u - 32u)); /* 111: (32 + DTG[4:0]) 16 tDTS */
    return 0xFFu;
}

void stm32_pwm_init(void)
{
    unsigned i;
    RCC_AHB1ENR |= (1u << PORT_E);
    RCC_APB2ENR |= RCC_APB2ENR_TIM1;
    TIM_CR1(TIM1_BASE) = TIM_CR1_ARPE; /* edge aligned, up, CKD = 0: tDTS = 1 / 168 MHz */
    TIM_PSC(TIM1_BASE) = 0u;
    TIM_ARR(TIM1_BASE) = STM32_PWM_TOP - 1u;
    for (i = 0; i < 3u; i++)
        TIM_CCR(TIM1_BASE, i) = 0u;
    /* PWM mode 1 with preload on CH1..CH3 (CCMR1: CH1 bits 6:3, CH2 14:11; CCMR2: CH3) */
    TIM_CCMR1(TIM1_BASE) = ((TIM_OCM_PWM1 << 4) | TIM_CCMR_OCPE)
                           | (((TIM_OCM_PWM1 << 4) | TIM_CCMR_OCPE) << 8);
    TIM_CCMR2(TIM1_BASE) = (TIM_OCM_PWM1 << 4) | TIM_CCMR_OCPE;
    /* CCxE and CCxNE for x = 1..3, both active high (CCER bits 4(x-1) and 4(x-1) + 2) */
    TIM_CCER(TIM1_BASE) = 0x555u;
    TIM_BDTR(TIM1_BASE) = TIM_BDTR_MOE | TIM_BDTR_OSSR | TIM_BDTR_OSSI
                          | stm32_dtg(STM32_DEAD_NS, STM32_TIM1_HZ);
    TIM_EGR(TIM1_BASE) = TIM_EGR_UG; /* load ARR, CCRx, PSC from their preloads */
    TIM_CR1(TIM1_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;
    for (i = 0; i < 3u; i++) {
        GPIO_BSRR(PORT_E) = 1u << (k_dir_pin[i] + 16u); /* forward before it is an output */
        pin_mode(PORT_E, k_dir_pin[i], GPIO_MODE_OUT, 0u);
        pin_mode(PORT_E, 9u + 2u * i, GPIO_MODE_AF, 1u);  /* CHi: PE9, PE11, PE13 */
        pin_mode(PORT_E, 8u + 2u * i, GPIO_MODE_AF, 1u);  /* CHiN: PE8, PE10, PE12 */
    }
}

void stm32_pwm_set(unsigned ch, uint16_t duty)
{
    if (ch < 3u)
        TIM_CCR(TIM1_BASE, ch) = duty <= STM32_PWM_TOP ? duty : STM32_PWM_TOP;
}

void stm32_dir_set(unsigned ch, unsigned reverse)
{
    /* BSRR: bit n sets pin n, bit n + 16 resets it, atomically (sec. 8.4.7) */
    if (ch < 3u)
        GPIO_BSRR(PORT_E) = 1u << (k_dir_pin[ch] + (reverse ? 0u : 16u));
}

void stm32_enc_init(void)
{
    unsigned i;
    RCC_AHB1ENR |= (1u << PORT_A) | (1u << PORT_B);
    RCC_APB1ENR |= RCC_APB1ENR_TIM2 | RCC_APB1ENR_TIM3 | RCC_APB1ENR_TIM4;
    pin_mode(PORT_A, 15u, GPIO_MODE_AF, 1u); /* TIM2 CH1 */
    pin_mode(PORT_B, 3u, GPIO_MODE_AF, 1u);  /* TIM2 CH2 */
    for (i = 4u; i <= 7u; i++)
        pin_mode(PORT_B, i, GPIO_MODE_AF, 2u); /* TIM3 CH1, CH2; TIM4 CH1, CH2 */
    for (i = 0; i < 3u; i++) {
        uint32_t t = k_enc_tim[i];
        TIM_CR1(t) = 0u;
        /* CC1S = CC2S = 01 (TI1, TI2), filter 0011 (8 samples at f_CK_INT) */
        TIM_CCMR1(t) = 0x1u | (0x3u << 4) | (0x1u << 8) | (0x3u << 12);
        TIM_CCER(t) = 0u; /* both rising = non-inverted */
        TIM_SMCR(t) = TIM_SMCR_SMS_ENC3;
        TIM_ARR(t) = 0xFFFFu; /* 16 bits, also on the 32-bit TIM2 */
        TIM_CNT(t) = 0u;
        TIM_CR1(t) = TIM_CR1_CEN;
    }
}

uint16_t stm32_enc_count(unsigned ch) { return ch < 3u ? (uint16_t)TIM_CNT(k_enc_tim[ch]) : 0u; }

void stm32_adc_init(void)
{
    RCC_AHB1ENR |= (1u << PORT_C);
    RCC_APB2ENR |= RCC_APB2ENR_ADC1;
    pin_mode(PORT_C, 1u, GPIO_MODE_ANALOG, 0u);
    ADC_CCR = ADC_CCR_ADCPRE_DIV4;  /* 84 MHz / 4 = 21 MHz <= 36 MHz (datasheet) */
    ADC_SMPR1 = 0x7u << 3;          /* channel 11: 480 cycles (a high-impedance divider) */
    ADC_SQR1 = 0u;                  /* one conversion */
    ADC_SQR3 = 11u;                 /* SQ1 = channel 11 */
    ADC_CR2 = ADC_CR2_ADON;
    ADC_CR2 = ADC_CR2_ADON | ADC_CR2_SWSTART;
}

int stm32_battery_mV(uint16_t *mV)
{
    uint32_t code, v;
    if (!(ADC_SR & ADC_SR_EOC))
        return 0;
    code = ADC_DR & 0xFFFu; /* reading DR clears EOC */
    v = (code * STM32_VREF_MV * STM32_BATT_DIV_NUM + 4095u * STM32_BATT_DIV_DEN / 2u)
        / (4095u * STM32_BATT_DIV_DEN);
    *mV = (uint16_t)(v > 0xFFFFu ? 0xFFFFu : v);
    ADC_CR2 = ADC_CR2_ADON | ADC_CR2_SWSTART;
    return 1;
}

void stm32_iwdg_start(void)
{
    STM32_IWDG_KEY(IWDG_KEY_ACCESS); /* PR and RLR writable */
    IWDG_PR = STM32_IWDG_PR;
    IWDG_RLR = STM32_IWDG_RLR;
    while (IWDG_SR & 0x3u) { /* PVU, RVU: the values reach the LSI domain */
    }
    STM32_IWDG_KEY(IWDG_KEY_START); /* starts the LSI and the counter; no stop */
    STM32_IWDG_KEY(IWDG_KEY_REFRESH);
}

void stm32_iwdg_refresh(void) { STM32_IWDG_KEY(IWDG_KEY_REFRESH); }
