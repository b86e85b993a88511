/*
 * armv7m_regs.h - the Cortex-M core registers the boards' images use: SysTick, the
 * NVIC and the SCB (ARMv7-M Architecture Reference Manual B3.2-B3.4).  One
 * definition for every board (boards/mps2/mps2_regs.h, boards/stm32f405/).
 */
#ifndef OMNIMPC_FW_ARMV7M_REGS_H
#define OMNIMPC_FW_ARMV7M_REGS_H

#include <stdint.h>

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SCB_ICSR (*(volatile uint32_t *)0xE000ED04u)
#define SCB_SHPR3 (*(volatile uint32_t *)0xE000ED20u)
#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)
#define NVIC_ISER(n) (*(volatile uint32_t *)(0xE000E100u + 4u * (n)))
#define NVIC_IPR0 (*(volatile uint32_t *)0xE000E400u)
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))
#define ICSR_PENDSTSET (1u << 26)

#endif
