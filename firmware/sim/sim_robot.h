/*
 * sim_robot.h - the simulation HAL's hardware: H-bridges, motors, wheels and
 * encoders of the simulated robot (omc_plant, the experiments' robot of
 * src/omnimpc/experiments/setup.py: Table I, stick-slip, armature dynamics,
 * 38 912-count encoders) driven by PWM duty and direction pins as a board
 * drives them.  Time is given by the board: the plant is integrated up to
 * each event (a PWM change, a tick) with the voltages held in between, so a
 * command applied on arrival drives the plant from its arrival on.
 * No globals: a board holds one sim_robot.
 */
#ifndef OMNIMPC_SIM_ROBOT_H
#define OMNIMPC_SIM_ROBOT_H

#include <stdint.h>

#include "omc_plant.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    omc_plant plant;
    uint64_t t_us;          /* time the plant has been integrated to [us] */
    uint16_t duty[3];
    uint8_t reverse[3];
    double u[3];            /* motor voltages from duty and direction [V] */
    uint16_t supply_mV, pwm_top;
    float pose[3], twist[3];/* latched at the last tick */
} sim_robot;

/* The experiments' robot at the origin, at rest, motors off. */
int sim_robot_init(sim_robot *s, uint16_t supply_mV, uint16_t pwm_top);
/* Integrate the plant to t_us with the present voltages (no-op if t_us <= now). */
void sim_robot_advance(sim_robot *s, uint64_t t_us);
void sim_robot_pwm(sim_robot *s, unsigned ch, uint16_t duty, uint64_t t_us);
void sim_robot_dir(sim_robot *s, unsigned ch, unsigned reverse, uint64_t t_us);
/* The encoder's 16-bit hardware counter: cumulative counts mod 2^16. */
uint16_t sim_robot_encoder(const sim_robot *s, unsigned ch);
/* Latch the true pose and twist (the board does it at each tick). */
void sim_robot_latch(sim_robot *s);

#ifdef __cplusplus
}
#endif
#endif
