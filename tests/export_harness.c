/*
 * export_harness.c - runs an exported controller (omnimpc export) on steps
 * read from stdin, for tests/test_export.py: a line "N", then N lines of
 * x (3 values) and xbar (PREFIX_XBAR_LEN values); prints "status u1 u2 u3"
 * per step (%.17g).  Host only (stdio); the controller itself uses none.
 */
#include <stdio.h>

#include "omnimpc_robot.h"

int main(void)
{
    double x[3], xbar[OMNIMPC_ROBOT_XBAR_LEN], u[3];
    long n, k;
    int i, err = omnimpc_robot_setup();
    if (err != 0) {
        fprintf(stderr, "setup failed: %d\n", err);
        return 1;
    }
    if (scanf("%ld", &n) != 1) return 2;
    for (k = 0; k < n; ++k) {
        int status;
        for (i = 0; i < 3; ++i)
            if (scanf("%lf", &x[i]) != 1) return 2;
        for (i = 0; i < OMNIMPC_ROBOT_XBAR_LEN; ++i)
            if (scanf("%lf", &xbar[i]) != 1) return 2;
        status = omnimpc_robot_step(x, xbar, u);
        printf("%d %.17g %.17g %.17g\n", status, u[0], u[1], u[2]);
    }
    return 0;
}
