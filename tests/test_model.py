"""The model against the paper's printed formulas (typos fixed) and independent integration."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from omnimpc import TABLE_I
from omnimpc.discretize import discretize
from omnimpc.model import body_twist, continuous_model, integrate_pose, pose_rate, wheel_speeds


def printed_matrices(p):
    """A, B, K as printed in Sec. II-C, with the three typos fixed (see model.py)."""
    c = p.l**2 * p.K_t**2 / (p.R_a * p.r**2)
    A = np.diag([-3 * c / (2 * p.M) - p.B_v / p.M,  # printed '+': typo
                 -3 * c / (2 * p.M) - p.B_vn / p.M,
                 -3 * p.b**2 * c / p.I_n - p.B_w / p.I_n])  # printed J: typo
    cd, sd = math.cos(p.delta), math.sin(p.delta)
    B = p.l * p.K_t / (p.R_a * p.r) * np.array(
        [[0, cd / p.M, -cd / p.M],
         [-1 / p.M, sd / p.M, sd / p.M],  # printed -1: typo
         [p.b / p.I_n, p.b / p.I_n, p.b / p.I_n]])
    K = np.diag([-p.C_v / p.M, -p.C_vn / p.M, -p.C_w / p.I_n])
    return A, B, K


def test_first_principles_match_printed_formulas():
    m = continuous_model(TABLE_I)
    A, B, K = printed_matrices(TABLE_I)
    np.testing.assert_allclose(m.A, A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(m.B, B, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(m.K, K, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.diag(m.A), [-7.51, -7.18, -8.38], atol=0.005)


def _integrate(m, x0, u, s, T):
    sol = solve_ivp(lambda t, x: m.A @ x + m.B @ u + m.K @ s, (0, T), x0,
                    method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:, -1]


@pytest.mark.parametrize("T_s", [0.01, 0.05, 0.2])
def test_zoh_matches_fine_integration(T_s):
    m = continuous_model(TABLE_I)
    d = discretize(m, T_s)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x0, u = rng.normal(size=3), rng.uniform(-6, 6, 3)
        s = np.sign(rng.normal(size=3))
        expected = _integrate(m, x0, u, s, T_s)
        np.testing.assert_allclose(d.Ad @ x0 + d.Bd @ u + d.Kd @ s, expected, atol=1e-10)
    assert np.linalg.matrix_rank(d.Bd) == 3


def test_zoh_closed_form_when_A_invertible():
    m = continuous_model(TABLE_I)
    d = discretize(m)
    inv = np.linalg.inv(m.A) @ (d.Ad - np.eye(3))
    np.testing.assert_allclose(d.Bd, inv @ m.B, atol=1e-12)
    np.testing.assert_allclose(d.Kd, inv @ m.K, atol=1e-12)


def test_zoh_general_geometry():
    p = TABLE_I.replace(delta=math.radians(20))  # G G' no longer diagonal
    m = continuous_model(p)
    # (G G')[1, 2] = b (2 sin(delta) - 1) couples v_n and w
    assert abs(m.A[1, 2]) > 1e-3 and abs(m.A[2, 1]) > 1e-3
    d = discretize(m, 0.05)
    x0, u, s = np.array([0.3, -0.2, 1.0]), np.array([1.0, -2.0, 3.0]), np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(d.Ad @ x0 + d.Bd @ u + d.Kd @ s, _integrate(m, x0, u, s, 0.05),
                               atol=1e-10)


def test_wheel_kinematics_round_trip():
    rng = np.random.default_rng(3)
    twists = rng.normal(size=(50, 3))
    np.testing.assert_allclose(body_twist(TABLE_I, wheel_speeds(TABLE_I, twists)), twists,
                               atol=1e-12)


def test_body_twist_of_a_stuck_axis_is_exactly_zero():
    # wheels 2 and 3 at the same count: v is 0, and must be exactly 0 whatever the LAPACK
    # kernel (MPC-COMP takes sgn(v), eq. 16); one count of difference is not rounded away
    q = 2 * math.pi / (512 * 4 * 19 * TABLE_I.T_s)  # one count per sample [rad/s]
    for a in range(-40, 41):
        for d in range(-3, 4):
            x = body_twist(TABLE_I, q * np.array([a, a + d, a + d], dtype=float))
            assert x[0] == 0.0, (a, d, x)
            assert body_twist(TABLE_I, q * np.array([a, a + d + 1, a + d], dtype=float))[0] > 0
    assert np.all(body_twist(TABLE_I, np.full((4, 3), 7 * q))[:, :2] == 0.0)  # pure rotation


def test_wheel_kinematics_is_eq3_with_wheel1_sign_of_eq8():
    p = TABLE_I
    r, b = p.r, p.b
    eq3 = np.array([[0, r * math.sqrt(3) / 3, -r * math.sqrt(3) / 3],
                    [-2 * r / 3, r / 3, r / 3],  # printed +2r/3 (sign of eq. 8 used)
                    [r / (3 * b), r / (3 * b), r / (3 * b)]])
    omega = np.array([3.0, -1.0, 2.0])
    np.testing.assert_allclose(body_twist(p, omega), eq3 @ omega, atol=1e-12)


def test_pose_rate_eq1():
    np.testing.assert_allclose(pose_rate([0, 0, math.pi / 2], [1.0, 0.0, 0.5]), [0, 1, 0.5],
                               atol=1e-15)


def test_constant_twist_draws_exact_circle():
    v, vn, w = 0.4, 0.1, 0.8
    pose = np.array([0.2, -0.1, 0.3])
    # centre and radius of eq. (1)'s solution for a constant twist
    R = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    centre = pose[:2] + R @ np.array([-vn / w, v / w])
    radius = math.hypot(v, vn) / w
    p = pose
    for k in range(1, 400):
        p = integrate_pose(p, [v, vn, w], 0.05)
        assert abs(np.linalg.norm(p[:2] - centre) - radius) < 1e-12
        assert p[2] == pytest.approx(0.3 + w * 0.05 * k, abs=1e-12)
    # and against a fine numerical integration of eq. (1)
    sol = solve_ivp(lambda t, q: pose_rate(q, [v, vn, w]), (0, 2.0), pose, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(integrate_pose(pose, [v, vn, w], 2.0), sol.y[:, -1], atol=1e-9)
