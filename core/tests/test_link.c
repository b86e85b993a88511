/*
 * test_link.c - tests for the robot-link framing (omnimpc/link.h).
 *
 * References independent of link.c: the CRC-16/MCRF4XX check value of
 * "123456789" (0x6F91, the CRC catalogue), a bitwise CRC written here from
 * the polynomial, and frames laid out byte by byte from docs/protocol.md;
 * signed frames (section 8) laid out by hand with their tag recomputed by
 * the HMAC-SHA256 that test_sha256.c checks against RFC 4231.  Signed-frame
 * tests: wrong key, other session, replays, unsigned frames, every single
 * bit flip, another version byte, the timestamp rules.
 */
#include "omnimpc/link.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "link_vectors.h"
#include "testkit.h"

/* ---------------------------------------------------------------- helpers */
static const int TYPES[] = {OML_MSG_COMMAND, OML_MSG_PING, OML_MSG_STATUS, OML_MSG_PONG,
                            OML_MSG_POSE, OML_MSG_REFERENCE, OML_MSG_SESSION};
#define N_TYPES 7

/* Is this 32-byte frame valid by the document (independent of link.c's CRC)? */
static int frame_ok_by_spec(const unsigned char *b)
{
    unsigned crc;
    unsigned char extra;
    if (b[0] != 0xFD || b[1] != 0x4F || !oml_type_known(b[2])) return 0;
    extra = oml_crc_extra(b[2]);
    crc = bitwise_crc(b + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&extra, 1, crc);
    return crc == (unsigned)(b[30] | (b[31] << 8));
}

/* A valid frame of each type, payload from seq (deterministic). */
static void sample_frame(int type, uint16_t seq, uint8_t out[OML_FRAME_SIZE])
{
    oml_frame f;
    int err = OML_ERR_TYPE;
    f.seq = seq;
    if (type == OML_MSG_COMMAND) {
        oml_command m = {{1234, -5999, (int16_t)(seq % 6000)}, (uint16_t)(seq - 1), OML_CMD_ENABLE,
                         50u * seq};
        err = oml_pack_command(&m, &f);
    } else if (type == OML_MSG_PING) {
        oml_ping m = {0xDEADBEEFu ^ seq};
        err = oml_pack_ping(&m, &f);
    } else if (type == OML_MSG_STATUS) {
        oml_status m = {50u * seq, {-7, 123456789, -(int32_t)seq}, {6000, -6000, 0}, seq, 0x15};
        err = oml_pack_status(&m, &f);
    } else if (type == OML_MSG_PONG) {
        oml_pong m = {seq, 99u, 1, 50, 150, 38912u, 1, 2, 3, seq};
        err = oml_pack_pong(&m, &f);
    } else if (type == OML_MSG_POSE) {
        oml_pose m = {{1.0f, -0.5f, 6.2831855f}, {0.2f, 0.0f, -1.5f}, (uint8_t)seq};
        err = oml_pack_pose(&m, &f);
    } else if (type == OML_MSG_SESSION) {
        oml_session m = {0xC0FFEEu ^ seq, {1, 2, 3, 4, 5, 6, 7, (uint8_t)seq}, 1, 2, seq, 3};
        err = oml_pack_session(&m, &f);
    } else if (type == OML_MSG_REFERENCE) {
        oml_reference m = {{{3000, -2000, 1500}, {-32767, 32767, 0}, {(int16_t)seq, 0, -1}},
                           (uint16_t)(seq - 1), 50u * seq, OML_REF_ENABLE};
        err = oml_pack_reference(&m, &f);
    }
    CHECK(err == OML_OK);
    CHECK(oml_frame_encode(&f, out) == OML_OK);
}

/* Feed n bytes; count frames delivered; copy the last one. */
static int feed(oml_decoder *d, const uint8_t *p, size_t n, oml_frame *last)
{
    int got = 0;
    size_t i;
    oml_frame f;
    for (i = 0; i < n; ++i)
        if (oml_decoder_push(d, p[i], &f)) {
            ++got;
            if (last) *last = f;
        }
    return got;
}

static int popcount8(unsigned v)
{
    int c = 0;
    for (; v; v >>= 1) c += (int)(v & 1u);
    return c;
}

/* ---------------------------------------------------------------- tests */
static void test_crc(void)
{
    const char *s = "123456789";
    uint16_t c = OML_CRC_INIT;
    size_t i;
    CHECK(oml_crc16((const uint8_t *)s, 9) == 0x6F91u);
    for (i = 0; i < 9; ++i) c = oml_crc16_accumulate(c, (uint8_t)s[i]);
    CHECK(c == 0x6F91u);
    CHECK(bitwise_crc((const unsigned char *)s, 9, 0xFFFFu) == 0x6F91u);
    CHECK(oml_crc16(NULL, 3) == OML_CRC_INIT);
}

static void test_types(void)
{
    int i, j;
    for (i = 0; i < N_TYPES; ++i) {
        const char *schema = oml_schema(TYPES[i]);
        uint16_t c;
        CHECK(oml_type_known(TYPES[i]));
        CHECK(schema != NULL);
        if (!schema) continue;
        c = oml_crc16((const uint8_t *)schema, strlen(schema));
        CHECK(oml_crc_extra(TYPES[i]) == (uint8_t)((c & 0xFFu) ^ (c >> 8)));
        CHECK(strcmp(oml_type_string(TYPES[i]), "UNKNOWN") != 0);
        for (j = 0; j < i; ++j) CHECK(popcount8((unsigned)(TYPES[i] ^ TYPES[j])) >= 4);
    }
    CHECK(!oml_type_known(0x00) && !oml_type_known(0xFF) && !oml_type_known(OML_STX0));
    CHECK(oml_schema(0x11) == NULL && oml_crc_extra(0x11) == 0);
    CHECK(strcmp(oml_type_string(0x11), "UNKNOWN") == 0);
    for (i = 0; i <= OML_ERR_DIRECTION + 1; ++i) CHECK(oml_error_string(i) != NULL);
}

