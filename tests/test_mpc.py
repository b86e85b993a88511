"""MPC-COMP against an independent formulation of the paper's QP (quadprog)."""

import math

import numpy as np
import pytest

from omnimpc import ParameterError
from omnimpc.mpc import MPCComp, MPCTuning, Status
from reference_qp import reference_u

N_RANDOM = 10_000


def random_instance(rng):
    """x with zero, small and large components; references reachable or not."""
    x = np.zeros(3)
    for i in range(3):
        kind = rng.integers(4)
        scale = (0.0, 1e-3, 0.3, 1.5)[kind] * (1.0 if i < 2 else 4.0)
        x[i] = scale * rng.normal()
    kind = rng.integers(3)
    if kind == 0:  # a constant, reachable reference
        xbar = np.tile(rng.uniform(-0.5, 0.5, 3) * [1, 1, 3], (3, 1))
    elif kind == 1:  # time-varying, sometimes beyond what 6 V can reach
        xbar = rng.normal(size=(3, 3)) * [1.0, 1.0, 5.0]
    else:  # far out: the bound is active
        xbar = rng.normal(size=(3, 3)) * [3.0, 3.0, 20.0]
    return x, xbar


def kkt_residual(ctrl, x, xbar, r, bound):
    """Scaled KKT residual of the returned plan for the 9-variable QP (u_f eliminated).

    z = [u_c(k), u_c(k+1), ...] from the plan; with y = H z + g, y_i >= 0 must
    sit on a lower bound, y_i <= 0 on an upper one, and y_i (z_i - bound_i) = 0.
    """
    z = ctrl.plan().reshape(-1).copy()
    z[:3] -= np.array(r.u_f)
    p = np.concatenate([x, r.u_f, np.ravel(xbar), np.zeros(3 * ctrl.H_u)])
    g = ctrl.Gp @ p
    y = ctrl.H @ z + g  # the multipliers that make stationarity exact
    lb = np.full(z.size, -np.inf)
    ub = np.full(z.size, np.inf)
    nb = 3 if bound == "first" else z.size
    lb[:3], ub[:3] = -6.0 - np.array(r.u_f), 6.0 - np.array(r.u_f)
    lb[3:nb], ub[3:nb] = -6.0, 6.0
    scale = 1.0 + np.max(np.abs(g))
    res = max(0.0, float(np.max(lb - z)), float(np.max(z - ub)))  # primal feasibility
    # y_i > 0 needs a lower bound, y_i < 0 an upper one (dual feasibility), and
    # y_i times the distance to that bound must vanish (complementarity)
    dist = np.where(y > 0, z - lb, ub - z)
    comp = np.where(np.isfinite(dist), np.abs(y) * np.minimum(dist, 1.0), np.abs(y))
    return max(res, float(np.max(comp)) / scale)


@pytest.mark.parametrize("bound", ["first", "horizon"])
@pytest.mark.parametrize("solver,polish,tol", [("ipm", 2, 1e-10), ("ipm", 0, 1e-14),
                                               ("active_set", 2, 1e-10)])
