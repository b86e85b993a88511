/*
 * stm32_periph.h - the STM32F405's motor-side peripherals at register level: TIM1
 * complementary PWM with dead time and the direction GPIOs, three quadrature
 * encoder timers, the battery ADC channel and the independent watchdog.  No clock
 * or interrupt code here, so the same file builds for the host against a register
 * file in RAM (stm32f405_regs.h, STM32_APB_BASE; firmware/tests/test_stm32_regs.c).
 *
 * Pins (README.md "Bring-up", STM32F4DISCOVERY): wheel i's PWM is TIM1 CHi on
 * PE9 / PE11 / PE13 (high side) with CHiN on PE8 / PE10 / PE12 (low side), AF1;
 * its direction pin PE7 / PE14 / PE15; its encoder TIM2 (PA15, PB3; AF1), TIM3
 * (PB4, PB5; AF2), TIM4 (PB6, PB7; AF2); the battery divider on PC1 (ADC1 IN11).
 */
#ifndef OMNIMPC_FW_STM32_PERIPH_H
#define OMNIMPC_FW_STM32_PERIPH_H

#include <stdint.h>

/* TIM1's counter clock: APB2 (84 MHz) x 2 (RM0090 sec. 7.2, "timer clocks") */
#define STM32_TIM1_HZ 168000000u
/* 20 kHz PWM, edge aligned: ARR + 1 = 8400 counts per PWM period */
#define STM32_PWM_TOP 8400u
/* dead time between a leg's high and low side switching [ns] (a MOSFET driver's) */
#define STM32_DEAD_NS 500u
/* battery divider on the ADC pin: V_pin = V_bat * DEN / NUM (100 k / 10 k) */
#define STM32_BATT_DIV_NUM 11u
#define STM32_BATT_DIV_DEN 1u
#define STM32_VREF_MV 3300u
/* IWDG: LSI / 32 (PR = 3), 500 counts: 0.5 s at the nominal 32 kHz LSI and at least
 * 0.34 s at its 47 kHz maximum (datasheet), > the 50 ms tick that refreshes it */
#define STM32_IWDG_PR 3u
#define STM32_IWDG_RLR 499u

/* BDTR.DTG for a dead time of at least dead_ns at a dead-time clock of tdts_hz
 * (RM0090 sec. 17.4.18): the shortest encodable time >= dead_ns, 0xFF if none. */
uint8_t stm32_dtg(uint32_t dead_ns, uint32_t tdts_hz);
void stm32_pwm_init(void);
void stm32_pwm_set(unsigned ch, uint16_t duty);
void stm32_dir_set(unsigned ch, unsigned reverse);
void stm32_enc_init(void);
uint16_t stm32_enc_count(unsigned ch);
void stm32_adc_init(void);
/* The last conversion [mV at the battery] and start the next: 1 when one was done,
 * 0 when none had finished yet (never waits). */
int stm32_battery_mV(uint16_t *mV);
void stm32_iwdg_start(void);
void stm32_iwdg_refresh(void);

#endif
