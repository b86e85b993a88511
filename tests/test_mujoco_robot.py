"""The MuJoCo robot (omnimpc.mujoco_robot), checked against independent references.

``mujoco`` is in the test extra; the module skips only where it is not installed.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from omnimpc import InputError, ParameterError
from omnimpc.model import continuous_model, wheel_speeds
from omnimpc.params import TABLE_I, wheel_matrix
from omnimpc.plant import Measurement, Plant

mujoco = pytest.importorskip("mujoco")

from omnimpc import mujoco_robot as mr  # noqa: E402
from omnimpc.mujoco_robot import (  # noqa: E402
    MuJoCoConfig,
    MuJoCoPlant,
    effective_mass_matrix,
    robot_mjcf,
    volts_to_wheel_torque,
    wheel_friction_truth,
    wheel_torque_to_volts,
)

FRICTIONLESS = dict(wheel_breakaway_V=0.0, wheel_viscous=0.0)
P0 = TABLE_I.replace(B_v=0.0, B_vn=0.0, B_w=0.0, C_v=0.0, C_vn=0.0, C_w=0.0,
                     Cs_v=0.0, Cs_vn=0.0, Cs_w=0.0)


def _run(plant, u, seconds, T=None):
    T = plant.params.T_s if T is None else T
    ts, xs = [0.0], [plant.state]
    for _ in range(int(round(seconds / T))):
        plant.step(u, T)
        ts.append(plant.t)
        xs.append(plant.state)
    return np.array(ts), np.array(xs)


def _tau63(t, y):
    """Time to 63.2 % of the final value (linear interpolation)."""
    f = y / y[-1]
    lvl = 1.0 - math.exp(-1.0)
    k = int(np.argmax(f >= lvl))
    return t[k - 1] + (lvl - f[k - 1]) / (f[k] - f[k - 1]) * (t[k] - t[k - 1])


# -- the model --------------------------------------------------------------

def test_whole_robot_has_table_I_mass_yaw_inertia_and_centred_com():
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    m, d = plant.model, plant.data
    plant.reset()
    mass = float(m.body_mass[1:].sum())
    assert mass == pytest.approx(TABLE_I.M, rel=1e-9)
    # yaw inertia about the vertical through P, summed body by body
    P = d.xpos[plant._chassis]
    Izz = 0.0
    com = np.zeros(3)
    for bid in range(1, m.nbody):
        R = d.ximat[bid].reshape(3, 3)
        I_world = R @ np.diag(m.body_inertia[bid]) @ R.T
        rel = d.xipos[bid] - P
        Izz += m.body_mass[bid] * (rel[0] ** 2 + rel[1] ** 2) + I_world[2, 2]
        com += m.body_mass[bid] * d.xipos[bid]
    assert Izz == pytest.approx(TABLE_I.I_n, rel=1e-3)  # settled tilt < 0.01 deg
    com /= mass
    assert np.hypot(*(com - P)[:2]) < 1e-6
    assert com[2] < 0.6 * TABLE_I.r  # low CoM: cannot tip (module docstring)


def test_wheel_layout_matches_wheel_matrix():
    G = wheel_matrix(TABLE_I.b, TABLE_I.delta)
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    d, m = plant.data, plant.model
    for i in range(3):
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"wheel{i + 1}")
        p = d.xpos[bid] - d.xpos[plant._chassis]
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"wheel{i + 1}")
        axis = d.xaxis[jid]
        assert np.hypot(p[0], p[1]) == pytest.approx(TABLE_I.b, abs=1e-6)
        # rolling without slip at the bottom: the centre moves by omega * (axis x z) * r
        d_roll = np.cross(axis, [0.0, 0.0, 1.0])
        assert d_roll[:2] == pytest.approx(G[:2, i], abs=1e-4)
        assert p[0] * d_roll[1] - p[1] * d_roll[0] == pytest.approx(G[2, i], abs=1e-5)


def test_motors_are_eq_11_with_the_gains_of_the_model():
    from omnimpc.model import drive_gains

    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    m = plant.model
    k_u, k_d = drive_gains(TABLE_I)
    r = TABLE_I.r
    for a in range(3):
        assert m.actuator_gainprm[a, 0] * 1.0 / r == pytest.approx(k_u, rel=1e-9)  # f per volt
        assert -m.actuator_biasprm[a, 2] / r**2 == pytest.approx(k_d, rel=1e-9)
        assert m.actuator_biasprm[a, 0] == 0.0 and m.actuator_biasprm[a, 1] == 0.0
        assert m.actuator_ctrlrange[a] == pytest.approx([-TABLE_I.u_max, TABLE_I.u_max])
    assert plant.model.dof_armature[plant._wheel_v] == pytest.approx(
        TABLE_I.l**2 * mr.AMAX22_ROTOR_INERTIA)
    # the current of eq. (11) with L_a = 0, from the wheel speed
    plant.step([2.0, 0.0, 0.0])
    p = TABLE_I
    expect = (np.array([2.0, 0.0, 0.0]) - p.K_v * p.l * plant.wheel_joint_speeds) / p.R_a
    assert plant.wheel_currents == pytest.approx(expect)


def test_wheel_joint_sign_matches_G_transpose_x():
    """Driven by a generic voltage, every wheel joint turns at (G'x)_i / r."""
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    _run(plant, [3.0, -1.0, 2.0], 1.0)
    x = plant.state
    assert np.all(np.abs(x) > 0.05)
    rolling = wheel_speeds(TABLE_I, x)
    assert plant.wheel_joint_speeds == pytest.approx(rolling, rel=0.02, abs=0.02)


def test_pure_v_motion_from_0_U_minus_U():
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    _, xs = _run(plant, [0.0, 3.0, -3.0], 1.5)
    v = xs[-1, 0]
    assert v > 0.3  # 3 V against 1.5 V of friction per wheel
    assert np.abs(xs[:, 1]).max() < 1e-3 * v
    assert np.abs(xs[:, 2]).max() * TABLE_I.b < 1e-3 * v
    assert abs(plant.pose[1]) < 1e-3 and abs(plant.pose[2]) < 1e-3
    assert abs(plant.wheel_joint_speeds[0]) < 1e-3  # wheel 1 is perpendicular: it only rolls


# Tolerances of the friction-free comparison with eq. (13): the sphere rollers
# leave 0.04 mm dips between rollers (each a small impact) and the contacts
# are soft (4 ms), which costs ~0.5 % of the steady speed; time constants
# agree within ~2 %, limited by the 63 % reading at a 5 ms sampling and the
# roller spin-up of the wheels that turn.
STEADY_REL = 0.015
TAU_REL = 0.03
CASES = [(0, [0.0, 2.0, -2.0]), (1, [-2.0, 1.0, 1.0]), (2, [1.0, 1.0, 1.0])]


@pytest.mark.parametrize(("axis", "u"), CASES)
def test_friction_free_matches_continuous_model_without_rotor_inertia(axis, u):
    cm = continuous_model(P0)
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig(rotor_inertia=0.0, **FRICTIONLESS))
    t, xs = _run(plant, u, 1.2, T=0.005)
    x_ss = -np.linalg.solve(cm.A, cm.B @ np.array(u))
    assert xs[-1] == pytest.approx(x_ss, rel=STEADY_REL, abs=2e-3)
    # the wheels' own spin inertia (hub + rollers, ~1 % of M) is not in eq. (13)
    assert _tau63(t, xs[:, axis]) == pytest.approx(-1.0 / cm.A[axis, axis], rel=TAU_REL + 0.01)


