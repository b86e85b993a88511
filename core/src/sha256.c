/* sha256.c - SHA-256 (FIPS 180-4, section 6.2) and HMAC-SHA256 (RFC 2104);
 * see omnimpc/sha256.h. */
#include "omnimpc/sha256.h"

#include <string.h>

/* FIPS 180-4 section 4.2.2: the first 32 bits of the fractional parts of the
 * cube roots of the first 64 primes. */
static const uint32_t K[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u,
    0xab1c5ed5u, 0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu,
    0x9bdc06a7u, 0xc19bf174u, 0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu,
    0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau, 0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u,
    0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u, 0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu,
    0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u, 0xa2bfe8a1u, 0xa81a664bu,
    0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u, 0x19a4c116u,
    0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u,
    0xc67178f2u};

#define ROTR(x, n) (((x) >> (n)) | ((x) << (32 - (n))))

static void compress(uint32_t h[8], const uint8_t p[64])
{
    uint32_t w[64], a, b, c, d, e, f, g, hh, t1, t2;
    int i;
    for (i = 0; i < 16; ++i)
        w[i] = ((uint32_t)p[4 * i] << 24) | ((uint32_t)p[4 * i + 1] << 16) |
               ((uint32_t)p[4 * i + 2] << 8) | (uint32_t)p[4 * i + 3];
    for (i = 16; i < 64; ++i) {
        uint32_t s0 = ROTR(w[i - 15], 7) ^ ROTR(w[i - 15], 18) ^ (w[i - 15] >> 3);
        uint32_t s1 = ROTR(w[i - 2], 17) ^ ROTR(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    a = h[0]; b = h[1]; c = h[2]; d = h[3]; e = h[4]; f = h[5]; g = h[6]; hh = h[7];
    for (i = 0; i < 64; ++i) {
        t1 = hh + (ROTR(e, 6) ^ ROTR(e, 11) ^ ROTR(e, 25)) + ((e & f) ^ (~e & g)) + K[i] + w[i];
        t2 = (ROTR(a, 2) ^ ROTR(a, 13) ^ ROTR(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        hh = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
    }
    h[0] += a; h[1] += b; h[2] += c; h[3] += d; h[4] += e; h[5] += f; h[6] += g; h[7] += hh;
}

void oml_sha256_init(oml_sha256_ctx *s)
{
    /* FIPS 180-4 section 5.3.3 */
    static const uint32_t H0[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    if (!s) return;
    memcpy(s->h, H0, sizeof H0);
    s->n_bytes = 0;
    s->n_buf = 0;
}

void oml_sha256_update(oml_sha256_ctx *s, const uint8_t *data, size_t n)
{
    if (!s || (!data && n)) return;
    s->n_bytes += (uint64_t)n;
    if (s->n_buf) {
        size_t take = 64u - s->n_buf;
        if (take > n) take = n;
        memcpy(s->buf + s->n_buf, data, take);
        s->n_buf += (uint32_t)take;
        data += take;
        n -= take;
        if (s->n_buf < 64u) return;
        compress(s->h, s->buf);
        s->n_buf = 0;
    }
    while (n >= 64u) {
        compress(s->h, data);
        data += 64;
        n -= 64u;
    }
    if (n) {
        memcpy(s->buf, data, n);
        s->n_buf = (uint32_t)n;
    }
}

void oml_sha256_final(oml_sha256_ctx *s, uint8_t out[32])
{
    /* FIPS 180-4 section 5.1.1: 0x80, zeros to 56 mod 64, the length in bits (64-bit BE) */
    uint64_t bits;
    int i;
    if (!s || !out) return;
    bits = s->n_bytes * 8u;
    s->buf[s->n_buf++] = 0x80u;
    if (s->n_buf > 56u) {
        memset(s->buf + s->n_buf, 0, 64u - s->n_buf);
        compress(s->h, s->buf);
        s->n_buf = 0;
    }
    memset(s->buf + s->n_buf, 0, 56u - s->n_buf);
    for (i = 0; i < 8; ++i) s->buf[56 + i] = (uint8_t)(bits >> (56 - 8 * i));
    compress(s->h, s->buf);
    for (i = 0; i < 8; ++i) {
        out[4 * i] = (uint8_t)(s->h[i] >> 24);
        out[4 * i + 1] = (uint8_t)(s->h[i] >> 16);
        out[4 * i + 2] = (uint8_t)(s->h[i] >> 8);
        out[4 * i + 3] = (uint8_t)s->h[i];
    }
    oml_wipe(s, sizeof *s);
}

void oml_sha256(const uint8_t *data, size_t n, uint8_t out[32])
{
    oml_sha256_ctx s;
    oml_sha256_init(&s);
    oml_sha256_update(&s, data, n);
    oml_sha256_final(&s, out);
}

void oml_hmac_sha256_key(oml_hmac_key *k, const uint8_t *key, size_t key_len)
{
    /* RFC 2104 section 2: K padded to B = 64 bytes (hashed first if longer) */
    uint8_t kb[64], pad[64];
    size_t i;
    if (!k) return;
    memset(kb, 0, sizeof kb);
    if (key_len > 64u)
        oml_sha256(key, key_len, kb);
    else if (key && key_len)
        memcpy(kb, key, key_len);
    for (i = 0; i < 64u; ++i) pad[i] = (uint8_t)(kb[i] ^ 0x36u);
    oml_sha256_init(&k->inner);
    oml_sha256_update(&k->inner, pad, 64);
    for (i = 0; i < 64u; ++i) pad[i] = (uint8_t)(kb[i] ^ 0x5Cu);
    oml_sha256_init(&k->outer);
    oml_sha256_update(&k->outer, pad, 64);
    oml_wipe(kb, sizeof kb);
    oml_wipe(pad, sizeof pad);
}

void oml_hmac_sha256_msg(const oml_hmac_key *k, const uint8_t *data, size_t n, uint8_t out[32])
{
    oml_sha256_ctx s;
    uint8_t inner[32];
    if (!k || !out) return;
    s = k->inner;
    oml_sha256_update(&s, data, n);
    oml_sha256_final(&s, inner);
    s = k->outer;
    oml_sha256_update(&s, inner, sizeof inner);
    oml_sha256_final(&s, out);
    oml_wipe(inner, sizeof inner);
}

void oml_hmac_sha256(const uint8_t *key, size_t key_len, const uint8_t *data, size_t n,
                     uint8_t out[32])
{
    oml_hmac_key k;
    oml_hmac_sha256_key(&k, key, key_len);
    oml_hmac_sha256_msg(&k, data, n, out);
    oml_wipe(&k, sizeof k);
}

int oml_ct_equal(const uint8_t *a, const uint8_t *b, size_t n)
{
    /* no early exit: the differences are or-ed together */
    uint32_t diff = 0;
    size_t i;
    if (!a || !b) return 0;
    for (i = 0; i < n; ++i) diff |= (uint32_t)(a[i] ^ b[i]);
    return (int)(1u & ((diff - 1u) >> 8));
}

void oml_wipe(void *p, size_t n)
{
    volatile uint8_t *v = (volatile uint8_t *)p;
    size_t i;
    if (!p) return;
    for (i = 0; i < n; ++i) v[i] = 0;
}
