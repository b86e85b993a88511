/* omnimpc_robot.h - a stand-in for an exported controller (omnimpc export) in
 * test_fw_onboard.c: the same API, recording what the firmware passes. */
#ifndef OMNIMPC_ROBOT_H
#define OMNIMPC_ROBOT_H
#define OMNIMPC_ROBOT_HP 3
#define OMNIMPC_ROBOT_HU 3
#define OMNIMPC_ROBOT_XBAR_LEN 9
int omnimpc_robot_setup(void);
int omnimpc_robot_step(const double x[3], const double xbar[], double u[3]);
int omnimpc_robot_step_again(const double x[3], const double xbar[], double u[3]);
void omnimpc_robot_reset(void);
void omnimpc_robot_body_twist(const double omega[3], double x[3]);
#endif
