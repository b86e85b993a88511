/*
 * stm32f405_regs.h - the STM32F405/407 registers this board uses, written once, each
 * block with its section of the reference manual RM0090 (rev. 19).  The core's
 * (SysTick, NVIC, SCB) are in ../armv7m_regs.h.
 *
 * STM32_APB_BASE is where the peripherals of the APB1/APB2/AHB1 buses start
 * (0x40000000, RM0090 sec. 2.3 "Memory map").  The register tests
 * (firmware/tests/test_stm32_regs.c) build the same code with it redirected to a
 * register file in RAM: every block below the RNG is addressed from it.
 */
#ifndef OMNIMPC_FW_STM32F405_REGS_H
#define OMNIMPC_FW_STM32F405_REGS_H

#include <stdint.h>

#ifndef STM32_APB_BASE
#define STM32_APB_BASE 0x40000000u
#endif
/* a register at offset off of the block at address base (an RM0090 sec. 2.3 address) */
#define STM32_REG(base, off) \
    (*(volatile uint32_t *)(STM32_APB_BASE + ((base) - 0x40000000u) + (off)))
/* the span STM32_APB_BASE must cover: up to the end of FLASH_ACR's block */
#define STM32_APB_SPAN 0x24000u

/* ---- block addresses, RM0090 sec. 2.3, Table 1 ---------------------------------- */
#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define IWDG_BASE 0x40003000u
#define PWR_BASE 0x40007000u
#define TIM1_BASE 0x40010000u
#define USART1_BASE 0x40011000u
#define ADC1_BASE 0x40012000u
#define ADC_COMMON_BASE 0x40012300u
#define GPIO_BASE(port) (0x40020000u + 0x400u * (port)) /* port 0 = A ... 4 = E */
#define RCC_BASE 0x40023800u
#define FLASH_IF_BASE 0x40023C00u
#define RNG_ADDR 0x50060800u /* AHB2: not in the register file (hal_stm32f405.c only) */

/* ---- RCC, sec. 7.3 -------------------------------------------------------------- */
#define RCC_CR STM32_REG(RCC_BASE, 0x00u)
#define RCC_PLLCFGR STM32_REG(RCC_BASE, 0x04u)
#define RCC_CFGR STM32_REG(RCC_BASE, 0x08u)
#define RCC_AHB1ENR STM32_REG(RCC_BASE, 0x30u)
#define RCC_AHB2ENR STM32_REG(RCC_BASE, 0x34u)
#define RCC_APB1ENR STM32_REG(RCC_BASE, 0x40u)
#define RCC_APB2ENR STM32_REG(RCC_BASE, 0x44u)
#define RCC_CSR STM32_REG(RCC_BASE, 0x74u)
#define RCC_CR_HSION (1u << 0)
#define RCC_CR_HSIRDY (1u << 1)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_PLLCFGR_SRC_HSE (1u << 22)
#define RCC_CFGR_SW_PLL 0x2u
#define RCC_CFGR_SWS_MASK (0x3u << 2)
#define RCC_CFGR_SWS_PLL (0x2u << 2)
#define RCC_CFGR_PPRE1_DIV4 (0x5u << 10)
#define RCC_CFGR_PPRE2_DIV2 (0x4u << 13)
#define RCC_CSR_LSION (1u << 0)
#define RCC_CSR_IWDGRSTF (1u << 29)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_AHB2ENR_RNGEN (1u << 6)
#define RCC_APB1ENR_TIM2 (1u << 0)
#define RCC_APB1ENR_TIM3 (1u << 1)
#define RCC_APB1ENR_TIM4 (1u << 2)
#define RCC_APB1ENR_PWR (1u << 28)
#define RCC_APB2ENR_TIM1 (1u << 0)
#define RCC_APB2ENR_USART1 (1u << 4)
#define RCC_APB2ENR_ADC1 (1u << 8)

/* ---- PWR, sec. 5.4.1; FLASH interface, sec. 3.9.1 --------------------------------- */
#define PWR_CR STM32_REG(PWR_BASE, 0x00u)
#define PWR_CR_VOS (1u << 14) /* scale 1: needed for 168 MHz */
#define FLASH_ACR STM32_REG(FLASH_IF_BASE, 0x00u)
#define FLASH_ACR_5WS_CACHES (5u | (1u << 8) | (1u << 9) | (1u << 10)) /* 5 WS, PRFT, IC, DC */

