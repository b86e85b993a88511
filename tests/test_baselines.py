"""MPC-LMI and PID baselines."""

import numpy as np
import pytest

from omnimpc import TABLE_I
from omnimpc.baselines import MPCLMI, PID, LMITuning
from omnimpc.experiments.setup import robot
from omnimpc.model import continuous_model


@pytest.fixture(scope="module")
def cmodel():
    return continuous_model(TABLE_I)


def test_lmi_gamma_nonincreasing_and_limits(dmodel):
    ctrl = MPCLMI(dmodel)
    plant = robot(TABLE_I)
    ref = np.tile([1.0, 0.5, 3.0], (3, 1))  # J starts above gamma_eps = 800
    x, u_prev = np.zeros(3), np.zeros(3)
    results = []
    for _ in range(40):
        r = ctrl.step(x, ref)
        assert r.status == 0 and not r.fallback
        u = np.array(r.u)
        assert np.all(np.abs(u) <= 6.0 + 1e-9)
        assert np.all(np.abs(u - u_prev) <= 1.0 + 1e-6)  # rate limit
        results.append(r)
        u_prev = u
        x = plant.step(u).x
    gammas = np.array([r.gamma for r in results])
    assert gammas[0] > 800.0
    above = gammas[:-1] > 800.0
    assert not any(r.retried for r in results)
    assert np.all(gammas[1:][above] <= gammas[:-1][above] * (1 + 1e-6) + 1e-6)
    assert np.all(gammas >= 800.0 - 1e-6)
    assert all(r.gamma_f <= r.gamma * (1 + 1e-6) + 1e-6 for r in results)
    np.testing.assert_allclose(x, ref[0], atol=0.05)


def _simulate(model, dx, y, moves, n_y):
    """y(k+1..k+n_y) of the incremental model by direct simulation (moves held at 0 after)."""
    out = []
    for i in range(n_y):
        du = moves[i] if i < len(moves) else np.zeros(3)
        dx = model.Ad @ dx + model.Bd @ du
        y = y + dx
        out.append(y)
    return np.concatenate(out)


def test_lmi_first_move_matches_independent_least_squares(dmodel):
    """With every limit inactive, min gamma_f is min over (du0, dUf) of J(k+1): a least squares."""
    ctrl = MPCLMI(dmodel)
    x_prev, x = np.array([0.29, 0.1, 0.48]), np.array([0.3, 0.1, 0.5])
    ctrl.x_prev, ctrl.u_prev = x_prev, np.array([0.5, 1.0, -0.5])
    ref = np.tile([0.32, 0.08, 0.52], (3, 1))
    r = ctrl.step(x, ref)
    du_lmi = np.array(r.u) - np.array([0.5, 1.0, -0.5])
    # independent: columns of the affine map (du0, dUf) -> residuals, by simulation
    ref_next = np.concatenate([ref.reshape(-1)[3:], ref.reshape(-1)[-3:]])
    q, rr = 10.0, 0.1  # sqrt(100), sqrt(0.01)

    def residual(z):
        du0, duf = z[:3], z[3:].reshape(3, 3)
        dx1 = dmodel.Ad @ (x - x_prev) + dmodel.Bd @ du0
        y1 = x + dx1
        return np.concatenate([q * (_simulate(dmodel, dx1, y1, duf, 3) - ref_next),
                               rr * duf.reshape(-1)])

    r0 = residual(np.zeros(12))
    J = np.column_stack([residual(e) - r0 for e in np.eye(12)])
    z = np.linalg.lstsq(J, -r0, rcond=None)[0]
    assert np.all(np.abs(z) < 1.0)  # limits inactive at the optimum
    np.testing.assert_allclose(du_lmi, z[:3], atol=1e-4)


def test_lmi_bad_input_holds(dmodel):
    ctrl = MPCLMI(dmodel)
    r = ctrl.step([np.nan, 0, 0], np.zeros((3, 3)))
    assert r.fallback and r.status == 4 and r.u == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="du_max"):
        LMITuning(du_max=0.0)


@pytest.mark.parametrize("ref", [[0.3, 0.3, 0.0], [0.6, 0.6, 0.0], [0.5, 0.0, 1.0],
                                 [0.7, 0.0, 2.0]])
def test_pid_tracks_fig4(cmodel, dmodel, ref):
    pid = PID(cmodel, dmodel)
    plant = robot(TABLE_I)
    x = np.zeros(3)
    for _ in range(80):
        r = pid.step(x, np.tile(ref, (1, 1)))
        assert max(abs(v) for v in r.u) <= 6.0
        x = plant.step(r.u).x
    np.testing.assert_allclose(x, ref, atol=0.02 * max(abs(v) for v in ref) + 0.005)


def test_pid_antiwindup(cmodel, dmodel):
    pid = PID(cmodel, dmodel)
    plant = robot(TABLE_I)
    x = np.zeros(3)
    naive = np.zeros(3)
    big = np.array([[3.0, 0.0, 0.0]])  # unreachable: saturates for the whole window
    for _ in range(60):
        r = pid.step(x, big)
        naive += 0.05 * (big[0] - x)
        x = plant.step(r.u).x
    assert max(abs(v) for v in r.u) == pytest.approx(6.0)
    assert abs(pid.integral[0]) < 0.1 * abs(naive[0])
    # back to a reachable reference: little overshoot because nothing wound up
    peak = 0.0
    for _ in range(60):
        r = pid.step(x, np.array([[0.3, 0.0, 0.0]]))
        x = plant.step(r.u).x
        peak = max(peak, x[0]) if _ > 10 else peak
    assert abs(x[0] - 0.3) < 0.01 and peak < 0.36