@pytest.mark.parametrize(("axis", "u"), CASES)
def test_friction_free_time_constant_with_rotor_inertia(axis, u):
    """With the A-max 22 armature the time constants are those of eq. (13) with the
    Lagrangian mass matrix diag(M, M, I_n) + (J_w/r^2) G G' (12-14 % longer)."""
    cfg = MuJoCoConfig(**FRICTIONLESS)
    cm = continuous_model(P0)
    Meff = effective_mass_matrix(TABLE_I, cfg)
    A_eff = np.linalg.solve(Meff, TABLE_I.mass_matrix @ cm.A)
    plant = MuJoCoPlant(TABLE_I, cfg)
    t, xs = _run(plant, u, 1.2, T=0.005)
    x_ss = -np.linalg.solve(cm.A, cm.B @ np.array(u))
    assert xs[-1] == pytest.approx(x_ss, rel=STEADY_REL, abs=2e-3)
    tau = _tau63(t, xs[:, axis])
    assert tau == pytest.approx(-1.0 / A_eff[axis, axis], rel=TAU_REL)
    assert tau > 1.08 * (-1.0 / cm.A[axis, axis])


@pytest.mark.parametrize(("axis", "u"), CASES)
def test_wheel_viscous_equals_model_with_matching_body_friction(axis, u):
    """Per-wheel viscous b_i is body friction G diag(b_i/r^2) G' (diagonal for 30 deg)."""
    cfg = MuJoCoConfig(wheel_breakaway_V=0.0, wheel_viscous=2e-3)
    B_body = wheel_friction_truth(TABLE_I, cfg).B_body
    B = np.diag(B_body)
    assert B_body == pytest.approx(np.diag(B), abs=1e-12)
    cm = continuous_model(P0.replace(B_v=B[0], B_vn=B[1], B_w=B[2]))
    plant = MuJoCoPlant(TABLE_I, cfg)
    _run(plant, u, 1.5)
    assert plant.state == pytest.approx(-np.linalg.solve(cm.A, cm.B @ np.array(u)),
                                        rel=STEADY_REL, abs=2e-3)


