/*
 * fuzz_link.c - random and mutated frames through the link decoder.
 *
 * Not a ctest (it takes seconds, not milliseconds); build and run by hand,
 * preferably with the sanitizers:
 *
 *   cc -std=c99 -O1 -g -fsanitize=address,undefined -Icore/include \
 *      core/tests/fuzz_link.c core/src/link.c core/src/sha256.c -lm -o /tmp/fuzz_link
 *   /tmp/fuzz_link [frames_per_class=1000000] [seed=1]
 *
 * Classes, each followed on the wire by a valid frame that must decode:
 *   A  random bytes (uniform, and marker-heavy so that many candidates reach
 *      the CRC): every frame delivered must be valid by an independent bitwise
 *      CRC (a random 32 bytes can be a valid frame, ~2^-16 per candidate).
 *   B  detectable corruption: 1..3 distinct flipped bits anywhere, or a burst
 *      of <= 16 bits inside the CRC-covered bytes 3..29 or inside the CRC:
 *      CRC-16/MCRF4XX (Hamming distance 4, all bursts <= 16) plus type codes
 *      4 bits apart guarantee rejection.  Must accept none.
 *   C  arbitrary corruption: random byte overwrites, truncations, deletions,
 *      insertions, splices of two frames.  No 16-bit check can reject all of
 *      these; the expected residue is ~2^-16 per candidate, and the run fails
 *      if the acceptance rate is far above that.
 *   D  signed frames into a keyed decoder (docs/protocol.md "Signed frames"),
 *      each followed by a genuine signed frame: genuine ones (must all be
 *      delivered and verified), signed with a wrong key, signed in another
 *      session (nonce), replays of an earlier genuine frame, unsigned frames,
 *      1..3 flipped bits, and arbitrary corruption (byte overwrites,
 *      truncations, splices).  Apart from the genuine frames, must accept none:
 *      a forged frame passes with probability 2^-64 per candidate.
 * Exit status 0 when: no sanitizer report, class B accepted nothing, every
 * delivered frame in A and C is valid by the spec, C is within its bound, D
 * accepted no forged, replayed, unsigned or corrupted frame, and every
 * trailing valid frame was decoded.
 */
#include "omnimpc/link.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TESTKIT_NO_CHECK
#include "testkit.h"

static const int TYPES[] = {OML_MSG_COMMAND, OML_MSG_PING, OML_MSG_STATUS, OML_MSG_PONG,
                            OML_MSG_POSE};

static int valid_by_spec(const oml_frame *f)
{
    uint8_t b[OML_FRAME_SIZE];
    unsigned crc;
    unsigned char extra;
    if (oml_frame_encode(f, b) != OML_OK) return 0;
    extra = oml_crc_extra(b[2]);
    crc = bitwise_crc(b + 2, 28, 0xFFFFu);
    crc = bitwise_crc(&extra, 1, crc);
    return b[0] == 0xFD && b[1] == 0x4F && crc == (unsigned)(b[30] | (b[31] << 8)) &&
           oml_frame_validate(f) == OML_OK;
}

/* A valid frame with random field values. */
static void random_frame(uint16_t seq, uint8_t out[OML_FRAME_SIZE])
{
    oml_frame f;
    int i, type = TYPES[below(5)];
    f.seq = seq;
    if (type == OML_MSG_COMMAND) {
        oml_command m;
        for (i = 0; i < 3; ++i) m.u_mV[i] = (int16_t)((int)below(65535) - 32767);
        m.status_seq = (uint16_t)rnd();
        m.flags = (uint8_t)(rnd() & OML_CMD_ENABLE);
        oml_pack_command(&m, &f);
    } else if (type == OML_MSG_PING) {
        oml_ping m;
        m.token = rnd();
        oml_pack_ping(&m, &f);
    } else if (type == OML_MSG_STATUS) {
        oml_status m;
        m.t_ms = rnd();
        for (i = 0; i < 3; ++i) m.counts[i] = (int32_t)(rnd() & 0x7FFFFFFFu) - 0x40000000;
        for (i = 0; i < 3; ++i) m.u_mV[i] = (int16_t)((int)below(12001) - 6000);
        m.cmd_seq = (uint16_t)rnd();
        m.flags = (uint8_t)(rnd() & 0x1Fu);
        oml_pack_status(&m, &f);
    } else if (type == OML_MSG_PONG) {
        oml_pong m;
        m.token = rnd();
        m.t_ms = rnd();
        m.version = 1;
        m.period_ms = 50;
        m.watchdog_ms = 150;
        m.counts_per_rev = 38912;
        m.rx_frames = (uint16_t)rnd();
        m.rx_crc_errors = (uint16_t)rnd();
        m.rx_framing_errors = (uint16_t)rnd();
        m.rx_lost = (uint16_t)rnd();
        oml_pack_pong(&m, &f);
    } else {
        oml_pose m;
        for (i = 0; i < 3; ++i) m.pose[i] = (float)((int)below(20001) - 10000) * 1e-3f;
        for (i = 0; i < 3; ++i) m.twist[i] = (float)((int)below(2001) - 1000) * 1e-3f;
        m.tick = (uint8_t)rnd();
        oml_pack_pose(&m, &f);
    }
    oml_frame_encode(&f, out);
}