/* Byte layout of a STATUS written out by hand from docs/protocol.md. */
static void test_layout_by_hand(void)
{
    uint8_t b[OML_FRAME_SIZE], want[OML_FRAME_SIZE];
    oml_status m = {0x01020304u, {-2, 0x11223344, 0}, {-1000, 6000, 1}, 0xBEEF, 0x05};
    oml_frame f;
    unsigned crc;
    unsigned char extra = oml_crc_extra(OML_MSG_STATUS);
    static const uint8_t payload[25] = {0x04, 0x03, 0x02, 0x01, 0xFE, 0xFF, 0xFF, 0xFF,
                                        0x44, 0x33, 0x22, 0x11, 0x00, 0x00, 0x00, 0x00,
                                        0x18, 0xFC, 0x70, 0x17, 0x01, 0x00, 0xEF, 0xBE, 0x05};
    f.seq = 0x0A0B;
    CHECK(oml_pack_status(&m, &f) == OML_OK);
    CHECK(oml_frame_encode(&f, b) == OML_OK);
    want[0] = 0xFD;
    want[1] = 0x4F;
    want[2] = 0xC3;
    want[3] = 0x0B;
    want[4] = 0x0A;
    memcpy(want + 5, payload, 25);
    crc = bitwise_crc(want + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&extra, 1, crc);
    want[30] = (uint8_t)(crc & 0xFFu);
    want[31] = (uint8_t)(crc >> 8);
    CHECK(memcmp(b, want, OML_FRAME_SIZE) == 0);
    CHECK(frame_ok_by_spec(b));
}

static void test_round_trip(void)
{
    oml_frame f, g;
    uint8_t b[OML_FRAME_SIZE];
    oml_command c = {{-32767, 32767, 0}, 65535, OML_CMD_ENABLE, 0xFFFFFFFFu}, c2;
    oml_ping p = {0xFFFFFFFFu}, p2;
    oml_status s = {4294967295u, {-2147483647 - 1, 2147483647, -1}, {-1, 0, 1}, 7, 0x1F}, s2;
    oml_pong q = {1u, 2u, 1, 50, 150, 38912u, 65535, 0, 1, 2}, q2;
    oml_pose o = {{-1e30f, 1e-30f, 0.0f}, {3.5f, -0.0f, 1e9f}, 255}, o2;

    CHECK(oml_pack_command(&c, &f) == OML_OK);
    f.seq = 1;
    CHECK(oml_frame_encode(&f, b) == OML_OK && oml_frame_decode(b, &g) == OML_OK);
    CHECK(oml_unpack_command(&g, &c2) == OML_OK && g.seq == 1);
    CHECK(memcmp(c.u_mV, c2.u_mV, sizeof c.u_mV) == 0 && c2.status_seq == 65535 &&
          c2.flags == OML_CMD_ENABLE && c2.status_t_ms == 0xFFFFFFFFu);
    CHECK(oml_unpack_ping(&g, &p2) == OML_ERR_TYPE);

    CHECK(oml_pack_ping(&p, &f) == OML_OK);
    CHECK(oml_frame_encode(&f, b) == OML_OK && oml_frame_decode(b, &g) == OML_OK);
    CHECK(oml_unpack_ping(&g, &p2) == OML_OK && p2.token == p.token);

    CHECK(oml_pack_status(&s, &f) == OML_OK);
    CHECK(oml_frame_encode(&f, b) == OML_OK && oml_frame_decode(b, &g) == OML_OK);
    CHECK(oml_unpack_status(&g, &s2) == OML_OK);
    CHECK(s2.t_ms == s.t_ms && s2.cmd_seq == 7 && s2.flags == 0x1F);
    CHECK(memcmp(s.counts, s2.counts, sizeof s.counts) == 0);
    CHECK(memcmp(s.u_mV, s2.u_mV, sizeof s.u_mV) == 0);

    CHECK(oml_pack_pong(&q, &f) == OML_OK);
    CHECK(oml_frame_encode(&f, b) == OML_OK && oml_frame_decode(b, &g) == OML_OK);
    CHECK(oml_unpack_pong(&g, &q2) == OML_OK);
    CHECK(q2.token == 1 && q2.t_ms == 2 && q2.version == 1 && q2.period_ms == 50 &&
          q2.watchdog_ms == 150 && q2.counts_per_rev == 38912u && q2.rx_frames == 65535 &&
          q2.rx_crc_errors == 0 && q2.rx_framing_errors == 1 && q2.rx_lost == 2);

    CHECK(oml_pack_pose(&o, &f) == OML_OK);
    CHECK(oml_frame_encode(&f, b) == OML_OK && oml_frame_decode(b, &g) == OML_OK);
    CHECK(oml_unpack_pose(&g, &o2) == OML_OK);
    CHECK(memcmp(o.pose, o2.pose, sizeof o.pose) == 0 && o2.tick == 255);
    CHECK(memcmp(o.twist, o2.twist, sizeof o.twist) == 0);
}

static void test_validation(void)
{
    oml_frame f;
    oml_command c = {{0, 0, 0}, 0, 0x02, 0};
    oml_status s = {0, {0, 0, 0}, {0, 0, 0}, 0, 0x80};
    oml_pose o = {{0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}, 0};
    CHECK(oml_pack_command(&c, &f) == OML_ERR_RESERVED);
    CHECK(oml_pack_status(&s, &f) == OML_ERR_RESERVED);
    o.pose[1] = (float)NAN;
    CHECK(oml_pack_pose(&o, &f) == OML_ERR_RANGE);
    o.pose[1] = 0.0f;
    o.twist[2] = (float)INFINITY;
    CHECK(oml_pack_pose(&o, &f) == OML_ERR_RANGE);
    CHECK(oml_pack_command(NULL, &f) == OML_ERR_NULL && oml_pack_command(&c, NULL) == OML_ERR_NULL);
    f.type = 0x11;
    CHECK(oml_frame_validate(&f) == OML_ERR_TYPE);
    {
        uint8_t b[OML_FRAME_SIZE];
        CHECK(oml_frame_encode(&f, b) == OML_ERR_TYPE);
    }
}

