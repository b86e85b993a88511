/*
 * app.c - the firmware's one robot and time base, and its main loop (robot.h).
 */
#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"

static fw_robot g_robot;
static fw_timebase g_tb;

void fw_tick_isr(void)
{
    fw_timebase_isr(&g_tb);
    fw_robot_watchdog_isr(&g_robot, g_tb.ticks); /* whatever the main loop is doing */
}

fw_robot *fw_app_robot(void) { return &g_robot; }
fw_timebase *fw_app_timebase(void) { return &g_tb; }

void fw_app_init(const fw_config *c)
{
    uint16_t raw[3];
    unsigned i;
    hal_init(c->baud);
    fw_timebase_init(&g_tb);
    for (i = 0; i < 3; i++)
        raw[i] = hal_encoder_count(i);
    fw_robot_init(&g_robot, c, raw);
    fw_robot_tick(&g_robot, 0, raw); /* STATUS at t = 0 */
    hal_tick_start(c->period_ms);
}

void fw_app_poll(void)
{
    uint8_t byte;
    uint16_t raw[3];
    while (hal_uart_getc(&byte))
        fw_robot_rx_byte(&g_robot, byte);
    if (fw_timebase_take(&g_tb, raw))
        fw_robot_tick(&g_robot, g_tb.handled, raw);
}