typedef struct {
    unsigned long long frames, delivered, bad_accepted, invalid_by_spec, missed_next;
} tally;

/* Feed a mutated frame (len bytes, original orig) then a valid one. */
static void run_case(oml_decoder *d, const uint8_t *m, size_t len, const uint8_t *orig,
                     const uint8_t next[OML_FRAME_SIZE], tally *t)
{
    size_t i;
    oml_frame f;
    int next_seen = 0;
    ++t->frames;
    for (i = 0; i < len + OML_FRAME_SIZE; ++i) {
        uint8_t b = i < len ? m[i] : next[i - len], enc[OML_FRAME_SIZE];
        if (!oml_decoder_push(d, b, &f)) continue;
        ++t->delivered;
        if (!valid_by_spec(&f)) ++t->invalid_by_spec;
        oml_frame_encode(&f, enc); /* compare wire bytes (the struct has padding) */
        if (i == len + OML_FRAME_SIZE - 1 && memcmp(enc, next, OML_FRAME_SIZE) == 0) {
            next_seen = 1;
        } else if (!orig || memcmp(enc, orig, OML_FRAME_SIZE) != 0) {
            /* any other frame delivered is a corrupted one accepted, unless its bytes are
             * the original's (a truncation or insertion can rebuild them exactly: a
             * frame cut before a final 0xFD, completed by the next frame's marker) */
            ++t->bad_accepted;
        }
    }
    if (!next_seen) ++t->missed_next;
}

static void flip(uint8_t *p, unsigned bit) { p[bit / 8] = (uint8_t)(p[bit / 8] ^ (1u << (bit % 8))); }

/* ---- class D: signed frames ------------------------------------------ */

#define N_D_KINDS 7
static const char *D_KIND[N_D_KINDS] = {"genuine", "wrong key", "other session", "replay",
                                        "unsigned", "bit flips", "arbitrary"};

typedef struct {
    unsigned long long sent[N_D_KINDS], accepted[N_D_KINDS];
    unsigned long long missed_next, unverified;
} tally_d;

/* A random valid frame signed by a. */
static void random_signed(oml_auth *a, uint16_t seq, uint64_t now, uint8_t out[OML_SIGNED_FRAME_SIZE])
{
    uint8_t plain[OML_FRAME_SIZE];
    oml_frame f;
    random_frame(seq, plain);
    oml_frame_decode(plain, &f);
    oml_frame_sign(a, &f, now, out);
}

static int push_all(oml_decoder *d, const uint8_t *m, size_t len, oml_frame *last)
{
    size_t i;
    int got = 0;
    for (i = 0; i < len; ++i)
        if (oml_decoder_push(d, m[i], last)) ++got;
    return got;
}

