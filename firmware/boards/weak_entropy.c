/*
 * weak_entropy.c - hal_random() of the emulated boards (mps2-an386, mps2-an500 and the
 * netduinoplus2 image of the STM32F405 HAL, whose QEMU model has no RNG): a WEAK
 * fallback from timer jitter; never for a real robot (README.md, "Bring-up").
 */
#include <stddef.h>
#include <stdint.h>

#include "omnimpc/sha256.h"
#include "omnimpc_fw/hal.h"

#include "armv7m_regs.h"

/* WEAK entropy, for the emulated boards only: the SysTick counter, free-running
 * at the core clock, sampled after busy loops whose lengths depend on what was
 * sampled so far, 64 samples hashed with SHA-256.  Under QEMU the counter
 * follows the host's clock, so each start gets another nonce; on real silicon
 * the same code after a reset is nearly deterministic.  A real board must read
 * its TRNG instead (boards/stm32f405/hal_stm32f405.c; README.md, "Bring-up"). */
void hal_random(uint8_t *buf, size_t n)
{
    oml_sha256_ctx h;
    uint8_t d[OML_SHA256_DIGEST], sample[4];
    uint32_t csr = SYST_CSR, rvr = SYST_RVR, spin = 0;
    unsigned i, j;
    size_t k = 0;
    if (!(csr & 1u)) { /* not started yet: free-running, no interrupt */
        SYST_RVR = 0x00FFFFFFu;
        SYST_CVR = 0;
        SYST_CSR = 0x5u;
    }
    oml_sha256_init(&h);
    for (i = 0; i < 64u; i++) {
        volatile uint32_t sink = 0;
        for (j = 0; j < 64u + (spin & 0xFFu); j++)
            sink += SYST_CVR;
        spin = spin * 1664525u + SYST_CVR + sink;
        sample[0] = (uint8_t)spin;
        sample[1] = (uint8_t)(spin >> 8);
        sample[2] = (uint8_t)(spin >> 16);
        sample[3] = (uint8_t)(spin >> 24);
        oml_sha256_update(&h, sample, sizeof sample);
    }
    oml_sha256_final(&h, d);
    while (k < n) { /* more than 32 bytes: hash the digest again */
        for (i = 0; i < OML_SHA256_DIGEST && k < n; i++)
            buf[k++] = d[i];
        oml_sha256(d, sizeof d, d);
    }
    oml_wipe(d, sizeof d);
    if (!(csr & 1u)) { /* as it was: hal_tick_start sets it up */
        SYST_CSR = csr;
        SYST_RVR = rvr;
    }
}
