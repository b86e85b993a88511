/*
 * bench_main.c - per-step instruction counts of an exported controller on
 * QEMU's mps2 boards (make footprint, firmware/tools/footprint.py).
 *
 * QEMU runs with -icount: the virtual clock advances a fixed time per
 * instruction, so SysTick (free running on the core clock, no interrupt)
 * counts ticks in proportion to instructions.  The ratio is measured here as
 * the difference between blocks of 2 000 and 1 000 NOPs, the cost of the two
 * SysTick reads on an empty interval;
 * per step: (ticks - empty) / (ticks per instruction).  Each step's status,
 * ticks and u (IEEE-754 bits, hex) go out on UART0; semihosting ends QEMU.
 * With -DFOOTPRINT_MINIMAL: one setup and one step only, for the sizes.
 */
#include <stdint.h>
#include <string.h>

#include "omnimpc_robot.h"

#include "../boards/mps2/mps2_regs.h"

void SysTick_Handler(void);
void UART0RX_Handler(void);
void UART0TX_Handler(void);
void SysTick_Handler(void) {}
void UART0RX_Handler(void) {}
void UART0TX_Handler(void) {}

#ifdef FOOTPRINT_MINIMAL
volatile double g_in[3 + OMNIMPC_ROBOT_XBAR_LEN];
volatile double g_out[3];

int main(void)
{
    double x[3], xbar[OMNIMPC_ROBOT_XBAR_LEN], u[3];
    int i;
    if (omnimpc_robot_setup() != 0) return 1;
    for (i = 0; i < 3; ++i) x[i] = g_in[i];
    for (i = 0; i < OMNIMPC_ROBOT_XBAR_LEN; ++i) xbar[i] = g_in[3 + i];
    (void)omnimpc_robot_step(x, xbar, u);
    for (i = 0; i < 3; ++i) g_out[i] = u[i];
    return 0;
}
#else
extern const long bench_n;
extern const double bench_x[][3];
extern const double bench_xbar[][OMNIMPC_ROBOT_XBAR_LEN];

static void put(const char *s, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; ++i) {
        while (UART_STATE & 1u) { /* TX full */
        }
        UART_DATA = (uint32_t)(unsigned char)s[i];
    }
}

static void put_dec(uint32_t v)
{
    char b[12];
    int i = 11;
    b[i] = ' ';
    do {
        b[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v && i > 0);
    put(b + i, (unsigned)(12 - i));
}

static void put_hex64(double d)
{
    uint64_t v;
    char b[17];
    int i;
    memcpy(&v, &d, sizeof v);
    for (i = 15; i >= 0; --i) {
        b[i] = "0123456789abcdef"[v & 15u];
        v >>= 4;
    }
    b[16] = ' ';
    put(b, 17);
}

static void semihost_exit(void)
{
    register uint32_t r0 __asm("r0") = 0x18u;    /* SYS_EXIT */
    register uint32_t r1 __asm("r1") = 0x20026u; /* ADP_Stopped_ApplicationExit */
    __asm volatile("bkpt 0xab" : : "r"(r0), "r"(r1) : "memory");
}

#define NOP10 "nop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\tnop\n\t"
#define NOP100 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10

int main(void)
{
    uint32_t t0, t1, empty, nops1, nops2;
    double u[3];
    long k;
    int err;
    UART_BAUDDIV = 16u;
    UART_CTRL = 1u; /* TX enable */
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 0x5u; /* core clock, no interrupt, enable */
    t0 = SYST_CVR;
    t1 = SYST_CVR;
    empty = (t0 - t1) & 0xFFFFFFu;
    t0 = SYST_CVR;
    __asm volatile(NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100);
    t1 = SYST_CVR;
    nops1 = (t0 - t1) & 0xFFFFFFu;
    t0 = SYST_CVR;
    __asm volatile(NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100
                   NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100);
    t1 = SYST_CVR;
    nops2 = (t0 - t1) & 0xFFFFFFu;
    put("calib ", 6);
    put_dec(empty);
    put_dec(nops1);
    put_dec(nops2);
    put("\n", 1);
    err = omnimpc_robot_setup();
    put("setup ", 6);
    put_dec((uint32_t)err);
    put("\n", 1);
    for (k = 0; err == 0 && k < bench_n; ++k) {
        int status;
        t0 = SYST_CVR;
        status = omnimpc_robot_step(bench_x[k], bench_xbar[k], u);
        t1 = SYST_CVR;
        put_dec((uint32_t)status);
        put_dec((t0 - t1) & 0xFFFFFFu);
        put_hex64(u[0]);
        put_hex64(u[1]);
        put_hex64(u[2]);
        put("\n", 1);
    }
    put("end\n", 4);
    semihost_exit();
    return 0;
}
#endif