static int run_signed(unsigned long long n, tally_d *t)
{
    static const uint8_t nonce[OML_NONCE_SIZE] = {1, 2, 3, 4, 5, 6, 7, 8};
    static const uint8_t nonce2[OML_NONCE_SIZE] = {1, 2, 3, 4, 5, 6, 7, 9};
    uint8_t key[OML_KEY_SIZE], wrong[OML_KEY_SIZE], m[2 * OML_SIGNED_FRAME_SIZE];
    uint8_t next[OML_SIGNED_FRAME_SIZE], history[64][OML_SIGNED_FRAME_SIZE];
    oml_auth tx, rx, evil, other;
    oml_decoder d;
    oml_frame f;
    unsigned long long k;
    uint64_t clock = 1;
    uint16_t seq = 0;
    unsigned j, n_hist = 0;
    for (j = 0; j < OML_KEY_SIZE; ++j) key[j] = (uint8_t)rnd();
    memcpy(wrong, key, sizeof wrong);
    wrong[below(OML_KEY_SIZE)] ^= (uint8_t)(1u << below(8)); /* one bit off */
    oml_auth_init(&tx, key, sizeof key, 0);
    oml_auth_init(&rx, key, sizeof key, 1);
    oml_auth_init(&evil, wrong, sizeof wrong, 0);
    oml_auth_init(&other, key, sizeof key, 0);
    oml_auth_set_nonce(&tx, nonce);
    oml_auth_set_nonce(&rx, nonce);
    oml_auth_set_nonce(&evil, nonce);
    oml_auth_set_nonce(&other, nonce2);
    oml_decoder_init(&d);
    oml_decoder_set_auth(&d, &rx);
    for (k = 0; k < n; ++k) {
        unsigned kind = below(N_D_KINDS);
        size_t len = OML_SIGNED_FRAME_SIZE;
        int got;
        clock += 1 + below(5000); /* 10 us units */
        if (kind == 0) {
            random_signed(&tx, seq++, clock, m);
        } else if (kind == 1) {
            random_signed(&evil, seq++, clock + 1000000u, m); /* even from the future */
        } else if (kind == 2) {
            random_signed(&other, seq++, clock + 1000000u, m);
            /* handshake messages carry no nonce: they are valid in any session */
            if (!oml_type_in_session(m[2])) kind = 0xFF;
        } else if (kind == 3) {
            if (!n_hist) {
                random_signed(&tx, seq++, clock, history[0]);
                n_hist = 1;
                push_all(&d, history[0], OML_SIGNED_FRAME_SIZE, &f);
            }
            memcpy(m, history[below(n_hist)], OML_SIGNED_FRAME_SIZE);
            /* a replayed handshake message (PING, PONG, SESSION) is delivered by
             * design (its freshness is the token): replay session messages only */
            if (!oml_type_in_session(m[2])) kind = 0xFF;
        } else if (kind == 4) {
            random_frame(seq++, m);
            len = OML_FRAME_SIZE;
        } else {
            random_signed(&tx, seq++, clock, m);
            if (kind == 5) {
                unsigned bits[3], nb = 1 + below(3), i, a;
                for (i = 0; i < nb; ++i) {
                    int again;
                    do {
                        bits[i] = below(8 * OML_SIGNED_FRAME_SIZE);
                        for (again = 0, a = 0; a < i; ++a) again |= bits[a] == bits[i];
                    } while (again);
                    flip(m, bits[i]);
                }
            } else {
                unsigned how = below(3);
                if (how == 0) { /* overwrite 1..8 bytes after the header, fix up the CRC */
                    unsigned nb = 1 + below(8);
                    unsigned crc;
                    unsigned char extra;
                    for (j = 0; j < nb; ++j) /* a nonzero xor: each byte really changes */
                        m[3 + below(OML_SIGNED_CRC_OFFSET - 3)] ^= (uint8_t)(1u + below(255));
                    if (oml_type_known(m[2])) { /* a forger recomputes the CRC */
                        extra = oml_crc_extra(m[2]);
                        crc = bitwise_crc(m + 2, OML_SIGNED_CRC_OFFSET - 2, 0xFFFFu);
                        crc = bitwise_crc(&extra, 1, crc);
                        m[46] = (uint8_t)(crc & 0xFFu);
                        m[47] = (uint8_t)(crc >> 8);
                    }
                } else if (how == 1) { /* truncate */
                    len = 1 + below(OML_SIGNED_FRAME_SIZE - 1);
                } else { /* splice with another genuine frame's tail */
                    uint8_t b[OML_SIGNED_FRAME_SIZE];
                    unsigned cut = 5 + below(OML_SIGNED_FRAME_SIZE - 6);
                    random_signed(&tx, (uint16_t)(seq + 7u), clock, b);
                    memcpy(m + cut, b + cut, OML_SIGNED_FRAME_SIZE - cut);
                }
            }
        }
        if (kind == 0xFF) continue;
        ++t->sent[kind];
        got = push_all(&d, m, len, &f);
        if (got) {
            t->accepted[kind] += (unsigned long long)got;
            if (f.auth != OML_AUTH_VERIFIED) ++t->unverified;
        }
        if (kind == 0 && got == 1 && oml_type_in_session(m[2])) {
            memcpy(history[n_hist < 64 ? n_hist : below(64)], m, OML_SIGNED_FRAME_SIZE);
            if (n_hist < 64) ++n_hist;
        }
        clock += 1;
        random_signed(&tx, seq++, clock, next);
        if (push_all(&d, next, OML_SIGNED_FRAME_SIZE, &f) != 1 || f.auth != OML_AUTH_VERIFIED)
            ++t->missed_next;
        else if (oml_type_in_session(next[2])) {
            memcpy(history[n_hist < 64 ? n_hist : below(64)], next, OML_SIGNED_FRAME_SIZE);
            if (n_hist < 64) ++n_hist;
        }
    }
    printf("D signed, keyed decoder: %llu cases; decoder bad_signature %u, stale %u, unsigned %u, "
           "crc_errors %u, framing_errors %u\n",
           n, (unsigned)d.count.bad_signature, (unsigned)d.count.stale,
           (unsigned)d.count.unsigned_rejected, (unsigned)d.count.crc_errors,
           (unsigned)d.count.framing_errors);
    for (j = 0; j < N_D_KINDS; ++j)
        printf("  %-14s %llu sent, %llu accepted\n", D_KIND[j], t->sent[j], t->accepted[j]);
    printf("  %llu genuine frames missed after a case, %llu delivered unverified\n",
           t->missed_next, t->unverified);
    {
        int fail = t->accepted[0] != t->sent[0] || t->missed_next != 0 || t->unverified != 0;
        for (j = 1; j < N_D_KINDS; ++j) fail |= t->accepted[j] != 0;
        return fail;
    }
}

