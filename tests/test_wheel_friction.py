"""Friction at the wheels, the robust sign and offset-free MPC (issue 12, items 2-4, 7).

References: the derivation of docs/model.md sec. 11 (closed forms), fine
numerical integration, an independent Riccati iteration, the documented sign
rule written out here, and a linear plant with a known input disturbance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from omnimpc import TABLE_I, ParameterError, dump_params, load_params
from omnimpc.controllers import make_controller
from omnimpc.discretize import discretize
from omnimpc.experiments.fig5 import deadzone_metrics
from omnimpc.model import continuous_model, wheel_speeds
from omnimpc.mpc import MPCComp, MPCTuning, observer_gain, sign_thresholds
from omnimpc.params import wheel_matrix

CW = (0.101, 0.08, 0.12)  # N m at the wheels (about 1.5, 1.2, 1.8 V)
WHEEL = TABLE_I.replace(B_v=0.0, B_vn=0.0, B_w=0.0, C_v=0.0, C_vn=0.0, C_w=0.0, Cs_v=0.0,
                        Cs_vn=0.0, Cs_w=0.0, Cw1=CW[0], Cw2=CW[1], Cw3=CW[2], Csw1=CW[0],
                        Csw2=CW[1], Csw3=CW[2], Bw1=1e-3, Bw2=2e-3, Bw3=1.5e-3)


@pytest.mark.parametrize("delta", [math.pi / 6, math.radians(40.0)])
def test_per_wheel_compensation_is_the_stall_voltage_of_each_wheel(delta):
    """docs/model.md sec. 11: -B_d^-1 Kw_d = diag(R_a Cw_i/(l K_t)), for any geometry."""
    p = WHEEL.replace(delta=delta)
    cm = continuous_model(p)
    d = discretize(cm)
    F = -np.linalg.solve(d.Bd, d.Kwd)
    want = np.diag(np.array(CW) * p.R_a / (p.l * p.K_t))
    assert np.allclose(F, want, rtol=1e-9, atol=1e-12)
    # the continuous B^-1 Kw is diagonal too (same left factor Minv G)
    assert np.allclose(-np.linalg.solve(cm.B, cm.Kw), want, rtol=1e-12, atol=1e-14)
    ctrl = make_controller("MPC-COMP-W", p)
    assert np.allclose(ctrl.F, want, rtol=1e-9, atol=1e-12)


def test_wheel_friction_in_the_model_against_its_derivation():
    """A gains -Minv G diag(Bw) G'/r^2 and Kw = -Minv G diag(Cw)/r, checked per axis.

    Pure rotation w: every wheel turns at b w/r, each viscous torque Bw_i b w/r
    acts at the rim as Bw_i b w/r^2 and about P with lever b, so
    I_n dw/dt gains -(b^2/r^2) sum(Bw) w.  Coulomb: a turning robot feels
    -(b/r) sum(Cw_i) about P.
    """
    p = WHEEL
    base = continuous_model(p.replace(Bw1=0.0, Bw2=0.0, Bw3=0.0))
    cm = continuous_model(p)
    dA = cm.A - base.A
    assert dA[2, 2] == pytest.approx(-(p.b / p.r) ** 2 * (1e-3 + 2e-3 + 1.5e-3) / p.I_n,
                                     rel=1e-12)
    s = np.sign(wheel_speeds(p, np.array([0.0, 0.0, 1.0])))
    assert (cm.Kw @ s)[2] == pytest.approx(-(p.b / p.r) * sum(CW) / p.I_n, rel=1e-12)
    # Table I has no wheel friction: the model is the paper's exactly
    assert np.array_equal(continuous_model(TABLE_I).Kw, np.zeros((3, 3)))


def test_zoh_of_wheel_coulomb_matches_fine_integration():
    p = WHEEL
    cm = continuous_model(p)
    d = discretize(cm)
    s = np.array([1.0, -1.0, 1.0])  # wheel signs, held over the sample
    sol = solve_ivp(lambda t, x: cm.A @ x + cm.Kw @ s, (0.0, p.T_s), np.zeros(3),
                    rtol=1e-12, atol=1e-14)
    assert np.allclose(sol.y[:, -1], d.Kwd @ s, rtol=1e-8, atol=1e-12)


def test_params_without_wheel_keys_still_load(tmp_path):
    f = tmp_path / "old.toml"
    text = "\n".join(line for line in dump_params(TABLE_I).splitlines()
                     if not line.startswith(("Cw", "Bw", "Csw")))
    f.write_text(text)
    assert load_params(f) == TABLE_I
    with pytest.raises(ParameterError, match="Csw2"):
        TABLE_I.replace(Cw2=0.1, Csw2=0.05)


def _reference_sign(z, zr, prev, on, off, ref):
    """The rule of docs/mpc.md sec. 11, written out independently."""
    s_out, prev_out = [], []
    for i in range(3):
        moving = z[i] != 0 and (abs(z[i]) >= on or (math.copysign(1, z[i]) == prev[i]
                                                    and abs(z[i]) > off))
        if moving:
            s = math.copysign(1.0, z[i])
            s_out.append(s)
            prev_out.append(s)
        else:
            s_out.append(math.copysign(1.0, zr[i]) if abs(zr[i]) > ref else 0.0)
            prev_out.append(0.0)
    return s_out, prev_out


def test_robust_sign_follows_its_rule_on_wheel_speeds():
    p = WHEEL
    ctrl = make_controller("MPC-COMP-W", p, encoder_cpr=1216)
    on, off, ref = (float(a[0]) for a in (ctrl.sign_on, ctrl.sign_off, ctrl.sign_ref))
    q = 2 * math.pi / (1216 * p.T_s)  # one encoder count [rad/s of wheel speed]
    assert (on, off, ref) == pytest.approx((2.5 * q, 0.5 * q, 0.5 * q))
    Gt = wheel_matrix(p.b, p.delta).T / p.r
    rng = np.random.default_rng(3)
    prev = [0.0, 0.0, 0.0]
    uf_per_wheel = np.array(CW) * p.R_a / (p.l * p.K_t)
    for k in range(400):
        # wheel speeds in counts: mostly small, so every branch of the rule is hit
        z = q * rng.integers(-5, 6, size=3) * (rng.random(3) < 0.7)
        zr = q * rng.integers(-3, 4, size=3) * 0.4
        x = np.linalg.solve(Gt, z)
        xr = np.linalg.solve(Gt, zr)
        r = ctrl.step(x, np.tile(xr, (ctrl.H_p, 1)))
        want, prev = _reference_sign(Gt @ x, Gt @ xr, prev, on, off, ref)
        assert list(r.sgn) == want, k
        # no wheel is ever driven past its own friction (issue 12, item 2)
        assert np.allclose(np.abs(r.u_f), uf_per_wheel * np.abs(want), atol=1e-12)


def test_one_encoder_count_does_not_flip_a_moving_wheel():
    p = WHEEL
    ctrl = make_controller("MPC-COMP-W", p, encoder_cpr=1216)
    q = 2 * math.pi / (1216 * p.T_s)
    Gt = wheel_matrix(p.b, p.delta).T / p.r
    xr = np.zeros((ctrl.H_p, 3))
    r = ctrl.step(np.linalg.solve(Gt, [5 * q, -5 * q, 0.0]), xr)
    assert list(r.sgn) == [1.0, -1.0, 0.0]
    r = ctrl.step(np.linalg.solve(Gt, [1 * q, -1 * q, 1 * q]), xr)  # slowing: 1 count
    assert list(r.sgn) == [1.0, -1.0, 0.0]  # still moving; a stray count on wheel 3 is not
    ctrl.reset()
    r = ctrl.step(np.linalg.solve(Gt, [1 * q, 0.0, 0.0]), xr)
    assert list(r.sgn) == [0.0, 0.0, 0.0]


def test_thresholds_in_body_axes_are_one_wheel_counts():
    t = MPCTuning(sign_at_rest="robust", encoder_cpr=1000, sign_counts=(3.0, 1.0, 1.0))
    on, off, _ = sign_thresholds(TABLE_I, t, wheel=False)
    q_rim = TABLE_I.r * 2 * math.pi / (1000 * TABLE_I.T_s)
    T = np.abs(np.linalg.inv(wheel_matrix(TABLE_I.b, TABLE_I.delta).T))
    assert on == pytest.approx(3.0 * q_rim * T.max(axis=1))
    assert off == pytest.approx(q_rim * T.max(axis=1))
    with pytest.raises(ParameterError, match="sign_counts"):
        MPCTuning(sign_counts=(1.0, 2.0, 0.0))
    with pytest.raises(ParameterError, match="compensation_model"):
        MPCTuning(compensation_model="body")
    with pytest.raises(ParameterError, match="params"):
        MPCComp(discretize(continuous_model(TABLE_I)), MPCTuning(compensation_model="wheel"))


def test_observer_gain_is_the_kalman_filter_gain():
    """L against the Riccati recursion iterated to convergence (not solve_discrete_are)."""
    p = WHEEL
    d = discretize(continuous_model(p))
    t = MPCTuning(offset_free=True, observer_sigma=(0.01, 0.05, 0.004))
    L = observer_gain(d, p, t)
    A = np.block([[d.Ad, d.Bd], [np.zeros((3, 3)), np.eye(3)]])
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    Tm = np.linalg.inv(wheel_matrix(p.b, p.delta).T)
    Q = np.zeros((6, 6))
    Q[:3, :3] = 0.01**2 * Tm @ Tm.T
    Q[3:, 3:] = 0.05**2 * np.eye(3)
    R = 0.004**2 * Tm @ Tm.T
    P = np.eye(6)
    for _ in range(20000):
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        Pn = A @ (P - K @ C @ P) @ A.T + Q
        if np.max(np.abs(Pn - P)) < 1e-18:
            break
        P = Pn
    assert np.allclose(L, P @ C.T @ np.linalg.inv(C @ P @ C.T + R), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("d_true", [(0.7, -0.4, 0.2), (-1.0, 0.5, 0.8)])
def test_offset_free_removes_a_constant_input_disturbance(d_true):
    """A linear plant x+ = A_d x + B_d (u + d) (the model plus a constant disturbance):
    MPC-COMP-OF converges to the reference; MPC-COMP-W (no observer) keeps an offset."""
    p = TABLE_I.replace(C_v=0.0, C_vn=0.0, C_w=0.0, Cs_v=0.0, Cs_vn=0.0, Cs_w=0.0)
    d = discretize(continuous_model(p))
    xbar = np.array([0.2, -0.1, 0.5])
    errs = {}
    for name in ("MPC-COMP-OF", "MPC-COMP-W"):
        ctrl = make_controller(name, p)
        x = np.zeros(3)
        for _ in range(300):
            r = ctrl.step(x, np.tile(xbar, (ctrl.H_p, 1)))
            u = np.array(r.u)
            assert np.all(np.abs(u) <= p.u_max)
            x = d.Ad @ x + d.Bd @ (u + np.array(d_true))
        errs[name] = float(np.max(np.abs(x - xbar)))
        if name == "MPC-COMP-OF":
            assert np.allclose(r.d_hat, d_true, atol=1e-6)
    assert errs["MPC-COMP-OF"] < 1e-7
    assert errs["MPC-COMP-W"] > 1e-3


def test_offset_free_keeps_u_within_u_max_when_saturated():
    p = TABLE_I
    d = discretize(continuous_model(p))
    ctrl = make_controller("MPC-COMP-OF", p)
    x = np.zeros(3)
    for _ in range(200):  # a reference the motors cannot reach and a disturbance against it
        r = ctrl.step(x, np.tile([1.5, 0.0, 0.0], (ctrl.H_p, 1)))
        u = np.array(r.u)
        assert np.all(np.abs(u) <= p.u_max + 1e-12) and np.all(np.isfinite(u))
        x = d.Ad @ x + d.Bd @ (u - np.array([0.5, 0.5, 0.5]))
    assert np.all(np.abs(r.d_hat) <= p.u_max)


def test_deadzone_tolerance_is_used_and_reported():
    t = np.linspace(0, 32, 641)
    vbar = 0.3 * np.sin(2 * np.pi * t / 16)
    v = np.where(np.abs(vbar) < 0.05, 4e-4 * np.sign(vbar), vbar)  # creeps below 5 cm/s
    exact = deadzone_metrics(v, vbar)
    assert exact.width == 0.0 and exact.tol == 0.0
    dz = deadzone_metrics(v, vbar, tol=1e-3)
    assert dz.tol == 1e-3
    assert dz.width == pytest.approx(np.abs(vbar[np.abs(vbar) < 0.05]).max())
    with pytest.raises(ParameterError, match="tol"):
        deadzone_metrics(v, vbar, tol=-1.0)


def test_first_measurement_is_a_measurement():
    """run_closed_loop hands the controller what the sensors read, not the true state."""
    from omnimpc.guidance import VelocityProfile
    from omnimpc.loop import run_closed_loop
    from omnimpc.plant import Plant, PlantConfig

    seen = []

    class Probe:
        name, H_p = "probe", 1

        def reset(self):
            pass

        def step(self, x, xbar):
            from omnimpc.contracts import ControlResult

            seen.append(np.array(x, dtype=float))
            return ControlResult(u=(0.0, 0.0, 0.0), u_c=(0.0, 0.0, 0.0))

    plant = Plant(TABLE_I, PlantConfig(encoder_cpr=1216))
    plant.reset(x=(0.1, 0.0, 0.0))  # moving, but no encoder count has been read yet
    run_closed_loop(Probe(), VelocityProfile(lambda t: (0, 0, 0), TABLE_I.T_s), plant, 0.1,
                    stop_when_done=False)
    assert np.array_equal(seen[0], np.zeros(3))
    assert abs(seen[1][0]) > 0.05  # the first sample's counts


def test_fast_loop_runs_the_new_variants_in_c():
    """The C batch loop's controller spec carries the robust sign, wheel map and observer
    (issue 22); their agreement with the Python loop is tests/test_fastloop.py's."""
    from omnimpc.fastloop import supports

    assert supports(make_controller("MPC-COMP", TABLE_I))
    assert supports(make_controller("MPC-COMP-W", WHEEL))
    assert supports(make_controller("MPC-COMP-OF", TABLE_I))
