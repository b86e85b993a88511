/*
 * mps2_regs.h - the registers of QEMU's mps2-an386 / mps2-an500 boards the firmware,
 * its signing benchmark and the footprint image use: the core's (armv7m_regs.h)
 * and UART0, a CMSDK APB UART (Arm Cortex-M System Design Kit TRM).  One definition for every image of these boards.
 */
#ifndef OMNIMPC_FW_MPS2_REGS_H
#define OMNIMPC_FW_MPS2_REGS_H

#include <stdint.h>

#include "../armv7m_regs.h"

#define UART0 0x40004000u
#define UART_DATA (*(volatile uint32_t *)(UART0 + 0x000u))
#define UART_STATE (*(volatile uint32_t *)(UART0 + 0x004u))
#define UART_CTRL (*(volatile uint32_t *)(UART0 + 0x008u))
#define UART_INTCLEAR (*(volatile uint32_t *)(UART0 + 0x00Cu))
#define UART_BAUDDIV (*(volatile uint32_t *)(UART0 + 0x010u))

#endif