int main(int argc, char **argv)
{
    unsigned long long n = argc > 1 ? strtoull(argv[1], NULL, 10) : 1000000ull, k;
    oml_decoder d;
    tally A = {0, 0, 0, 0, 0}, B = {0, 0, 0, 0, 0}, C = {0, 0, 0, 0, 0};
    uint8_t orig[OML_FRAME_SIZE], next[OML_FRAME_SIZE], m[3 * OML_FRAME_SIZE];
    unsigned long long crc_fail_c;
    uint16_t seq = 0;
    double expected_c, rate_ok;
    unsigned long long by_kind[5] = {0, 0, 0, 0, 0};
    int fail = 0;
    rng_seed(argc > 2 ? strtoull(argv[2], NULL, 10) : 0u);

    /* A: random bytes */
    oml_decoder_init(&d);
    for (k = 0; k < n; ++k) {
        size_t i;
        int heavy = (int)(k & 1u);
        for (i = 0; i < OML_FRAME_SIZE; ++i) {
            unsigned r = below(8);
            m[i] = !heavy ? (uint8_t)rnd()
                 : r == 0 ? (uint8_t)OML_STX0 : r == 1 ? (uint8_t)OML_STX1
                 : r == 2 ? (uint8_t)TYPES[below(5)] : (uint8_t)rnd();
        }
        random_frame(seq++, next);
        run_case(&d, m, OML_FRAME_SIZE, NULL, next, &A);
    }
    printf("A random bytes:        %llu frames (%llu bytes), %llu delivered besides the valid "
           "frames, %llu invalid by spec, %llu valid frames missed (a valid frame held behind "
           "a false start and delivered late counts in both); decoder crc_errors %u, "
           "framing_errors %u\n",
           A.frames, A.frames * 2 * OML_FRAME_SIZE, A.bad_accepted, A.invalid_by_spec,
           A.missed_next, (unsigned)d.count.crc_errors, (unsigned)d.count.framing_errors);

    /* B: detectable corruption */
    oml_decoder_init(&d);
    for (k = 0; k < n; ++k) {
        unsigned kind = below(3), j;
        random_frame(seq++, orig);
        random_frame(seq++, next);
        memcpy(m, orig, OML_FRAME_SIZE);
        if (kind == 0) { /* 1..3 distinct bits */
            unsigned bits[3], nb = 1 + below(3), i;
            for (i = 0; i < nb; ++i) {
                int again;
                do {
                    bits[i] = below(8 * OML_FRAME_SIZE);
                    for (again = 0, j = 0; j < i; ++j) again |= bits[j] == bits[i];
                } while (again);
                flip(m, bits[i]);
            }
        } else { /* burst: first and last bit flipped, the ones between random */
            unsigned len = 2 + below(15), lo, hi, start;
            if (kind == 1) {
                lo = 3 * 8;
                hi = OML_CRC_OFFSET * 8;
            } else {
                lo = OML_CRC_OFFSET * 8;
                hi = OML_FRAME_SIZE * 8;
            }
            start = lo + below(hi - lo - len + 1);
            flip(m, start);
            flip(m, start + len - 1);
            for (j = 1; j + 1 < len; ++j)
                if (rnd() & 1u) flip(m, start + j);
        }
        run_case(&d, m, OML_FRAME_SIZE, orig, next, &B);
    }
    printf("B detectable errors:   %llu frames, %llu corrupted accepted, %llu valid frames "
           "missed; decoder crc_errors %u, framing_errors %u\n",
           B.frames, B.bad_accepted, B.missed_next, (unsigned)d.count.crc_errors,
           (unsigned)d.count.framing_errors);

    /* C: arbitrary corruption */
    oml_decoder_init(&d);
    for (k = 0; k < n; ++k) {
        unsigned kind = below(5), j;
        size_t len = OML_FRAME_SIZE;
        random_frame(seq++, orig);
        random_frame(seq++, next);
        memcpy(m, orig, OML_FRAME_SIZE);
        if (kind == 0) { /* overwrite 1..8 random bytes after the header */
            unsigned nb = 1 + below(8);
            for (j = 0; j < nb; ++j) m[3 + below(OML_FRAME_SIZE - 3)] = (uint8_t)rnd();
        } else if (kind == 1) { /* truncate */
            len = 1 + below(OML_FRAME_SIZE - 1);
        } else if (kind == 2) { /* delete 1..3 bytes */
            unsigned nd = 1 + below(3), at = 3 + below(OML_FRAME_SIZE - 3 - nd);
            memmove(m + at, m + at + nd, OML_FRAME_SIZE - at - nd);
            len = OML_FRAME_SIZE - nd;
        } else if (kind == 3) { /* insert 1..3 bytes */
            unsigned ni = 1 + below(3), at = 3 + below(OML_FRAME_SIZE - 3);
            memmove(m + at + ni, m + at, OML_FRAME_SIZE - at);
            for (j = 0; j < ni; ++j) m[at + j] = (uint8_t)rnd();
            len = OML_FRAME_SIZE + ni;
        } else { /* head of this frame, tail of another */
            uint8_t other[OML_FRAME_SIZE];
            unsigned cut = 5 + below(OML_FRAME_SIZE - 6); /* from the seq on: a real mix */
            random_frame((uint16_t)(seq + 7u), other); /* another seq: a real mix-up */
            memcpy(m + cut, other + cut, OML_FRAME_SIZE - cut);
        }
        {
            unsigned long long before = C.bad_accepted;
            run_case(&d, m, len, orig, next, &C);
            by_kind[kind] += C.bad_accepted - before;
        }
    }
    crc_fail_c = d.count.crc_errors;
    expected_c = (double)crc_fail_c / 65536.0;
    rate_ok = (double)C.bad_accepted <= 3.0 * expected_c + 10.0;
    printf("C arbitrary errors:    %llu frames, %llu corrupted accepted (CRC-16 residue: expect "
           "~%.1f = %llu CRC checks / 2^16), %llu invalid by spec, %llu valid frames missed, "
           "%u rejected for payload\n",
           C.frames, C.bad_accepted, expected_c, crc_fail_c, C.invalid_by_spec, C.missed_next,
           (unsigned)d.count.invalid);

    printf("  accepted by kind: overwrite %llu, truncate %llu, delete %llu, insert %llu, "
           "splice %llu\n", by_kind[0], by_kind[1], by_kind[2], by_kind[3], by_kind[4]);
    fail |= A.invalid_by_spec != 0 || A.missed_next > A.bad_accepted; /* only a chance frame may hide one */
    fail |= B.bad_accepted != 0 || B.missed_next != 0;
    fail |= C.invalid_by_spec != 0 || !rate_ok;
    {
        tally_d D;
        memset(&D, 0, sizeof D);
        fail |= run_signed(n, &D);
    }
    printf("fuzz_link: %llu frames in total: %s\n", A.frames + B.frames + C.frames + n,
           fail ? "FAILED" : "ok");
    return fail;
}
