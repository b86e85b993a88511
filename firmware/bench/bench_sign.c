/*
 * bench_sign.c - the cost of signing (docs/protocol.md sec. 8) on the
 * emulated Cortex-M boards: `make firmware-bench` runs it under QEMU with
 * -icount shift=0 (one instruction per ns of virtual time) and
 * firmware/tools/bench_sign.py turns the counts into instructions per operation.
 *
 * SysTick counts the 25 MHz core clock of virtual time, so one count is a
 * fixed number of instructions; that number is measured here too, on a loop
 * of a known instruction count (2 per iteration), not assumed.  Results go
 * out on UART0 as lines "name counts iterations"; no printf (digits by hand).
 * Also the freshness check of a driving frame (oml_fresh_sent + oml_fresh_accept per period, sec. 6).
 * The key and frames are arbitrary: the tag values are not checked here
 * (core/tests/test_sha256.c and firmware/tests/test_fw.c do that), only that
 * every verification succeeded.
 */
#include <stdint.h>
#include <string.h>

#include "omnimpc/link.h"

#include "../boards/mps2/mps2_regs.h"

#define N 64u

void SysTick_Handler(void) {}
void UART0RX_Handler(void) {}
void UART0TX_Handler(void) {}

static void put(const char *s)
{
    while (*s) {
        while (UART_STATE & 1u) {
        }
        UART_DATA = (uint8_t)*s++;
    }
}

static void put_u32(uint32_t v)
{
    char b[11];
    int i = 10;
    b[i] = 0;
    do {
        b[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    put(b + i);
}

static void report(const char *name, uint32_t counts, uint32_t iters)
{
    put(name);
    put(" ");
    put_u32(counts);
    put(" ");
    put_u32(iters);
    put("\n");
}

static uint32_t now(void) { return SYST_CVR; } /* counts down */
static uint32_t since(uint32_t t0) { return (t0 - SYST_CVR) & 0x00FFFFFFu; }

static uint8_t g_frames[N][OML_SIGNED_FRAME_SIZE];
static uint8_t g_plain[N][OML_FRAME_SIZE];

int main(void)
{
    static oml_auth pc, robot;
    static oml_decoder dec;
    uint8_t key[OML_KEY_SIZE], nonce[OML_NONCE_SIZE], out[OML_SIGNED_FRAME_SIZE];
    oml_frame f, got;
    oml_command cmd;
    oml_status st;
    uint32_t t0, i, ok;
    int g;
    UART_BAUDDIV = 25000000u / 57600u;
    UART_CTRL = 1u; /* TX */
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0;
    SYST_CSR = 0x5u; /* core clock, no interrupt */
    for (i = 0; i < OML_KEY_SIZE; i++)
        key[i] = (uint8_t)(i * 7u + 1u);
    for (i = 0; i < OML_NONCE_SIZE; i++)
        nonce[i] = (uint8_t)(0xA0u + i);
    put("bench_sign start\n");

    /* calibration: 100 000 iterations of subs + bne = 200 000 instructions */
    t0 = now();
    __asm volatile("mov r0, %0\n1:\n\tsubs r0, r0, #1\n\tbne 1b" ::"r"(100000u) : "r0", "cc");
    report("calib_2e5_insn", since(t0), 1);

    t0 = now();
    (void)oml_auth_init(&pc, key, sizeof key, 0);
    report("key_setup", since(t0), 1);
    (void)oml_auth_init(&robot, key, sizeof key, 1);
    oml_auth_set_nonce(&pc, nonce);
    oml_auth_set_nonce(&robot, nonce);

    /* the robot signs a STATUS (its 20 Hz frame) */
    memset(&st, 0, sizeof st);
    st.t_ms = 50;
    st.flags = OML_ST_ENABLED;
    (void)oml_pack_status(&st, &f);
    f.seq = 1;
    t0 = now();
    for (i = 0; i < N; i++)
        (void)oml_frame_sign(&robot, &f, 1000u + i, out);
    report("sign_status", since(t0), N);
    t0 = now();
    for (i = 0; i < N; i++)
        (void)oml_frame_encode(&f, g_plain[i]);
    report("encode_unsigned", since(t0), N);

    /* the PC's COMMANDs, signed in advance, and the robot's checks */
    memset(&cmd, 0, sizeof cmd);
    cmd.flags = OML_CMD_ENABLE;
    cmd.u_mV[0] = 1500;
    (void)oml_pack_command(&cmd, &f);
    for (i = 0; i < N; i++) {
        f.seq = (uint16_t)i;
        (void)oml_frame_sign(&pc, &f, 5000u + i, g_frames[i]);
        (void)oml_frame_encode(&f, g_plain[i]);
    }
    /* oml_auth_verify alone: the tag check and the timestamp check */
    ok = 0;
    t0 = now();
    for (i = 0; i < N; i++) {
        oml_frame d;
        (void)oml_frame_decode_n(g_frames[i], OML_SIGNED_FRAME_SIZE, &d);
        ok += oml_auth_verify(&robot, &d) == OML_OK;
    }
    report("decode_n_and_verify", since(t0), N);
    report("verified", ok, N);
    /* the robot's receive path: byte by byte through the decoder with the key */
    oml_auth_set_nonce(&robot, nonce); /* forget the timestamps of the loop above */
    oml_decoder_init(&dec);
    oml_decoder_set_auth(&dec, &robot);
    ok = 0;
    t0 = now();
    for (i = 0; i < N; i++) {
        (void)oml_decoder_feed(&dec, g_frames[i], OML_SIGNED_FRAME_SIZE, &got, &g);
        ok += (uint32_t)g;
    }
    report("decoder_signed", since(t0), N);
    report("delivered", ok, N);
    /* the same without a key, 32-byte frames */
    oml_decoder_init(&dec);
    ok = 0;
    t0 = now();
    for (i = 0; i < N; i++) {
        (void)oml_decoder_feed(&dec, g_plain[i], OML_FRAME_SIZE, &got, &g);
        ok += (uint32_t)g;
    }
    report("decoder_unsigned", since(t0), N);
    report("delivered_unsigned", ok, N);
    /* the freshness check of every driving frame (docs/protocol.md sec. 6, issue 23) */
    {
        static oml_freshness fr;
        oml_fresh_init(&fr);
        t0 = now();
        for (i = 0; i < N; i++) { /* a STATUS sent, a command answering it accepted */
            oml_fresh_sent(&fr, 50u * (1000u + i));
            ok += (uint32_t)oml_fresh_accept(&fr, 50u * (1000u + i));
        }
        report("freshness_per_period", since(t0), N);
    }
    put("bench_sign done\n");
    for (;;)
        __asm volatile("wfi");
}
