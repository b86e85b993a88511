/* omnimpc.h - the C99 core of omnimpc: one include for firmware and binding. */
#ifndef OMNIMPC_H
#define OMNIMPC_H

/* The project's one version: pyproject.toml reads OMNIMPC_VERSION from this
 * file (scikit-build-core's regex provider), the binding exports it, and a
 * test checks it is MAJOR.MINOR.PATCH. */
#define OMNIMPC_VERSION "0.1.0"
#define OMNIMPC_VERSION_MAJOR 0
#define OMNIMPC_VERSION_MINOR 1
#define OMNIMPC_VERSION_PATCH 0

#include "omnimpc/boxqp.h"
#include "omnimpc/mpc.h"

#ifdef __cplusplus
extern "C" {
#endif

/* "major.minor.patch" of the core, for checking binding and library agree. */
const char *omnimpc_version(void);

#ifdef __cplusplus
}
#endif

#endif
