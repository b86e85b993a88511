/* test_stm32_regs.h - forced into every file of the register test (-include): the
 * register file STM32_APB_BASE points at and the IWDG key logger it calls. */
#ifndef TEST_STM32_REGS_H
#define TEST_STM32_REGS_H
#include <stdint.h>
extern uint32_t stm32_regfile[];
void test_iwdg_key(uint32_t k);
#endif
