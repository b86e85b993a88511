/*
 * sim_robot.c - see sim_robot.h.
 */
#include "sim_robot.h"

static void voltages(sim_robot *s, unsigned ch)
{
    /* an H-bridge's mean output: duty / top x supply, signed by the direction */
    double v = ((double)s->duty[ch] * (double)s->supply_mV / (double)s->pwm_top) / 1000.0;
    s->u[ch] = s->reverse[ch] ? -v : v;
}

int sim_robot_init(sim_robot *s, uint16_t supply_mV, uint16_t pwm_top)
{
    omc_plant_params p;
    omc_plant_config c;
    unsigned i;
    omc_plant_params_table1(&p);
    omc_plant_config_default(&c);
    c.electrical = 1;                 /* experiments/setup.py ROBOT */
    c.encoder_cpr = 512u * 4u * 19u;
    s->t_us = 0;
    s->supply_mV = supply_mV;
    s->pwm_top = pwm_top ? pwm_top : 1u;
    for (i = 0; i < 3; i++) {
        s->duty[i] = 0;
        s->reverse[i] = 0;
        s->u[i] = 0.0;
        s->pose[i] = 0.0f;
        s->twist[i] = 0.0f;
    }
    return omc_plant_init(&s->plant, &p, &c);
}

void sim_robot_advance(sim_robot *s, uint64_t t_us)
{
    if (t_us <= s->t_us)
        return;
    (void)omc_plant_step(&s->plant, s->u, (double)(t_us - s->t_us) / 1e6, 0);
    s->t_us = t_us;
}

void sim_robot_pwm(sim_robot *s, unsigned ch, uint16_t duty, uint64_t t_us)
{
    if (ch > 2u)
        return;
    sim_robot_advance(s, t_us);
    s->duty[ch] = duty > s->pwm_top ? s->pwm_top : duty;
    voltages(s, ch);
}

void sim_robot_dir(sim_robot *s, unsigned ch, unsigned reverse, uint64_t t_us)
{
    if (ch > 2u)
        return;
    sim_robot_advance(s, t_us);
    s->reverse[ch] = (uint8_t)(reverse != 0u);
    voltages(s, ch);
}

uint16_t sim_robot_encoder(const sim_robot *s, unsigned ch)
{
    int64_t counts[3];
    if (ch > 2u)
        return 0;
    omc_plant_counts(&s->plant, counts);
    return (uint16_t)((uint64_t)counts[ch] & 0xFFFFu);
}

void sim_robot_latch(sim_robot *s)
{
    unsigned i;
    for (i = 0; i < 3; i++) {
        s->pose[i] = (float)s->plant.pose[i];
        s->twist[i] = (float)s->plant.x[i];
    }
}
