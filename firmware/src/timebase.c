/*
 * timebase.c - the 50 ms time base (robot.h): the tick interrupt counts and
 * latches the encoder counters at the tick, so the counts of a STATUS are
 * those of the sampling instant however late the main loop gets to it.
 */
#include "omnimpc_fw/hal.h"
#include "omnimpc_fw/robot.h"

void fw_timebase_init(fw_timebase *tb)
{
    unsigned i;
    tb->ticks = 0;
    tb->handled = 0;
    tb->overruns = 0;
    for (i = 0; i < 3; i++)
        tb->raw[i] = 0;
}

void fw_timebase_isr(fw_timebase *tb)
{
    unsigned i;
    for (i = 0; i < 3; i++)
        tb->raw[i] = hal_encoder_count(i);
    tb->ticks = tb->ticks + 1u; /* after the latch: the main loop checks it around its copy */
}

int fw_timebase_take(fw_timebase *tb, uint16_t raw[3])
{
    uint32_t t;
    unsigned i;
    do { /* a tick during the copy changes ticks: copy again */
        t = tb->ticks;
        for (i = 0; i < 3; i++)
            raw[i] = tb->raw[i];
    } while (t != tb->ticks);
    if (t == tb->handled)
        return 0;
    tb->overruns += t - tb->handled - 1u;
    tb->handled = t;
    return 1;
}