/* ---- GPIO, sec. 8.4 --------------------------------------------------------------- */
#define GPIO_MODER(p) STM32_REG(GPIO_BASE(p), 0x00u)
#define GPIO_OSPEEDR(p) STM32_REG(GPIO_BASE(p), 0x08u)
#define GPIO_PUPDR(p) STM32_REG(GPIO_BASE(p), 0x0Cu)
#define GPIO_ODR(p) STM32_REG(GPIO_BASE(p), 0x14u)
#define GPIO_BSRR(p) STM32_REG(GPIO_BASE(p), 0x18u)
#define GPIO_AFR(p, pin) STM32_REG(GPIO_BASE(p), 0x20u + 4u * ((pin) >> 3))
#define GPIO_MODE_OUT 1u
#define GPIO_MODE_AF 2u
#define GPIO_MODE_ANALOG 3u
#define PORT_A 0u
#define PORT_B 1u
#define PORT_C 2u
#define PORT_E 4u

/* ---- TIM1 (advanced), sec. 17.4; TIM2..TIM5 (general purpose), sec. 18.4 ------------ */
#define TIM_CR1(t) STM32_REG(t, 0x00u)
#define TIM_SMCR(t) STM32_REG(t, 0x08u)
#define TIM_EGR(t) STM32_REG(t, 0x14u)
#define TIM_CCMR1(t) STM32_REG(t, 0x18u)
#define TIM_CCMR2(t) STM32_REG(t, 0x1Cu)
#define TIM_CCER(t) STM32_REG(t, 0x20u)
#define TIM_CNT(t) STM32_REG(t, 0x24u)
#define TIM_PSC(t) STM32_REG(t, 0x28u)
#define TIM_ARR(t) STM32_REG(t, 0x2Cu)
#define TIM_CCR(t, ch) STM32_REG(t, 0x34u + 4u * (ch)) /* ch 0..3: CCR1..CCR4 */
#define TIM_BDTR(t) STM32_REG(t, 0x44u)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_EGR_UG (1u << 0)
#define TIM_SMCR_SMS_ENC3 0x3u /* encoder mode 3: both inputs, both edges (x4) */
#define TIM_OCM_PWM1 0x6u      /* OCxM = 110: active while CNT < CCRx */
#define TIM_CCMR_OCPE (1u << 3)
#define TIM_BDTR_MOE (1u << 15)
#define TIM_BDTR_OSSR (1u << 11)
#define TIM_BDTR_OSSI (1u << 10)

/* ---- ADC, sec. 13.13 --------------------------------------------------------------- */
#define ADC_SR STM32_REG(ADC1_BASE, 0x00u)
#define ADC_CR2 STM32_REG(ADC1_BASE, 0x08u)
#define ADC_SMPR1 STM32_REG(ADC1_BASE, 0x0Cu)
#define ADC_SQR1 STM32_REG(ADC1_BASE, 0x2Cu)
#define ADC_SQR3 STM32_REG(ADC1_BASE, 0x34u)
#define ADC_DR STM32_REG(ADC1_BASE, 0x4Cu)
#define ADC_CCR STM32_REG(ADC_COMMON_BASE, 0x04u)
#define ADC_SR_EOC (1u << 1)
#define ADC_CR2_ADON (1u << 0)
#define ADC_CR2_SWSTART (1u << 30)
#define ADC_CCR_ADCPRE_DIV4 (1u << 16)

/* ---- IWDG, sec. 21.4 ----------------------------------------------------------------- */
#define IWDG_KR STM32_REG(IWDG_BASE, 0x00u)
#define IWDG_PR STM32_REG(IWDG_BASE, 0x04u)
#define IWDG_RLR STM32_REG(IWDG_BASE, 0x08u)
#define IWDG_SR STM32_REG(IWDG_BASE, 0x0Cu)
#define IWDG_KEY_ACCESS 0x5555u
#define IWDG_KEY_START 0xCCCCu
#define IWDG_KEY_REFRESH 0xAAAAu

/* ---- USART, sec. 30.6 ---------------------------------------------------------------- */
#define USART_SR STM32_REG(USART1_BASE, 0x00u)
#define USART_DR STM32_REG(USART1_BASE, 0x04u)
#define USART_BRR STM32_REG(USART1_BASE, 0x08u)
#define USART_CR1 STM32_REG(USART1_BASE, 0x0Cu)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)
#define USART1_IRQ 37u /* sec. 12.2, Table 61 */

/* ---- RNG, sec. 24.4 ------------------------------------------------------------------- */
#define RNG_CR (*(volatile uint32_t *)(RNG_ADDR + 0x00u))
#define RNG_SR (*(volatile uint32_t *)(RNG_ADDR + 0x04u))
#define RNG_DR (*(volatile uint32_t *)(RNG_ADDR + 0x08u))
#define RNG_CR_RNGEN (1u << 2)
#define RNG_SR_DRDY (1u << 0)
#define RNG_SR_CECS (1u << 1)
#define RNG_SR_SECS (1u << 2)

#endif