def test_turning_while_translating_has_the_coriolis_terms_eq13_omits():
    """Eq. (13) has no w x v coupling; a rigid body has M (v' - w v_n) = F_v and
    M (v_n' + w v) = F_vn.  The MuJoCo robot's steady state is the rigid body's."""
    from scipy.optimize import fsolve

    from omnimpc.model import drive_gains

    cfg = MuJoCoConfig(wheel_breakaway_V=0.0, wheel_viscous=2e-3)
    B_body = wheel_friction_truth(TABLE_I, cfg).B_body
    G = wheel_matrix(TABLE_I.b, TABLE_I.delta)
    k_u, k_d = drive_gains(TABLE_I)
    u = np.array([3.0, -1.0, 2.0])

    def net_force(x):
        coriolis = TABLE_I.M * np.array([x[2] * x[1], -x[2] * x[0], 0.0])
        return G @ (k_u * u - k_d * G.T @ x) - B_body @ x + coriolis

    x_rigid = fsolve(net_force, np.zeros(3))
    x_eq13 = np.linalg.solve(k_d * G @ G.T + B_body, G @ (k_u * u))
    plant = MuJoCoPlant(TABLE_I, cfg)
    _run(plant, u, 2.0)
    x = plant.state
    speed = np.hypot(*x_rigid[:2])
    assert np.hypot(*(x - x_rigid)[:2]) < 0.02 * speed
    assert x[2] == pytest.approx(x_rigid[2], rel=STEADY_REL)
    assert np.hypot(*(x - x_eq13)[:2]) > 0.3 * speed  # eq. (13) is off by 40 % here


def test_rollers_roll_without_slip():
    """Moving perpendicular to wheel 1 (pure v), its bottom roller spins at v/rho, and
    every roller in contact has a material contact point at rest."""
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    _run(plant, [0.0, 3.0, -3.0], 1.0)
    m, d = plant.model, plant.data
    v = plant.state[0]
    rho = mr.mass_split(TABLE_I)["rho"]
    # wheel 1 (at -b on the x axis) does not turn: roller 0 stays at the bottom
    assert abs(plant.roller_speeds[0, 0]) == pytest.approx(v / rho, rel=0.01)
    # independent check, every wheel: velocity of the roller's material point at the contact
    res = np.zeros(6)
    checked = 0
    for c in d.contact[: d.ncon]:
        for gid in (c.geom1, c.geom2):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid)
            if not name or not name.startswith("roller"):
                continue
            bid = m.geom_bodyid[gid]
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, bid, res, 0)
            omega, v_c = res[:3], res[3:]
            point = d.xpos[bid] - [0.0, 0.0, rho]
            v_point = v_c + np.cross(omega, point - d.xpos[bid])
            assert np.hypot(*v_point[:2]) < 0.02 * v
            # and the roller joint's own speed is what that rolling needs
            jid = m.body_jntadr[bid]
            t_axis = d.xaxis[jid]
            n = np.cross(t_axis, [0.0, 0.0, 1.0])
            wheel_omega = omega - d.qvel[m.jnt_dofadr[jid]] * t_axis
            pred = (v_c @ n - rho * np.cross(wheel_omega, [0.0, 0.0, 1.0]) @ n) / (rho * (n @ n))
            assert d.qvel[m.jnt_dofadr[jid]] == pytest.approx(pred, rel=0.02, abs=0.05)
            checked += 1
    assert checked >= 3


