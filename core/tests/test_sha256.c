/*
 * test_sha256.c - SHA-256 and HMAC-SHA256 (omnimpc/sha256.h) against
 * published vectors, none of them produced by this code:
 *
 *   - FIPS 180-4 / NIST "Cryptographic Standards and Guidelines, Examples
 *     with Intermediate Values", SHA-256: "abc" (one block) and
 *     "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq" (two
 *     blocks), plus the NIST SHAVS values for the empty message and for one
 *     million 'a';
 *   - RFC 4231 section 4, HMAC-SHA256 test cases 1 to 7 (test case 5 is
 *     truncated to 128 bits, as published).
 */
#include "omnimpc/sha256.h"

#include <stdio.h>
#include <string.h>

#include "testkit.h"

static int hex_is(const uint8_t *got, size_t n, const char *hex)
{
    size_t i;
    char buf[3];
    if (strlen(hex) != 2 * n) return 0;
    for (i = 0; i < n; ++i) {
        snprintf(buf, sizeof buf, "%02x", got[i]);
        if (buf[0] != hex[2 * i] || buf[1] != hex[2 * i + 1]) return 0;
    }
    return 1;
}

static void sha(const char *msg, const char *want)
{
    uint8_t out[32];
    oml_sha256((const uint8_t *)msg, strlen(msg), out);
    CHECK(hex_is(out, 32, want));
}

static void test_fips_180_4(void)
{
    sha("abc", "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    sha("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq",
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    sha("", "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
}

static void test_million_a_in_pieces(void)
{
    /* 10^6 'a' fed in pieces of varying size: the buffering is exercised too */
    oml_sha256_ctx s;
    uint8_t chunk[1100], out[32]; /* pieces of 1..1059 bytes */
    size_t done = 0, step = 1;
    memset(chunk, 'a', sizeof chunk);
    oml_sha256_init(&s);
    while (done < 1000000u) {
        size_t n = step;
        if (n > 1000000u - done) n = 1000000u - done;
        oml_sha256_update(&s, chunk, n);
        done += n;
        step = step % 997u + 63u;
    }
    oml_sha256_final(&s, out);
    CHECK(hex_is(out, 32, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"));
}

static void hmac_case(const uint8_t *key, size_t key_len, const uint8_t *data, size_t n,
                      const char *want, size_t want_bytes)
{
    uint8_t out[32];
    oml_hmac_key k;
    oml_hmac_sha256(key, key_len, data, n, out);
    CHECK(hex_is(out, want_bytes, want));
    oml_hmac_sha256_key(&k, key, key_len); /* the precomputed-key path gives the same */
    memset(out, 0, sizeof out);
    oml_hmac_sha256_msg(&k, data, n, out);
    CHECK(hex_is(out, want_bytes, want));
}

static void test_rfc_4231(void)
{
    uint8_t key[131], data[152];
    size_t i;
    /* 4.2 test case 1 */
    memset(key, 0x0b, 20);
    hmac_case(key, 20, (const uint8_t *)"Hi There", 8,
              "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7", 32);
    /* 4.3 test case 2: a key shorter than the output */
    hmac_case((const uint8_t *)"Jefe", 4, (const uint8_t *)"what do ya want for nothing?", 28,
              "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843", 32);
    /* 4.4 test case 3 */
    memset(key, 0xaa, 20);
    memset(data, 0xdd, 50);
    hmac_case(key, 20, data, 50,
              "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe", 32);
    /* 4.5 test case 4 */
    for (i = 0; i < 25; ++i) key[i] = (uint8_t)(i + 1);
    memset(data, 0xcd, 50);
    hmac_case(key, 25, data, 50,
              "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b", 32);
    /* 4.6 test case 5: truncation to 128 bits */
    memset(key, 0x0c, 20);
    hmac_case(key, 20, (const uint8_t *)"Test With Truncation", 20,
              "a3b6167473100ee06e0c796c2955552b", 16);
    /* 4.7 test case 6: a key longer than the block is hashed first */
    memset(key, 0xaa, 131);
    hmac_case(key, 131, (const uint8_t *)"Test Using Larger Than Block-Size Key - Hash Key First",
              54, "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54", 32);
    /* 4.8 test case 7: and data longer than a block */
    {
        const char *m = "This is a test using a larger than block-size key and a larger than "
                        "block-size data. The key needs to be hashed before being used by the "
                        "HMAC algorithm.";
        hmac_case(key, 131, (const uint8_t *)m, strlen(m),
                  "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2", 32);
    }
}

static void test_ct_equal(void)
{
    uint8_t a[8] = {1, 2, 3, 4, 5, 6, 7, 8}, b[8];
    int i, bit;
    memcpy(b, a, sizeof a);
    CHECK(oml_ct_equal(a, b, 8) == 1);
    CHECK(oml_ct_equal(a, b, 0) == 1);
    for (i = 0; i < 8; ++i)
        for (bit = 0; bit < 8; ++bit) {
            b[i] = (uint8_t)(b[i] ^ (1u << bit));
            CHECK(oml_ct_equal(a, b, 8) == 0);
            b[i] = a[i];
        }
    CHECK(oml_ct_equal(a, NULL, 8) == 0);
}

int main(void)
{
    test_fips_180_4();
    test_million_a_in_pieces();
    test_rfc_4231();
    test_ct_equal();
    printf("test_sha256: %d checks, %d failed\n", n_checks, n_failed);
    return n_failed != 0;
}