def test_agrees_with_quadprog_on_random_instances(dmodel, bound, solver, polish, tol):
    # the pure IPM (polish 0) converges like sqrt(mu) on degenerate steps: tol 1e-14
    ctrl = MPCComp(dmodel, MPCTuning(bound=bound, solver=solver, polish=polish, tol=tol))
    rng = np.random.default_rng(2014)
    worst, n_active, n_zero_sign, worst_kkt = 0.0, 0, 0, 0.0
    for _ in range(N_RANDOM // 2):  # 5000 per solver and bound option: 30 000 in all
        x, xbar = random_instance(rng)
        u_ref, uf_ref, active = reference_u(dmodel, x, xbar, bound=bound)
        r = ctrl.step(x, xbar)
        assert r.status == Status.SOLVED and not r.fallback
        worst = max(worst, float(np.max(np.abs(np.array(r.u) - u_ref))))
        np.testing.assert_allclose(r.u_f, uf_ref, atol=1e-9)
        assert np.max(np.abs(r.u)) <= 6.0
        n_active += active
        n_zero_sign += bool(np.any(x == 0))
        worst_kkt = max(worst_kkt, kkt_residual(ctrl, x, xbar, r, bound))
    assert worst <= 1e-6
    assert worst_kkt <= 1e-9
    assert n_active > N_RANDOM // 10  # the 6 V bound is active in a good share
    assert n_zero_sign > N_RANDOM // 10


def test_friction_term_is_eq16(dmodel):
    ctrl = MPCComp(dmodel)
    for s in ([1, 0, 0], [-1, 1, 1], [0, 0, -1], [1, -1, 1]):
        x = 0.2 * np.array(s, dtype=float)
        r = ctrl.step(x, np.zeros((3, 3)))
        np.testing.assert_allclose(dmodel.Bd @ np.array(r.u_f), -dmodel.Kd @ np.sign(x),
                                   atol=1e-12)
        np.testing.assert_allclose(r.u, np.array(r.u_c) + np.array(r.u_f), atol=1e-12)


def test_no_compensation_and_paper_sign_at_rest(dmodel):
    xbar = np.tile([0.3, 0.0, 0.0], (3, 1))
    r = MPCComp(dmodel).step(np.zeros(3), xbar)
    assert r.u_f == (0.0, 0.0, 0.0)  # sgn(0) = 0: no compensation at rest (F 0 = 0 exactly)
    r = MPCComp(dmodel, compensation=False).step([0.2, 0.1, 0.5], xbar)
    assert r.u_f == (0.0, 0.0, 0.0)
    u_ref, _, _ = reference_u(dmodel, np.array([0.2, 0.1, 0.5]), xbar, compensation=False)
    np.testing.assert_allclose(r.u, u_ref, atol=1e-6)


def test_reference_sign_at_rest(dmodel):
    ctrl = MPCComp(dmodel, MPCTuning(sign_at_rest="reference", sign_threshold=(0.01, 0.01, 0.05)))
    xbar = np.tile([0.3, -0.2, 0.0], (3, 1))
    x = np.array([0.0, 0.005, 0.0])
    r = ctrl.step(x, xbar)
    assert r.sgn == (1.0, -1.0, 0.0)
    u_ref, _, _ = reference_u(dmodel, x, xbar, sgn=[1.0, -1.0, 0.0])
    np.testing.assert_allclose(r.u, u_ref, atol=1e-6)
    assert ctrl.step([0.02, 0.0, 0.0], xbar).sgn == (1.0, -1.0, 0.0)
    assert ctrl.step([-0.02, 0.0, 0.0], xbar).sgn == (-1.0, -1.0, 0.0)


def test_steady_state_ubar(dmodel):
    ctrl = MPCComp(dmodel, MPCTuning(ubar="steady"))
    xbar = np.array([[0.3, 0.2, 0.5], [0.35, 0.2, 0.4], [0.4, 0.1, 0.3]])
    x = np.array([0.1, -0.05, 0.2])
    Bi = np.linalg.inv(dmodel.Bd)
    ubar = np.array([Bi @ ((np.eye(3) - dmodel.Ad) @ xr) for xr in xbar])
    ubar[0] += -Bi @ dmodel.Kd @ np.sign(xbar[0])
    u_ref, _, _ = reference_u(dmodel, x, xbar, ubar=ubar)
    np.testing.assert_allclose(ctrl.step(x, xbar).u, u_ref, atol=1e-6)
    # and the same via ubar="given"
    given = MPCComp(dmodel, MPCTuning(ubar="given"))
    np.testing.assert_allclose(given.step(x, xbar, ubar).u, u_ref, atol=1e-6)
    with pytest.raises(ValueError, match="ubar"):
        given.step(x, xbar)


def test_other_horizons_and_weights(dmodel):
    rng = np.random.default_rng(5)
    for H_p, H_u in ((1, 1), (5, 2), (10, 4)):
        Q, R = np.diag([50.0, 80.0, 5.0]), np.diag([0.02, 0.01, 0.05])
        for solver in ("ipm", "active_set"):
            ctrl = MPCComp(dmodel, MPCTuning(Q=Q, R=R, H_p=H_p, H_u=H_u, solver=solver))
            for _ in range(200):
                x = rng.normal(size=3) * 0.5
                xbar = rng.normal(size=(H_p, 3)) * 1.5
                u_ref, _, _ = reference_u(dmodel, x, xbar, Q=Q, R=R, H_p=H_p, H_u=H_u)
                r = ctrl.step(x, xbar)
                assert r.status == Status.SOLVED
                np.testing.assert_allclose(r.u, u_ref, atol=1e-6)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e9])
