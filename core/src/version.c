#include "omnimpc/omnimpc.h"

const char *omnimpc_version(void) { return OMNIMPC_VERSION; }
