/*
 * link_key.c - hal_link_key() of the cross-built boards (mps2, stm32f405): the key
 * compiled in from a generated header (`make firmware-qemu KEY=FILE` or
 * `make firmware BOARD=stm32f405 KEY=FILE` writes fw_link_key.h and defines
 * FW_HAVE_LINK_KEY); without it the board has no key (an unauthenticated link,
 * only in an image built -DFW_INSECURE: docs/protocol.md sec. 9).
 */
#include <stdint.h>

#include "omnimpc_fw/hal.h"

#if !defined(FW_HAVE_LINK_KEY) && !defined(FW_INSECURE)
#error "no link key: build with KEY=FILE (FW_HAVE_LINK_KEY), or -DFW_INSECURE for an unauthenticated image (docs/protocol.md sec. 9)"
#endif
#ifdef FW_HAVE_LINK_KEY
#include "fw_link_key.h" /* FW_LINK_KEY_BYTES: 32 initialisers, generated at build time */
static const uint8_t g_link_key[32] = {FW_LINK_KEY_BYTES};
#endif

int hal_link_key(uint8_t key[32])
{
#ifdef FW_HAVE_LINK_KEY
    unsigned i;
    for (i = 0; i < 32u; i++)
        key[i] = g_link_key[i];
    return 1;
#else
    (void)key;
    return 0;
#endif
}