def test_bad_inputs_give_status_and_bounded_u(dmodel, bad):
    ctrl = MPCComp(dmodel)
    xbar = np.tile([0.5, 0.0, 1.0], (3, 1))
    good = ctrl.step([0.1, 0.0, 0.2], xbar)
    plan = ctrl.plan()
    assert good.status == Status.SOLVED
    np.testing.assert_allclose(plan[0], good.u, atol=1e-12)
    for where in ("x", "xbar"):
        ctrl.step([0.1, 0.0, 0.2], xbar)
        plan = ctrl.plan()
        x = np.array([0.1, bad, 0.2]) if where == "x" else np.array([0.1, 0.0, 0.2])
        xb = xbar.copy()
        if where == "xbar":
            xb[2, 1] = bad
        r = ctrl.step(x, xb)
        assert r.status == Status.INVALID_INPUT and r.fallback
        # fallback: the previous plan shifted one step, clipped
        np.testing.assert_allclose(r.u, np.clip(plan[1], -6, 6), atol=1e-12)
        assert all(math.isfinite(v) and abs(v) <= 6.0 for v in r.u)
    # plan used up -> zero volts, never NaN
    for _ in range(4):
        r = ctrl.step([bad, 0, 0], xbar)
    assert r.u == (0.0, 0.0, 0.0)
    # a fresh controller with no plan falls back to zero
    r = MPCComp(dmodel).step([bad, 0, 0], xbar)
    assert r.fallback and r.u == (0.0, 0.0, 0.0)


def test_large_but_valid_reference_saturates(dmodel):
    r = MPCComp(dmodel).step(np.zeros(3), np.full((3, 3), 1e5))
    assert r.status == Status.SOLVED
    assert max(abs(v) for v in r.u) == pytest.approx(6.0, abs=1e-9)


def test_iteration_limit(dmodel):
    ctrl = MPCComp(dmodel, MPCTuning(max_iter=1))
    r = ctrl.step([0.0, 0.0, 0.0], np.full((3, 3), 3.0))
    assert r.status == Status.MAX_ITER and r.iterations == 1
    assert all(math.isfinite(v) and abs(v) <= 6.0 for v in r.u)


def test_tuning_validation(dmodel):
    with pytest.raises(ParameterError, match="H_p"):
        MPCTuning(H_p=2, H_u=3)
    with pytest.raises(ParameterError, match="Q"):
        MPCTuning(Q=-1.0)
    with pytest.raises(ParameterError, match="bound"):
        MPCTuning(bound="all")
    with pytest.raises(ParameterError, match="u_max"):
        MPCTuning(u_max=0.0)
    with pytest.raises(ParameterError, match="Q"):
        MPCComp(dmodel, MPCTuning(Q=0.0, R=0.0))
    with pytest.raises(ValueError, match="xbar"):
        MPCComp(dmodel).step([0, 0, 0], np.zeros((2, 3)))


def test_iteration_counts_repeat_exactly(dmodel):
    """Iterations are the solvers' exact regression measure: identical run to run."""
    import bench  # benchmarks/bench.py

    inst = bench.make_instances(n_random=200)
    totals = []
    for _ in range(2):
        for solver in ("ipm", "active_set"):
            ctrl = MPCComp(dmodel, MPCTuning(solver=solver))
            totals.append([ctrl.step(inst.x[k], inst.xbar[k]).iterations
                           for k in range(len(inst))])
    # exact is right: integers, the same process and QP data; across CPUs the data differ in
    # their last bits (numpy builds H), so counts are bounded, not pinned: here at most 6 and
    # 7 (the same with OpenBLAS's Nehalem kernels), far inside the limits
    assert totals[0] == totals[2] and totals[1] == totals[3]
    assert max(totals[0]) <= 25 and max(totals[1]) <= 4 * 3  # IPM / active-set limits
