/* stm32f405.ld - memory of the STM32F405xG/407xG (RM0090 sec. 2.3, 3.3): 1 MB flash at
 * 0x08000000 (aliased at 0 when booting from it), 128 KB SRAM1+SRAM2 at 0x20000000
 * for data, 64 KB core-coupled RAM at 0x10000000 for the stack (CPU only, no DMA). */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
  CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

REGION_ALIAS("STACK_RAM", CCM);
INCLUDE stm32f405_sections.ld
