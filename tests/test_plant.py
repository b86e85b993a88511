import math

import numpy as np
import pytest

from omnimpc import TABLE_I, InputError, ParameterError
from omnimpc.model import continuous_model
from omnimpc.plant import Plant, PlantConfig

U_FWD = [0.0, 3.0, -3.0]


def _run(plant, u, seconds):
    for _ in range(round(seconds / plant.params.T_s)):
        m = plant.step(u)
    return m


def test_steady_speed_matches_model():
    m = continuous_model(TABLE_I)
    # eq. (13) at rest-free steady state, moving forward: A x + B u + K sgn(x) = 0
    x_ss = np.linalg.solve(m.A, -(m.B @ U_FWD + m.K @ np.array([1.0, 0.0, 0.0])))
    assert x_ss[0] == pytest.approx(0.78, abs=0.01)
    plant = Plant()
    meas = _run(plant, U_FWD, 2.0)
    np.testing.assert_allclose(meas.x, x_ss, atol=1e-6)
    # exact: the other axes never broke away, and the stick rule holds them at exactly 0
    # (no encoder here: the measured x is the plant's state)
    assert meas.x[1] == 0.0 and meas.x[2] == 0.0


def test_electrical_dynamics_same_steady_state():
    meas = _run(Plant(config=PlantConfig(electrical=True)), U_FWD, 2.0)
    meas0 = _run(Plant(), U_FWD, 2.0)
    np.testing.assert_allclose(meas.x, meas0.x, atol=1e-6)


def test_convergence_in_step():
    def final(dt):
        p = Plant(config=PlantConfig(dt=dt))
        for k in range(12):
            p.step([0.0, 2.0 + 0.3 * k, -3.0 + 0.2 * k])
        return np.concatenate([p.state, p.pose])

    ref = final(1e-5)
    errs = [np.max(np.abs(final(dt) - ref)) for dt in (4e-3, 2e-3, 1e-3, 2.5e-4)]
    assert all(e2 < e1 for e1, e2 in zip(errs, errs[1:], strict=False))
    # Heun is second order between friction events; stick/break-away events are
    # located to within one step, so overall at least first order
    assert errs[-1] < errs[0] / 16
    assert errs[-1] < 1e-4


def test_at_rest_below_breakaway_stays():
    # drive force along v at rest: 2 cos(delta) k_u U; break-away at Cs_v = 1.5 N -> U ~ 0.449 V
    p = Plant()
    meas = _run(p, [0.0, 0.44, -0.44], 2.0)
    assert np.all(meas.x == 0.0) and np.all(meas.pose == 0.0)
    meas = _run(Plant(), [0.0, 0.46, -0.46], 2.0)
    assert meas.x[0] > 0.0


def test_coulomb_never_pushes_through_zero():
    p = Plant()
    _run(p, U_FWD, 1.0)
    history = [p.step([0.0, 0.0, 0.0]).x[0] for _ in range(40)]
    assert min(history) >= 0.0
    assert history[-1] == 0.0  # stuck at exactly zero, no chatter


def test_saturation_and_nan():
    p = Plant()
    meas = p.step([10.0, -20.0, 3.0])
    np.testing.assert_array_equal(meas.u_applied, [6.0, -6.0, 3.0])
    with pytest.raises(InputError, match="finite"):
        p.step([math.nan, 0.0, 0.0])
    with pytest.raises(InputError):
        p.step([0.0, math.inf, 0.0])


def test_one_sample_delay():
    p = Plant(config=PlantConfig(input_delay=1))
    m1 = p.step(U_FWD)
    m2 = p.step(U_FWD)
    np.testing.assert_array_equal(m1.u_applied, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(m2.u_applied, U_FWD)


def test_encoder_quantisation_and_seeded_noise():
    cpr = 1000
    p = Plant(config=PlantConfig(encoder_cpr=cpr))
    q = 2 * math.pi / cpr / TABLE_I.T_s
    for _ in range(10):
        w = p.step(U_FWD).wheel_speeds
        np.testing.assert_allclose(w / q, np.round(w / q), atol=1e-9)
    a = [Plant(config=PlantConfig(noise_std=0.1, seed=7)).step(U_FWD).x for _ in range(2)]
    b = Plant(config=PlantConfig(noise_std=0.1, seed=8)).step(U_FWD).x
    np.testing.assert_array_equal(a[0], a[1])
    assert not np.array_equal(a[0], b)


def test_plant_circle_at_steady_twist():
    # hold a steady twist: u from eq. (13) at dx/dt = 0; the pose is then eq. (1)'s circle
    m = continuous_model(TABLE_I)
    x = np.array([0.3, 0.0, 1.0])
    u = np.linalg.solve(m.B, -(m.A @ x + m.K @ np.sign(x)))
    p = Plant()
    p.reset(x=x)
    centre, radius = np.array([0.0, 0.3]), 0.3
    for _ in range(60):
        meas = p.step(u)
        assert abs(np.linalg.norm(meas.pose[:2] - centre) - radius) < 1e-9
    np.testing.assert_allclose(meas.x, x, atol=1e-9)


def test_config_validation():
    with pytest.raises(ParameterError, match="dt"):
        PlantConfig(dt=0.0)
    with pytest.raises(ParameterError, match="input_delay"):
        PlantConfig(input_delay=2)
    with pytest.raises(ParameterError, match="encoder_cpr"):
        PlantConfig(encoder_cpr=0)


def test_armature_dynamics_converge_to_the_quasi_static_model():
    # L_a/R_a = 66 us << T_s: with the current integrated, the robot must move as
    # the model without inductance does, at the default step and at a fine one
    def final(dt, el):
        p = Plant(config=PlantConfig(dt=dt, electrical=el))
        for k in range(12):
            p.step([0.0, 2.0 + 0.3 * k, -3.0 + 0.2 * k])
        return np.concatenate([p.state, p.pose])

    fine = final(1e-5, True)
    assert np.max(np.abs(fine - final(1e-5, False))) < 2e-4
    errs = [np.max(np.abs(final(dt, True) - fine)) for dt in (4e-3, 2e-3, 1e-3)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 5e-4