static void test_volts(void)
{
    int16_t mv = 99;
    CHECK(oml_volts_to_mV(1.0, &mv) == OML_OK && mv == 1000);
    CHECK(oml_volts_to_mV(-6.0, &mv) == OML_OK && mv == -6000);
    CHECK(oml_volts_to_mV(0.0004, &mv) == OML_OK && mv == 0);
    CHECK(oml_volts_to_mV(-0.0006, &mv) == OML_OK && mv == -1);
    CHECK(oml_volts_to_mV(0.0015, &mv) == OML_OK && mv == 2);   /* half away from zero */
    CHECK(oml_volts_to_mV(-0.0025, &mv) == OML_OK && mv == -3);
    CHECK(oml_volts_to_mV(32.767, &mv) == OML_OK && mv == 32767);
    CHECK(oml_volts_to_mV(-32.767, &mv) == OML_OK && mv == -32767);
    CHECK(oml_volts_to_mV(32.768, &mv) == OML_ERR_RANGE && mv == 0);
    mv = 5;
    CHECK(oml_volts_to_mV((double)NAN, &mv) == OML_ERR_RANGE && mv == 0);
    CHECK(oml_volts_to_mV((double)INFINITY, &mv) == OML_ERR_RANGE);
    CHECK(oml_volts_to_mV(-(double)INFINITY, &mv) == OML_ERR_RANGE);
    CHECK(oml_volts_to_mV(1.0, NULL) == OML_ERR_NULL);
}

/* Every single flipped bit of every type is rejected, counted once, and the
 * next frame still decodes. */
static void test_bit_flips(void)
{
    int t, bit;
    for (t = 0; t < N_TYPES; ++t) {
        uint8_t good[OML_FRAME_SIZE], next[OML_FRAME_SIZE], bad[OML_FRAME_SIZE];
        sample_frame(TYPES[t], 100, good);
        sample_frame(TYPES[t], 101, next);
        for (bit = 0; bit < 8 * OML_FRAME_SIZE; ++bit) {
            oml_decoder d;
            oml_frame last = {0, 0, {0}, 0, 0, 0, {0}};
            int got;
            memcpy(bad, good, sizeof bad);
            bad[bit / 8] = (uint8_t)(bad[bit / 8] ^ (1u << (bit % 8)));
            oml_decoder_init(&d);
            CHECK(feed(&d, bad, sizeof bad, NULL) == 0);
            got = feed(&d, next, sizeof next, &last);
            CHECK(got == 1 && last.seq == 101);
            CHECK(d.count.crc_errors + d.count.framing_errors == 1);
            if (bit >= 24) CHECK(d.count.crc_errors == 1); /* header intact: the CRC must see it */
            CHECK(d.count.frames == 1 && d.count.seq_lost == 0);
        }
    }
}

/* Frames in a row with damaged headers count one framing error each. */
static void test_framing_runs(void)
{
    uint8_t a[OML_FRAME_SIZE], b[OML_FRAME_SIZE], c[OML_FRAME_SIZE];
    oml_decoder d;
    int k;
    for (k = 0; k < 3; ++k) {
        sample_frame(OML_MSG_STATUS, 1, a);
        sample_frame(OML_MSG_POSE, 2, b);
        sample_frame(OML_MSG_STATUS, 3, c);
        a[k] = (uint8_t)(a[k] ^ 0x04u); /* STX0, STX1 or type */
        b[2 - k] = (uint8_t)(b[2 - k] ^ 0x80u);
        oml_decoder_init(&d);
        CHECK(feed(&d, a, sizeof a, NULL) == 0 && feed(&d, b, sizeof b, NULL) == 0);
        CHECK(feed(&d, c, sizeof c, NULL) == 1);
        CHECK(d.count.framing_errors == 2 && d.count.crc_errors == 0);
        CHECK(d.count.bytes_discarded == 64);
    }
    {
        static uint8_t junk[100];
        memset(junk, 0x55, sizeof junk);
        oml_decoder_init(&d);
        CHECK(feed(&d, junk, sizeof junk, NULL) == 0);
        CHECK(d.count.framing_errors == 4); /* ceil(100 / 32) */
    }
}

/* A frame cut short is never delivered; the frame after it is. */
static void test_truncation(void)
{
    int t;
    size_t k;
    for (t = 0; t < N_TYPES; ++t) {
        uint8_t a[OML_FRAME_SIZE], b[OML_FRAME_SIZE];
        sample_frame(TYPES[t], 7, a);
        sample_frame(TYPES[(t + 1) % N_TYPES], 8, b);
        for (k = 0; k < OML_FRAME_SIZE; ++k) {
            oml_decoder d;
            oml_frame last = {0, 0, {0}, 0, 0, 0, {0}};
            oml_decoder_init(&d);
            CHECK(feed(&d, a, k, NULL) == 0);
            CHECK(feed(&d, b, sizeof b, &last) == 1);
            CHECK(last.seq == 8 && last.type == (uint8_t)TYPES[(t + 1) % N_TYPES]);
        }
    }
}

static void test_resync_after_garbage(void)
{
    static uint8_t stream[20000];
    size_t n = 0;
    int i, want = 0, got;
    oml_decoder d;
    rng_s = 12345;
    while (n + 200 < sizeof stream) {
        int g = (int)below(60), j;
        for (j = 0; j < g; ++j) { /* garbage rich in marker bytes and partial headers */
            unsigned r = below(4);
            stream[n++] = r == 0 ? (uint8_t)OML_STX0 : r == 1 ? (uint8_t)OML_STX1 : (uint8_t)rnd();
        }
        sample_frame(TYPES[below(N_TYPES)], (uint16_t)want, stream + n);
        n += OML_FRAME_SIZE;
        ++want;
    }
    oml_decoder_init(&d);
    got = 0;
    for (i = 0; i < (int)n; ++i) {
        oml_frame f;
        if (oml_decoder_push(&d, stream[i], &f)) {
            CHECK(f.seq == (uint16_t)got);
            ++got;
        }
    }
    CHECK(got == want);
    CHECK(d.count.seq_lost == 0 && d.count.framing_errors > 0);
}

