/*
 * mps2_regs.h - the registers of QEMU's mps2-an386 / mps2-an500 boards the firmware,
 * its signing benchmark and the footprint image use: SysTick and the NVIC
 * (ARMv7-M ARM B3.3, B3.4) and UART0, a CMSDK APB UART (Arm Cortex-M System
 * Design Kit TRM).  One definition for every image of these boards.
 */
#ifndef OMNIMPC_FW_MPS2_REGS_H
#define OMNIMPC_FW_MPS2_REGS_H

#include <stdint.h>

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SCB_ICSR (*(volatile uint32_t *)0xE000ED04u)
#define SCB_SHPR3 (*(volatile uint32_t *)0xE000ED20u)
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)
#define NVIC_IPR0 (*(volatile uint32_t *)0xE000E400u)
#define ICSR_PENDSTSET (1u << 26)

#define UART0 0x40004000u
#define UART_DATA (*(volatile uint32_t *)(UART0 + 0x000u))
#define UART_STATE (*(volatile uint32_t *)(UART0 + 0x004u))
#define UART_CTRL (*(volatile uint32_t *)(UART0 + 0x008u))
#define UART_INTCLEAR (*(volatile uint32_t *)(UART0 + 0x00Cu))
#define UART_BAUDDIV (*(volatile uint32_t *)(UART0 + 0x010u))

#endif