# -- friction ---------------------------------------------------------------

def test_friction_truth_is_what_the_mjcf_contains():
    cfg = MuJoCoConfig(wheel_breakaway_V=(1.0, 1.5, 2.0), wheel_viscous=(1e-3, 2e-3, 0.0))
    truth = wheel_friction_truth(TABLE_I, cfg)
    plant = MuJoCoPlant(TABLE_I, cfg)
    dofs = plant._wheel_v
    assert plant.model.dof_frictionloss[dofs] == pytest.approx(truth.coulomb_Nm, rel=1e-9)
    assert plant.model.dof_damping[dofs] == pytest.approx(truth.viscous_Nms, rel=1e-9)
    k = TABLE_I.l * TABLE_I.K_t / TABLE_I.R_a
    assert truth.coulomb_Nm == pytest.approx(k * np.array([1.0, 1.5, 2.0]))
    assert truth.viscous_V == pytest.approx(np.array([1e-3, 2e-3, 0.0]) / k)
    assert wheel_torque_to_volts(TABLE_I, volts_to_wheel_torque(TABLE_I, 1.234)) == \
        pytest.approx(1.234)
    assert set(truth.to_dict()) == {"coulomb_V", "coulomb_Nm", "viscous_Nms", "viscous_V",
                                    "B_body"}


def _one_wheel(plant, wheel, U, seconds=1.0):
    plant.reset()
    u = np.zeros(3)
    u[wheel] = U
    counts = 0
    for _ in range(int(round(seconds / plant.params.T_s))):
        counts += int(np.count_nonzero(plant.step(u).wheel_speeds))
    return plant.pose.copy(), counts


@pytest.mark.parametrize("wheel", [0, 1, 2])
def test_wheel_breakaway_at_the_configured_voltage(wheel):
    cfg = MuJoCoConfig(wheel_breakaway_V=(1.0, 1.5, 2.0))
    U = cfg.wheel_breakaway_V[wheel]
    plant = MuJoCoPlant(TABLE_I, cfg)
    pose, counts = _one_wheel(plant, wheel, 0.95 * U)
    assert counts == 0  # not a single encoder count in 1 s
    assert np.hypot(*pose[:2]) < 1e-4 and abs(pose[2]) < 1e-3
    pose, counts = _one_wheel(plant, wheel, -0.95 * U)
    assert counts == 0
    pose, counts = _one_wheel(plant, wheel, 1.15 * U)
    assert abs(pose[2]) > 0.02  # one wheel alone turns the robot about the others
    assert counts > 5


# -- measurement and interface --------------------------------------------

def test_encoder_speeds_are_count_multiples_and_track_the_truth():
    cfg = MuJoCoConfig(encoder_cpr=1216)
    plant = MuJoCoPlant(TABLE_I, cfg)
    q = 2.0 * math.pi / (cfg.encoder_cpr * TABLE_I.T_s)
    for k in range(30):
        meas = plant.step([2.0, -3.0, 1.5])
        n = meas.wheel_speeds / q
        assert n == pytest.approx(np.round(n), abs=1e-9)
        if k > 20:  # steady: the mean speed of the sample within one count
            assert meas.wheel_speeds == pytest.approx(plant.wheel_joint_speeds, abs=1.01 * q)
    assert isinstance(meas, Measurement)
    from omnimpc.model import body_twist
    assert meas.x == pytest.approx(body_twist(TABLE_I, meas.wheel_speeds))
    assert meas.x == pytest.approx(plant.state, abs=0.02)


def test_seeded_noise_is_deterministic():
    cfg = MuJoCoConfig(noise_std=0.05, seed=7)

    def trace(c):
        plant = MuJoCoPlant(TABLE_I, c)
        return np.array([plant.step([1.0, 2.5, -2.0]).wheel_speeds for _ in range(10)])

    a, b = trace(cfg), trace(cfg)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, trace(MuJoCoConfig(noise_std=0.05, seed=8)))