static void test_sequence(void)
{
    static const uint16_t seqs[] = {65534, 65535, 0, 1, 4, 5, 5, 2, 3, 10};
    oml_decoder d;
    size_t i;
    oml_decoder_init(&d);
    for (i = 0; i < sizeof seqs / sizeof seqs[0]; ++i) {
        uint8_t b[OML_FRAME_SIZE];
        sample_frame(OML_MSG_STATUS, seqs[i], b);
        CHECK(feed(&d, b, sizeof b, NULL) == 1);
    }
    /* 1 -> 4 loses 2; 5 repeated and 5 -> 2 go back; 3 -> 10 loses 6 */
    CHECK(d.count.seq_lost == 8 && d.count.seq_gaps == 2 && d.count.seq_backwards == 2);
    CHECK(d.count.frames == 10 && d.count.crc_errors == 0 && d.count.framing_errors == 0);
    oml_decoder_clear_counters(&d);
    CHECK(d.count.frames == 0 && d.count.seq_lost == 0);
    {
        uint8_t b[OML_FRAME_SIZE];
        sample_frame(OML_MSG_STATUS, 11, b); /* the expected seq survives clearing */
        CHECK(feed(&d, b, sizeof b, NULL) == 1 && d.count.seq_lost == 0);
    }
}

/* Good CRC, bad payload: counted as invalid, not delivered. */
static void test_invalid_payload(void)
{
    uint8_t b[OML_FRAME_SIZE];
    unsigned crc;
    unsigned char extra = oml_crc_extra(OML_MSG_PING);
    oml_decoder d;
    sample_frame(OML_MSG_PING, 3, b);
    b[5 + 10] = 1; /* a reserved byte */
    crc = bitwise_crc(b + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&extra, 1, crc);
    b[30] = (uint8_t)(crc & 0xFFu);
    b[31] = (uint8_t)(crc >> 8);
    oml_decoder_init(&d);
    CHECK(feed(&d, b, sizeof b, NULL) == 0);
    CHECK(d.count.invalid == 1 && d.count.crc_errors == 0 && d.count.frames == 0);
}

/* Random bytes: whatever is delivered is a valid frame by the document. */
static void test_random_stream(void)
{
    oml_decoder d;
    int i, delivered = 0;
    uint8_t wire[OML_FRAME_SIZE];
    rng_s = 777;
    oml_decoder_init(&d);
    for (i = 0; i < 2000000; ++i) {
        oml_frame f;
        /* a marker-heavy stream makes many candidates reach the CRC check */
        unsigned r = below(8);
        uint8_t byte = r == 0 ? (uint8_t)OML_STX0 : r == 1 ? (uint8_t)OML_STX1
                     : r == 2 ? (uint8_t)TYPES[below(N_TYPES)] : (uint8_t)rnd();
        if (oml_decoder_push(&d, byte, &f)) {
            ++delivered;
            CHECK(oml_frame_encode(&f, wire) == OML_OK && frame_ok_by_spec(wire));
        }
    }
    CHECK(d.count.crc_errors > 1000); /* the CRC really was exercised */
    printf("random stream: 2e6 bytes, %u candidates failed CRC, %d delivered (all valid)\n",
           (unsigned)d.count.crc_errors, delivered);
}

/* Mutated frames (1..3 flipped bits: inside CRC-16's Hamming distance 4 and
 * the type code's distance 4) are never accepted; the following frame is. */
static void test_mini_fuzz(void)
{
    oml_decoder d;
    int i, accepted_bad = 0, missed_next = 0;
    rng_s = 4242;
    oml_decoder_init(&d);
    for (i = 0; i < 20000; ++i) {
        uint8_t a[OML_FRAME_SIZE], b[OML_FRAME_SIZE];
        oml_frame last = {0, 0, {0}, 0, 0, 0, {0}};
        int flips = 1 + (int)below(3), k, got;
        sample_frame(TYPES[below(N_TYPES)], (uint16_t)(2 * i), a);
        sample_frame(TYPES[below(N_TYPES)], (uint16_t)(2 * i + 1), b);
        unsigned bits[3];
        for (k = 0; k < flips; ++k) { /* distinct bits, so flips never cancel */
            int j, again;
            do {
                bits[k] = below(8 * OML_FRAME_SIZE);
                for (again = 0, j = 0; j < k; ++j) again |= bits[j] == bits[k];
            } while (again);
            a[bits[k] / 8] = (uint8_t)(a[bits[k] / 8] ^ (1u << (bits[k] % 8)));
        }
        if (feed(&d, a, sizeof a, NULL) != 0) ++accepted_bad;
        got = feed(&d, b, sizeof b, &last);
        if (got != 1 || last.seq != (uint16_t)(2 * i + 1)) ++missed_next;
    }
    CHECK(accepted_bad == 0);
    CHECK(missed_next == 0);
}

/* ---------------------------------------------------------------- signed frames */
static const uint8_t KEY[OML_KEY_SIZE] = {
    0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a, 0x0b, 0x0c, 0x0d, 0x0e, 0x0f,
    0x10, 0x11, 0x12, 0x13, 0x14, 0x15, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x1b, 0x1c, 0x1d, 0x1e, 0x1f};
static const uint8_t NONCE[OML_NONCE_SIZE] = {0xA1, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6, 0xA7, 0xA8};

/* Sender and receiver of one link, keyed and in the session of NONCE. */
static void keyed_pair(oml_auth *tx, oml_auth *rx, const uint8_t *key, uint8_t tx_link)
{
    CHECK(oml_auth_init(tx, key, OML_KEY_SIZE, tx_link) == OML_OK);
    CHECK(oml_auth_init(rx, KEY, OML_KEY_SIZE, 9) == OML_OK);
    oml_auth_set_nonce(tx, NONCE);
    oml_auth_set_nonce(rx, NONCE);
}

