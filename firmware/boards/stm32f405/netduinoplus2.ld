/* netduinoplus2.ld - the STM32F405 memory as QEMU 7.2's netduinoplus2 models it: flash
 * and SRAM as stm32f405.ld, but no core-coupled RAM, so the stack goes to SRAM. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

REGION_ALIAS("STACK_RAM", RAM);
INCLUDE stm32f405_sections.ld
