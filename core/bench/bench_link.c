/*
 * bench_link.c - cost of the robot link in C: encoding, signing and decoding
 * one frame (docs/protocol.md section 8).  A measurement, not a test: run by
 * `make bench-link`; prints ns per operation (median of repeated batches).
 *
 *   cc -O2 -std=c99 -Icore/include core/bench/bench_link.c core/src/link.c \
 *      core/src/sha256.c -lm -o build/bench_link && ./build/bench_link
 */
#define _POSIX_C_SOURCE 199309L
#include "omnimpc/link.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define BATCH 20000
#define REPEATS 15

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static volatile unsigned sink;

static oml_auth tx, rx;
static oml_frame frame;
static uint8_t wire[OML_SIGNED_FRAME_SIZE];
static uint64_t clock_10us = 1;

static void op_encode(void)
{
    oml_frame_encode(&frame, wire);
    sink += wire[30];
}

static void op_sign(void)
{
    oml_frame_sign(&tx, &frame, ++clock_10us, wire);
    sink += wire[40];
}

static void op_verify(void)
{
    /* verify a decoded frame; the timestamp is bumped so that it stays fresh */
    oml_frame f = frame;
    f.auth = OML_AUTH_UNVERIFIED;
    f.link_id = 0;
    f.timestamp = ++clock_10us;
    memset(f.tag, 0, sizeof f.tag); /* wrong tag: the full check runs, then fails */
    sink += (unsigned)oml_auth_verify(&rx, &f);
}

static void op_decode_signed(void)
{
    oml_decoder d;
    oml_frame out;
    int got = 0;
    oml_decoder_init(&d);
    oml_decoder_set_auth(&d, &rx);
    oml_auth_set_nonce(&rx, tx.nonce); /* forget timestamps: the same frame is fresh again */
    oml_decoder_feed(&d, wire, OML_SIGNED_FRAME_SIZE, &out, &got);
    sink += (unsigned)got;
}

static double best; /* the fastest batch of the last time_op(): the least disturbed */

static double time_op(void (*op)(void))
{
    double t[REPEATS];
    int r, i;
    for (r = 0; r < REPEATS; ++r) {
        double t0 = now_ns();
        for (i = 0; i < BATCH; ++i) op();
        t[r] = (now_ns() - t0) / BATCH;
    }
    qsort(t, REPEATS, sizeof t[0], cmp);
    best = t[0];
    return t[REPEATS / 2];
}

int main(void)
{
    static const uint8_t key[OML_KEY_SIZE] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
                                              17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29,
                                              30, 31, 32};
    static const uint8_t nonce[OML_NONCE_SIZE] = {1, 2, 3, 4, 5, 6, 7, 8};
    oml_status m = {1000u, {1, -2, 3}, {6000, -6000, 0}, 7, 0x01};
    double enc, sign, verify, dec, b_enc, b_sign, b_verify, b_dec;
    oml_auth_init(&tx, key, sizeof key, 0);
    oml_auth_init(&rx, key, sizeof key, 1);
    oml_auth_set_nonce(&tx, nonce);
    oml_auth_set_nonce(&rx, nonce);
    frame.seq = 1;
    oml_pack_status(&m, &frame);
    enc = time_op(op_encode);
    b_enc = best;
    sign = time_op(op_sign);
    b_sign = best;
    verify = time_op(op_verify);
    b_verify = best;
    oml_frame_sign(&tx, &frame, ++clock_10us, wire);
    dec = time_op(op_decode_signed);
    b_dec = best;
    printf("bench_link: STATUS frame, %d batches of %d: median (fastest) batch, ns per frame\n",
           REPEATS, BATCH);
    printf("  encode unsigned (32 B)          %8.1f (%7.1f) ns\n", enc, b_enc);
    printf("  sign (HMAC-SHA256, 48 B)        %8.1f (%7.1f) ns\n", sign, b_sign);
    printf("  verify tag                      %8.1f (%7.1f) ns\n", verify, b_verify);
    printf("  decode + verify, 48 bytes fed   %8.1f (%7.1f) ns\n", dec, b_dec);
    printf("  wire: %d B unsigned, %d B signed (+%d B, +%.1f ms at 57600 b/s 8N1)\n",
           OML_FRAME_SIZE, OML_SIGNED_FRAME_SIZE, OML_SIGNED_FRAME_SIZE - OML_FRAME_SIZE,
           (OML_SIGNED_FRAME_SIZE - OML_FRAME_SIZE) * 10.0 / 57.6);
    return sink == 0xFFFFFFFFu;
}