static void signed_sample(oml_auth *a, int type, uint16_t seq, uint64_t now,
                          uint8_t out[OML_SIGNED_FRAME_SIZE])
{
    uint8_t plain[OML_FRAME_SIZE];
    oml_frame f;
    sample_frame(type, seq, plain);
    CHECK(oml_frame_decode(plain, &f) == OML_OK);
    CHECK(oml_frame_sign(a, &f, now, out) == OML_OK);
}

/* A signed STATUS laid out by hand from docs/protocol.md ("Signed frames"); the
 * tag recomputed with the HMAC checked against RFC 4231 in test_sha256. */
static void test_signed_layout_by_hand(void)
{
    oml_auth a;
    uint8_t plain[OML_FRAME_SIZE], b[OML_SIGNED_FRAME_SIZE], want[OML_SIGNED_FRAME_SIZE];
    uint8_t msg[8 + 38], mac[32];
    oml_frame f;
    unsigned crc;
    unsigned char extra = oml_crc_extra(OML_MSG_STATUS);
    uint64_t ts = 0x0000123456789ABCull;
    int i;
    CHECK(oml_auth_init(&a, KEY, sizeof KEY, 7) == OML_OK);
    oml_auth_set_nonce(&a, NONCE);
    sample_frame(OML_MSG_STATUS, 0x0A0B, plain);
    CHECK(oml_frame_decode(plain, &f) == OML_OK);
    CHECK(oml_frame_sign(&a, &f, ts, b) == OML_OK);
    memcpy(want, plain, 30);
    want[1] = 0xB0;
    want[30] = 3;    /* version */
    want[31] = 7;    /* link id */
    for (i = 0; i < 6; ++i) want[32 + i] = (uint8_t)(ts >> (8 * i));
    memcpy(msg, NONCE, 8);
    memcpy(msg + 8, want, 38);
    oml_hmac_sha256(KEY, sizeof KEY, msg, sizeof msg, mac);
    memcpy(want + 38, mac, 8);
    crc = bitwise_crc(want + 2, 44, 0xFFFFu);
    crc = bitwise_crc(&extra, 1, crc);
    want[46] = (uint8_t)(crc & 0xFFu);
    want[47] = (uint8_t)(crc >> 8);
    CHECK(memcmp(b, want, sizeof want) == 0);
    /* a handshake message: the nonce in the tag's input is zero */
    sample_frame(OML_MSG_PING, 5, plain);
    CHECK(oml_frame_decode(plain, &f) == OML_OK);
    CHECK(oml_frame_sign(&a, &f, 0, b) == OML_OK);
    memcpy(want, plain, 30);
    want[1] = 0xB0;
    want[30] = 3;
    want[31] = 7;
    for (i = 0; i < 6; ++i) want[32 + i] = (uint8_t)((ts + 1u) >> (8 * i)); /* last + 1 */
    memset(msg, 0, 8);
    memcpy(msg + 8, want, 38);
    oml_hmac_sha256(KEY, sizeof KEY, msg, sizeof msg, mac);
    CHECK(memcmp(b + 38, mac, 8) == 0);
    CHECK(memcmp(b, want, 38) == 0);
}

static int feed_n(oml_decoder *d, const uint8_t *p, size_t n, oml_frame *last)
{
    return feed(d, p, n, last);
}

static void test_signed_round_trip_and_rejections(void)
{
    oml_auth tx, rx, evil;
    oml_decoder d;
    oml_frame f;
    uint8_t b[OML_SIGNED_FRAME_SIZE], old[OML_SIGNED_FRAME_SIZE], plain[OML_FRAME_SIZE];
    uint8_t wrong_key[OML_KEY_SIZE];
    int t;
    keyed_pair(&tx, &rx, KEY, 3);
    oml_decoder_init(&d);
    oml_decoder_set_auth(&d, &rx);
    for (t = 0; t < N_TYPES; ++t) { /* every type, delivered and verified */
        memset(&f, 0, sizeof f);
        signed_sample(&tx, TYPES[t], (uint16_t)t, 1000u + (uint64_t)t, b);
        CHECK(feed_n(&d, b, sizeof b, &f) == 1);
        CHECK(f.type == TYPES[t] && f.seq == t && f.auth == OML_AUTH_VERIFIED);
        CHECK(f.link_id == 3 && f.timestamp == 1000u + (uint64_t)t);
    }
    CHECK(d.count.frames == N_TYPES);
    memcpy(old, b, sizeof b); /* a SESSION, a handshake message */
    /* replay of a session message: stale; the next fresh one goes through */
    signed_sample(&tx, OML_MSG_COMMAND, 10, 2000u, b);
    CHECK(feed_n(&d, b, sizeof b, &f) == 1);
    CHECK(feed_n(&d, b, sizeof b, &f) == 0 && d.count.stale == 1);
    {
        /* equal timestamp from another sender state with the same key: stale too */
        oml_auth twin;
        CHECK(oml_auth_init(&twin, KEY, sizeof KEY, 3) == OML_OK);
        oml_auth_set_nonce(&twin, NONCE);
        signed_sample(&twin, OML_MSG_COMMAND, 11, 2000u, b);
        CHECK(feed_n(&d, b, sizeof b, &f) == 0 && d.count.stale == 2);
        /* another link id has its own timestamps */
        twin.link_id = 4;
        signed_sample(&twin, OML_MSG_COMMAND, 12, 5u, b);
        CHECK(feed_n(&d, b, sizeof b, &f) == 1 && f.link_id == 4);
    }
    /* handshake messages carry their freshness in the token, not the timestamp */
    CHECK(feed_n(&d, old, sizeof old, &f) == 1 && f.type == OML_MSG_SESSION);
    /* wrong key */
    memcpy(wrong_key, KEY, sizeof wrong_key);
    wrong_key[31] ^= 0x01;
    CHECK(oml_auth_init(&evil, wrong_key, sizeof wrong_key, 3) == OML_OK);
    oml_auth_set_nonce(&evil, NONCE);
    signed_sample(&evil, OML_MSG_COMMAND, 13, 900000u, b);
    CHECK(feed_n(&d, b, sizeof b, &f) == 0 && d.count.bad_signature == 1);
    signed_sample(&evil, OML_MSG_PING, 14, 0, b);
    CHECK(feed_n(&d, b, sizeof b, &f) == 0 && d.count.bad_signature == 2);
    /* right key, another session (a robot restarted since the capture) */
    {
        oml_auth other;
        uint8_t nonce2[OML_NONCE_SIZE] = {0xA1, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6, 0xA7, 0xA9};
        CHECK(oml_auth_init(&other, KEY, sizeof KEY, 3) == OML_OK);
        oml_auth_set_nonce(&other, nonce2);
        signed_sample(&other, OML_MSG_COMMAND, 15, 900001u, b);
        CHECK(feed_n(&d, b, sizeof b, &f) == 0 && d.count.bad_signature == 3);
    }
    /* unsigned */
    sample_frame(OML_MSG_COMMAND, 16, plain);
    CHECK(feed_n(&d, plain, sizeof plain, &f) == 0 && d.count.unsigned_rejected == 1);
    CHECK(d.count.crc_errors == 0 && d.count.framing_errors == 0 && d.count.invalid == 0);
    /* and the link goes on */
    signed_sample(&tx, OML_MSG_COMMAND, 17, 0, b);
    CHECK(feed_n(&d, b, sizeof b, &f) == 1 && f.seq == 17);
    /* a new session forgets the timestamps: the same clock values are fresh again */
    oml_auth_set_nonce(&rx, NONCE);
    CHECK(feed_n(&d, b, sizeof b, &f) == 1);
    /* without a key, signed frames are accepted as they come (version 1 behaviour) */
    oml_decoder_init(&d);
    CHECK(feed_n(&d, b, sizeof b, &f) == 1 && f.auth == OML_AUTH_UNVERIFIED);
    CHECK(feed_n(&d, plain, sizeof plain, &f) == 1 && f.auth == OML_AUTH_NONE);
}

