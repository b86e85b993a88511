/*
 * sha256.h - SHA-256 (FIPS 180-4) and HMAC-SHA256 (RFC 2104) for the signed
 * robot link (docs/protocol.md, "Signed frames").  C99, no allocation, no
 * printing, no global state; the robot's firmware compiles it with link.c.
 *
 * Checked against the FIPS 180-4 example vectors and the RFC 4231 HMAC test
 * cases (core/tests/test_sha256.c) and against Python's hashlib/hmac on
 * random inputs (tests/test_link_auth.py).
 */
#ifndef OMNIMPC_SHA256_H
#define OMNIMPC_SHA256_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define OML_SHA256_BLOCK 64
#define OML_SHA256_DIGEST 32

typedef struct {
    uint32_t h[8];            /* chaining value */
    uint64_t n_bytes;         /* message bytes absorbed so far */
    uint8_t buf[64];          /* a partial block */
    uint32_t n_buf;           /* bytes held in buf */
} oml_sha256_ctx;

void oml_sha256_init(oml_sha256_ctx *s);
void oml_sha256_update(oml_sha256_ctx *s, const uint8_t *data, size_t n);
void oml_sha256_final(oml_sha256_ctx *s, uint8_t out[32]);
/* one call: out = SHA-256(data[0..n)) */
void oml_sha256(const uint8_t *data, size_t n, uint8_t out[32]);

/* HMAC-SHA256 with the key's inner and outer states precomputed
 * (RFC 2104 section 4: the two hashes of the padded key are done once per
 * key, so a short message costs two compressions plus its own blocks). */
typedef struct {
    oml_sha256_ctx inner;         /* after absorbing key ^ ipad */
    oml_sha256_ctx outer;         /* after absorbing key ^ opad */
} oml_hmac_key;

/* Any key length (a key longer than 64 bytes is hashed first, RFC 2104). */
void oml_hmac_sha256_key(oml_hmac_key *k, const uint8_t *key, size_t key_len);
/* out = HMAC-SHA256(key, data[0..n)) */
void oml_hmac_sha256_msg(const oml_hmac_key *k, const uint8_t *data, size_t n,
                         uint8_t out[32]);
void oml_hmac_sha256(const uint8_t *key, size_t key_len, const uint8_t *data, size_t n,
                     uint8_t out[32]);

/* 1 if a[0..n) == b[0..n), else 0; the time taken depends on n only. */
int oml_ct_equal(const uint8_t *a, const uint8_t *b, size_t n);

/* Overwrite n bytes with zeros in a way the compiler does not drop. */
void oml_wipe(void *p, size_t n);

#ifdef __cplusplus
}
#endif

#endif
