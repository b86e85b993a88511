#include "omnimpc/omnimpc.h"

#define OMNIMPC_STR2(x) #x
#define OMNIMPC_STR(x) OMNIMPC_STR2(x)

const char *omnimpc_version(void)
{
    return OMNIMPC_STR(OMNIMPC_VERSION_MAJOR) "." OMNIMPC_STR(OMNIMPC_VERSION_MINOR) "."
        OMNIMPC_STR(OMNIMPC_VERSION_PATCH);
}