/* Direction: a frame signed with the receiver's own link id (its own frame reflected
 * back) is refused before its tag is even computed. */
static void test_reflected_frame(void)
{
    oml_auth robot, pc;
    oml_frame f;
    uint8_t b[OML_SIGNED_FRAME_SIZE];
    keyed_pair(&robot, &pc, KEY, 1);
    signed_sample(&robot, OML_MSG_STATUS, 3, 1000u, b);
    CHECK(oml_frame_decode_n(b, sizeof b, &f) == OML_OK);
    CHECK(oml_auth_verify(&robot, &f) == OML_ERR_DIRECTION);
    CHECK(oml_frame_decode_n(b, sizeof b, &f) == OML_OK);
    CHECK(oml_auth_verify(&pc, &f) == OML_OK);
}

/* The shared vectors of version 3 (tests/link_vectors.py: struct, a bitwise CRC and
 * Python's hmac, from the document): link.c makes exactly those bytes. */
static const oml_vector *vector(const char *name)
{
    size_t i;
    for (i = 0; i < sizeof OML_VECTORS / sizeof OML_VECTORS[0]; ++i)
        if (strcmp(OML_VECTORS[i].name, name) == 0) return &OML_VECTORS[i];
    return NULL;
}

static void test_shared_vectors(void)
{
    oml_command c = {{1234, -6000, 0}, 6, OML_CMD_ENABLE, 150u};
    oml_reference r = {{{3000, -1235, 1235}, {-32767, 32767, -32767}, {1, 0, -1}},
                       0xA1B2, 0x0C0D0E0Fu, OML_REF_ENABLE};
    uint8_t key[OML_KEY_SIZE], nonce[OML_NONCE_SIZE], b[OML_SIGNED_FRAME_SIZE];
    oml_frame fc, fr, back;
    oml_auth pc, robot;
    const oml_vector *v;
    int i;
    for (i = 0; i < OML_KEY_SIZE; ++i) key[i] = (uint8_t)i;
    for (i = 0; i < OML_NONCE_SIZE; ++i) nonce[i] = (uint8_t)(8 + i);
    CHECK(oml_pack_command(&c, &fc) == OML_OK);
    fc.seq = 7;
    CHECK(oml_pack_reference(&r, &fr) == OML_OK);
    fr.seq = 4;
    v = vector("command");
    CHECK(v && v->len == 32 && oml_frame_encode(&fc, b) == OML_OK && memcmp(b, v->bytes, 32) == 0);
    v = vector("reference");
    CHECK(v && v->len == 32 && oml_frame_encode(&fr, b) == OML_OK && memcmp(b, v->bytes, 32) == 0);
    CHECK(oml_auth_init(&pc, key, sizeof key, 0) == OML_OK);
    oml_auth_set_nonce(&pc, nonce);
    v = vector("command_signed");
    CHECK(v && v->len == 48 && oml_frame_sign(&pc, &fc, OML_VECTOR_TIMESTAMP, b) == OML_OK &&
          memcmp(b, v->bytes, 48) == 0);
    v = vector("reference_signed");
    CHECK(v && v->len == 48 && oml_frame_sign(&pc, &fr, OML_VECTOR_TIMESTAMP, b) == OML_OK &&
          memcmp(b, v->bytes, 48) == 0); /* the clock stalled: last + 1 */
    /* and the robot's end takes them */
    CHECK(oml_auth_init(&robot, key, sizeof key, 1) == OML_OK);
    oml_auth_set_nonce(&robot, nonce);
    v = vector("command_signed");
    CHECK(v && oml_frame_decode_n(v->bytes, 48, &back) == OML_OK &&
          oml_auth_verify(&robot, &back) == OML_OK && oml_unpack_command(&back, &c) == OML_OK &&
          c.status_t_ms == 150u);
}