def test_interface_is_that_of_plant():
    for name in ("reset", "step"):
        assert callable(getattr(MuJoCoPlant, name))
    assert isinstance(MuJoCoPlant.state, property) and isinstance(Plant.state, property)
    plant = MuJoCoPlant()
    assert plant.params is TABLE_I and isinstance(plant.config, MuJoCoConfig)
    assert plant.t == 0.0 and plant.pose.shape == (3,) and plant.state.shape == (3,)
    m = plant.step([10.0, -10.0, 1.0])
    assert m.u_applied == pytest.approx([6.0, -6.0, 1.0])
    assert m.t == pytest.approx(TABLE_I.T_s) and plant.t == pytest.approx(TABLE_I.T_s)
    for bad in ([np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0], [1.0, 2.0]):
        with pytest.raises(InputError):
            plant.step(bad)


def test_reset_places_and_launches_the_robot_consistently():
    cfg = MuJoCoConfig(**FRICTIONLESS)
    plant = MuJoCoPlant(TABLE_I, cfg)
    plant.step([1.0, 2.0, 3.0])
    x0 = np.array([0.3, 0.0, 0.0])
    plant.reset(pose=(1.0, -2.0, 0.5), x=x0)
    assert plant.t == 0.0
    assert plant.pose == pytest.approx([1.0, -2.0, 0.5])
    assert plant.state == pytest.approx(x0, abs=1e-9)
    # rolling from a consistent start (wheels and rollers at the rolling speeds): the
    # robot coasts against the motors' short-circuit braking of eq. (13), no jerk
    u_hold = np.linalg.lstsq(continuous_model(P0).B, -continuous_model(P0).A @ x0, rcond=None)[0]
    plant.step(u_hold, T=0.02)
    assert plant.state == pytest.approx(x0, abs=0.01)
    # pose moved along the heading 0.5 rad
    assert plant.pose[:2] - [1.0, -2.0] == pytest.approx(0.02 * 0.3 * np.array(
        [math.cos(0.5), math.sin(0.5)]), abs=5e-4)


def test_yaw_is_unwrapped_like_the_model_plant():
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig())
    for _ in range(60):
        plant.step([6.0, 6.0, 6.0])
    assert plant.pose[2] > 2.0 * math.pi  # more than one turn, continuously


def test_input_delay_holds_the_command_one_sample():
    plant = MuJoCoPlant(TABLE_I, MuJoCoConfig(input_delay=1))
    assert plant.step([3.0, 0.0, 0.0]).u_applied == pytest.approx([0.0, 0.0, 0.0])
    assert plant.step([0.0, 0.0, 0.0]).u_applied == pytest.approx([3.0, 0.0, 0.0])


@pytest.mark.parametrize(("field", "value"), [
    ("rollers_per_wheel", 3), ("rollers_per_wheel", 2.5), ("wheel_breakaway_V", -1.0),
    ("wheel_breakaway_V", (1.0, 2.0)), ("wheel_viscous", float("nan")),
    ("floor_friction", 0.0), ("timestep", 0.01), ("encoder_cpr", 0), ("noise_std", -0.1),
    ("input_delay", 2), ("rotor_inertia", -1e-7),
])
def test_config_is_validated(field, value):
    with pytest.raises(ParameterError) as exc:
        MuJoCoConfig(**{field: value})
    assert exc.value.field == field and field in str(exc.value)


def test_config_normalises_per_wheel_values():
    cfg = MuJoCoConfig(wheel_breakaway_V=0.5, wheel_viscous=[1e-3, 2e-3, 3e-3])
    assert cfg.wheel_breakaway_V == (0.5, 0.5, 0.5)
    assert cfg.wheel_viscous == (1e-3, 2e-3, 3e-3)


def test_mjcf_builds_without_mujoco_and_plant_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails
    text = robot_mjcf(TABLE_I, MuJoCoConfig(rollers_per_wheel=8))
    assert text.count('type="sphere"') == 24 and text.count("<general ") == 3
    with pytest.raises(ImportError, match=r"pip install 'omnimpc\[mujoco\]'"):
        MuJoCoPlant()


def test_too_small_yaw_inertia_is_a_parameter_error():
    with pytest.raises(ParameterError) as exc:
        robot_mjcf(TABLE_I.replace(I_n=1e-4))
    assert exc.value.field == "I_n"
