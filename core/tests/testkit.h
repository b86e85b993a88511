/* testkit.h - what every C test of the core shares: CHECK with counters and
 * a seeded xorshift64* generator.  Header-only (static inline), C99. */
#ifndef OMNIMPC_TESTKIT_H
#define OMNIMPC_TESTKIT_H

#include <stdio.h>

#ifndef TESTKIT_NO_CHECK /* programs without CHECK (the fuzzer) define this */
static int n_checks = 0, n_failed = 0;

#define CHECK(cond)                                                           \
    do {                                                                      \
        ++n_checks;                                                           \
        if (!(cond)) {                                                        \
            ++n_failed;                                                       \
            printf("%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);   \
        }                                                                     \
    } while (0)
#endif

static unsigned long long rng_s = 0x9E3779B97F4A7C15ull;

static inline void rng_seed(unsigned long long seed) { rng_s = seed * 0x9E3779B97F4A7C15ull + 1u; }

static inline unsigned long long rng_next(void) /* xorshift64* */
{
    rng_s ^= rng_s >> 12;
    rng_s ^= rng_s << 25;
    rng_s ^= rng_s >> 27;
    return rng_s * 2685821657736338717ull;
}

static inline double urand(void) /* [0, 1) */
{
    return (double)(rng_next() >> 11) * (1.0 / 9007199254740992.0);
}

static inline double uni(double a, double b) { return a + (b - a) * urand(); }

static inline unsigned rnd(void) { return (unsigned)(rng_next() >> 32); } /* 32 bits */

static inline unsigned below(unsigned n) { return rnd() % n; }

/* Bitwise CRC-16/MCRF4XX from its definition (reflected 0x1021 = 0x8408, init
 * 0xFFFF): the independent reference for link.c's table-free CRC. */
static inline unsigned bitwise_crc(const unsigned char *p, size_t n, unsigned crc)
{
    size_t i;
    int k;
    for (i = 0; i < n; ++i) {
        crc ^= p[i];
        for (k = 0; k < 8; ++k) crc = (crc & 1u) ? (crc >> 1) ^ 0x8408u : crc >> 1;
    }
    return crc & 0xFFFFu;
}

#endif