static void test_signing_rules(void)
{
    oml_auth a, r;
    oml_frame f;
    uint8_t b[OML_SIGNED_FRAME_SIZE], plain[OML_FRAME_SIZE];
    CHECK(oml_auth_init(&a, KEY, 16, 0) == OML_ERR_RANGE); /* a key is 32 bytes */
    CHECK(oml_auth_init(&a, NULL, 32, 0) == OML_ERR_NULL);
    CHECK(oml_auth_init(&a, KEY, sizeof KEY, 0) == OML_OK);
    sample_frame(OML_MSG_COMMAND, 1, plain);
    CHECK(oml_frame_decode(plain, &f) == OML_OK);
    CHECK(oml_frame_sign(&a, &f, 100, b) == OML_ERR_SESSION); /* no handshake yet */
    CHECK(oml_auth_init(&r, KEY, sizeof KEY, 1) == OML_OK);
    f.auth = OML_AUTH_UNVERIFIED;
    CHECK(oml_auth_verify(&r, &f) == OML_ERR_SESSION);
    oml_auth_set_nonce(&a, NONCE);
    CHECK(oml_frame_sign(&a, &f, 100, b) == OML_OK && a.tx_timestamp == 100u);
    CHECK(oml_frame_sign(&a, &f, 50, b) == OML_OK && a.tx_timestamp == 101u); /* never back */
    CHECK(oml_frame_sign(&a, &f, 101, b) == OML_OK && a.tx_timestamp == 102u); /* nor equal */
    a.tx_timestamp = OML_TIMESTAMP_MAX - 1u;
    CHECK(oml_frame_sign(&a, &f, 0, b) == OML_OK && a.tx_timestamp == OML_TIMESTAMP_MAX);
    CHECK(oml_frame_sign(&a, &f, 0, b) == OML_ERR_RANGE); /* 48 bits exhausted */
    f.type = 0x11;
    CHECK(oml_frame_sign(&a, &f, 0, b) == OML_ERR_TYPE);
    CHECK(oml_frame_size(0x4F) == 32 && oml_frame_size(0xB0) == 48 && oml_frame_size(0) == 0);
    CHECK(popcount8(OML_STX1 ^ OML_STX1_SIGNED) == 8);
    CHECK(oml_type_in_session(OML_MSG_COMMAND) && oml_type_in_session(OML_MSG_STATUS) &&
          oml_type_in_session(OML_MSG_POSE) && !oml_type_in_session(OML_MSG_PING) &&
          !oml_type_in_session(OML_MSG_PONG) && !oml_type_in_session(OML_MSG_SESSION));
    oml_auth_clear(&a);
    CHECK(a.have_nonce == 0 && a.key.inner.h[0] == 0);
}

static void test_signed_bit_flips_and_version(void)
{
    /* every single flipped bit of a signed frame is a CRC or framing error
     * (counted once), never a signature failure, and never accepted */
    oml_auth tx, rx;
    uint8_t good[OML_SIGNED_FRAME_SIZE], nxt[OML_SIGNED_FRAME_SIZE];
    int t, bit;
    keyed_pair(&tx, &rx, KEY, 3);
    for (t = 0; t < N_TYPES; ++t) {
        for (bit = 0; bit < 8 * OML_SIGNED_FRAME_SIZE; ++bit) {
            uint8_t bad[OML_SIGNED_FRAME_SIZE];
            oml_decoder d;
            oml_frame last = {0, 0, {0}, 0, 0, 0, {0}};
            signed_sample(&tx, OML_MSG_PING, 99, 0, nxt);
            signed_sample(&tx, TYPES[t], 100, 0, good);
            memcpy(bad, good, sizeof bad);
            bad[bit / 8] = (uint8_t)(bad[bit / 8] ^ (1u << (bit % 8)));
            oml_decoder_init(&d);
            oml_decoder_set_auth(&d, &rx);
            CHECK(feed(&d, nxt, sizeof nxt, NULL) == 1); /* a signed link: 48-byte unit */
            oml_decoder_clear_counters(&d);
            signed_sample(&tx, OML_MSG_PING, 101, 0, nxt);
            CHECK(feed(&d, bad, sizeof bad, NULL) == 0);
            CHECK(feed(&d, nxt, sizeof nxt, &last) == 1 && last.seq == 101);
            CHECK(d.count.crc_errors + d.count.framing_errors == 1);
            CHECK(d.count.bad_signature == 0 && d.count.stale == 0);
        }
    }
    {
        /* a good CRC over another version byte: invalid, not delivered */
        oml_decoder d;
        unsigned crc;
        unsigned char extra = oml_crc_extra(OML_MSG_PING);
        signed_sample(&tx, OML_MSG_PING, 7, 0, good);
        good[30] = 2; /* version 2: the layouts before freshness */
        crc = bitwise_crc(good + 2, 44, 0xFFFFu);
        crc = bitwise_crc(&extra, 1, crc);
        good[46] = (uint8_t)(crc & 0xFFu);
        good[47] = (uint8_t)(crc >> 8);
        oml_decoder_init(&d);
        CHECK(feed(&d, good, sizeof good, NULL) == 0 && d.count.invalid == 1);
    }
}

static void test_session_message(void)
{
    oml_session m = {0x01020304u, {9, 8, 7, 6, 5, 4, 3, 2}, 0x1111, 0x2222, 0x3333, 0x4455}, back;
    oml_frame f;
    static const uint8_t payload[25] = {0x04, 0x03, 0x02, 0x01, 9, 8, 7, 6, 5, 4, 3, 2,
                                        0x11, 0x11, 0x22, 0x22, 0x33, 0x33, 0x55, 0x44,
                                        0, 0, 0, 0, 0};
    CHECK(oml_pack_session(&m, &f) == OML_OK);
    CHECK(memcmp(f.payload, payload, 25) == 0);
    CHECK(oml_unpack_session(&f, &back) == OML_OK);
    CHECK(back.token == m.token && memcmp(back.nonce, m.nonce, 8) == 0);
    CHECK(back.rx_bad_signature == 0x1111 && back.rx_stale == 0x2222 && back.rx_unsigned == 0x3333
          && back.rx_late == 0x4455);
    f.payload[24] = 1;
    CHECK(oml_frame_validate(&f) == OML_ERR_RESERVED);
}

