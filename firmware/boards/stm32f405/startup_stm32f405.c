/*
 * startup_stm32f405.c - reset and vector table of the STM32F405/407: copy .data,
 * zero .bss, enable the FPU, main().  Exception numbers: ARMv7-M ARM B1.5.2; the
 * 82 external interrupts: RM0090 sec. 12.2, Table 61 (USART1 = IRQ 37).  The stack
 * is in the core-coupled RAM (stm32f405.ld; in SRAM on QEMU, netduinoplus2.ld), on at reset (RCC_AHB1ENR.CCMDATARAMEN).
 */
#include <stdint.h>

#include "stm32f405_regs.h"

#include "../armv7m_regs.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata)
        *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss; dst++)
        *dst = 0;
    SCB_CPACR |= 0xFu << 20; /* CP10, CP11 full access: the M4F's FPU */
    __asm volatile("dsb\n\tisb" ::: "memory");
    (void)main();
    for (;;)
        __asm volatile("wfi");
}

/* a fault or a stray interrupt: wait here; the IWDG (once started) resets the chip */
void Default_Handler(void)
{
    for (;;) {
    }
}

typedef void (*vector)(void);
#define N_IRQ 82u

__attribute__((section(".isr_vector"), used)) const vector g_vectors[16 + N_IRQ] = {
    [0] = (vector)(uintptr_t)&_estack,
    [1] = Reset_Handler,
    [2] = Default_Handler,  /* NMI */
    [3] = Default_Handler,  /* HardFault */
    [4] = Default_Handler,  /* MemManage */
    [5] = Default_Handler,  /* BusFault */
    [6] = Default_Handler,  /* UsageFault */
    [11] = Default_Handler, /* SVCall */
    [12] = Default_Handler, /* DebugMonitor */
    [14] = Default_Handler, /* PendSV */
    [15] = SysTick_Handler,
    [16 + USART1_IRQ] = USART1_IRQHandler,
};