/* REFERENCE by the document: 9 int16 LE row by row, status_seq at 18, status_t_ms at 20,
 * flags at 24; units 0.1 mm/s and 1 mrad/s, rounded half away from zero; out of range
 * and NaN refused. */
static void reference_layout(void)
{
    oml_reference m, back;
    oml_frame f;
    const double row0[3] = {0.30004, -0.12345, 1.2345}, big[3] = {3.3, 0.0, 0.0};
    double got[3], nan3[3];
    int i, j;
    memset(&m, 0, sizeof m);
    CHECK(oml_reference_row_set(&m, 0, row0) == OML_OK);
    CHECK(m.xbar[0][0] == 3000 && m.xbar[0][1] == -1235 && m.xbar[0][2] == 1235);
    CHECK(oml_reference_row_set(&m, 1, big) == OML_ERR_RANGE && m.xbar[1][0] == 0);
    nan3[0] = 0.0;
    nan3[1] = (double)NAN;
    nan3[2] = 0.0;
    CHECK(oml_reference_row_set(&m, 2, nan3) == OML_ERR_RANGE);
    CHECK(oml_reference_row_set(&m, OML_REF_ROWS, row0) == OML_ERR_RANGE);
    m.xbar[2][2] = -32768;
    m.status_seq = 0xA1B2;
    m.status_t_ms = 0x0C0D0E0Fu;
    m.flags = OML_REF_ENABLE;
    CHECK(oml_pack_reference(&m, &f) == OML_OK && f.type == OML_MSG_REFERENCE);
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j)
            CHECK((int16_t)(f.payload[6 * i + 2 * j] | (f.payload[6 * i + 2 * j + 1] << 8)) ==
                  m.xbar[i][j]);
    CHECK(f.payload[18] == 0xB2 && f.payload[19] == 0xA1);
    CHECK(f.payload[20] == 0x0F && f.payload[21] == 0x0E && f.payload[22] == 0x0D &&
          f.payload[23] == 0x0C);
    CHECK(f.payload[24] == 1);
    CHECK(oml_unpack_reference(&f, &back) == OML_OK && back.flags == 1);
    CHECK(memcmp(back.xbar, m.xbar, sizeof m.xbar) == 0);
    CHECK(back.status_seq == 0xA1B2 && back.status_t_ms == 0x0C0D0E0Fu);
    oml_reference_row_get(&back, 0, got);
    CHECK(fabs(got[0] - 0.3) < 1e-15 && fabs(got[1] + 0.1235) < 1e-15 &&
          fabs(got[2] - 1.235) < 1e-15);
    m.flags = 0x02;
    CHECK(oml_pack_reference(&m, &f) == OML_ERR_RESERVED);
    CHECK(oml_type_in_session(OML_MSG_REFERENCE));
    CHECK(strcmp(oml_type_string(OML_MSG_REFERENCE), "REFERENCE") == 0);
}

/* COMMAND by the document: u_mV[3] at 0, status_seq at 6, flags at 8, status_t_ms at 9,
 * zero from 13. */
static void command_layout(void)
{
    oml_command m = {{-1000, 6000, 1}, 0xBEEF, OML_CMD_ENABLE, 0x01020304u};
    oml_frame f;
    static const uint8_t payload[25] = {0x18, 0xFC, 0x70, 0x17, 0x01, 0x00, 0xEF, 0xBE, 0x01,
                                        0x04, 0x03, 0x02, 0x01, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                                        0, 0};
    CHECK(oml_pack_command(&m, &f) == OML_OK);
    CHECK(memcmp(f.payload, payload, 25) == 0);
    f.payload[13] = 1;
    CHECK(oml_frame_validate(&f) == OML_ERR_RESERVED);
}

/* Freshness (docs/protocol.md sec. 6): STATUS frames sent at 800, 850 (a tick merged
 * away), 950, 1000 ms: 850, 950 and 1000 are answerable, 800 (four back), 900 (never
 * sent) and 1050 (ahead) are not; each once, in order; times wrap mod 2^32. */
static void freshness_rule(void)
{
    oml_freshness s;
    oml_fresh_init(&s);
    CHECK(!oml_fresh_accept(&s, 0u)); /* nothing sent yet */
    oml_fresh_sent(&s, 800u);
    oml_fresh_sent(&s, 850u);
    oml_fresh_sent(&s, 950u);
    oml_fresh_sent(&s, 1000u);
    CHECK(!oml_fresh_accept(&s, 800u) && !oml_fresh_accept(&s, 900u));
    CHECK(!oml_fresh_accept(&s, 1050u) && !oml_fresh_accept(&s, 975u));
    CHECK(oml_fresh_accept(&s, 850u));
    CHECK(!oml_fresh_accept(&s, 850u));  /* answered already */
    CHECK(oml_fresh_accept(&s, 1000u));
    CHECK(!oml_fresh_accept(&s, 950u));  /* out of order */
    oml_fresh_init(&s);
    oml_fresh_sent(&s, 0xFFFFFFCEu);
    oml_fresh_sent(&s, 0u);
    CHECK(oml_fresh_accept(&s, 0xFFFFFFCEu) && oml_fresh_accept(&s, 0u)); /* across the wrap */
}

int main(void)
{
    test_crc();
    test_types();
    test_layout_by_hand();
    reference_layout();
    test_reflected_frame();
    test_shared_vectors();
    command_layout();
    freshness_rule();
    test_round_trip();
    test_validation();
    test_volts();
    test_bit_flips();
    test_framing_runs();
    test_truncation();
    test_resync_after_garbage();
    test_sequence();
    test_invalid_payload();
    test_random_stream();
    test_mini_fuzz();
    test_signed_layout_by_hand();
    test_signed_round_trip_and_rejections();
    test_signing_rules();
    test_signed_bit_flips_and_version();
    test_session_message();
    printf("test_link: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
