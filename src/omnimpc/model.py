"""Continuous robot model (eqs. 1-14): body dynamics, wheel and pose kinematics.

State x = [v, v_n, w] (body velocities, REP-103: v along body x, v_n along
body y, w yaw rate CCW), input u = [u1, u2, u3] motor voltages [V]:

    dx/dt = A x + B u + K sgn(x)                                   (13)

(+ Kw sgn(G'x) with friction at the wheels, docs/model.md sec. 11.)

Derivation (inductance neglected, L_a/R_a ~ 66 us << T_s): body forces are
G f (eqs. 7-9), wheel rim speeds G' x, f_i = T_i/r (10), T_i = l K_t i_a (12),
i_a = (u - K_v l G'x/r)/R_a (11 with L_a = 0), hence

    A = -Minv (k_d G G' + diag(B))    k_d = l^2 K_t K_v / (R_a r^2)
    B =  Minv G l K_t / (R_a r)
    K = -Minv diag(C)                 Minv = diag(1/M, 1/M, 1/I_n)

Deviations from the printed paper (typos; the derivation above is used):
  * A[0,0] is printed +3 l^2 K_t^2/(2 M R_a r^2) - B_v/M: the sign of the
    first term must be negative (as in A[1,1]); printed A is unstable in v.
  * A[2,2] is printed with J; it is I_n.
  * The printed A uses K_t^2 where the derivation gives K_t K_v (equal in
    Table I); the code uses K_t K_v.
  * B[1,0] is printed -1 (times l K_t/(R_a r)); it is -1/M.
  * Eq. (3) gives wheel 1 a + sign in the v_n row; eq. (8) (F_vn = -f1 + ...)
    and power balance make it -2r/3.  The dynamic model (7)-(9) is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import RobotParams, wheel_matrix

__all__ = [
    "ContinuousModel",
    "continuous_model",
    "wheel_matrix",
    "wheel_speeds",
    "body_twist",
    "round_off_zero",
    "rotation",
    "pose_rate",
    "integrate_pose",
]


@dataclass(frozen=True)
class ContinuousModel:
    """Matrices of eq. (13) for one robot.

    Attributes
    ----------
    A : ndarray (3, 3)
        State matrix [1/s].
    B : ndarray (3, 3)
        Input matrix [(m/s^2)/V, (m/s^2)/V, (rad/s^2)/V by row].
    K : ndarray (3, 3)
        Coulomb matrix, multiplies sgn(x) [m/s^2, m/s^2, rad/s^2 by row].
    params : RobotParams
        The robot they came from.
    Kw : ndarray (3, 3) or None
        Coulomb friction at the wheels, multiplies sgn(G' x) (the signs of the
        wheel speeds): Kw = -Minv G diag(Cw) / r (docs/model.md sec. 11).  Zeros
        without wheel friction.
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    params: RobotParams
    Kw: np.ndarray | None = None


def drive_gains(params: RobotParams) -> tuple[float, float]:
    """Wheel-force gains of eqs. (10)-(12) with L_a = 0.

    Returns ``(k_u, k_d)``: f = k_u u - k_d (G' x) with k_u = l K_t/(R_a r)
    [N/V] and k_d = l^2 K_t K_v/(R_a r^2) [N s/m].
    """
    p = params
    return p.l * p.K_t / (p.R_a * p.r), p.l**2 * p.K_t * p.K_v / (p.R_a * p.r**2)


def continuous_model(params: RobotParams) -> ContinuousModel:
    """A, B, K of eq. (13) from first principles (see the module docstring)."""
    G = wheel_matrix(params.b, params.delta)
    k_u, k_d = drive_gains(params)
    Minv = np.diag(1.0 / np.diag(params.mass_matrix))
    A = -Minv @ (k_d * G @ G.T + np.diag(params.B_body))
    if np.any(params.B_wheel > 0):  # viscous friction at the wheels (docs/model.md sec. 11)
        A = A - Minv @ G @ np.diag(params.B_wheel) @ G.T / params.r**2
    B = Minv @ G * k_u
    K = -Minv @ np.diag(params.C_body)
    Kw = -Minv @ G @ np.diag(params.C_wheel) / params.r
    return ContinuousModel(A=A, B=B, K=K, params=params, Kw=Kw)


def wheel_speeds(params: RobotParams, twist: np.ndarray) -> np.ndarray:
    """Wheel angular speeds [rad/s] (wheel shaft, after the gear) for body twist [v, v_n, w].

    Rim speeds are G' x (power balance with eqs. 7-9); the rotor turns l times faster.
    Accepts shape (3,) or (N, 3).
    """
    G = wheel_matrix(params.b, params.delta)
    return np.asarray(twist, dtype=float) @ G / params.r


def body_twist(params: RobotParams, omega: np.ndarray) -> np.ndarray:
    """Body twist [v, v_n, w] [m/s, m/s, rad/s] from wheel angular speeds [rad/s].

    The inverse of :func:`wheel_speeds`; for delta = 30 deg it is eq. (3) with
    the wheel-1 sign of eq. (8).  Accepts shape (3,) or (N, 3).
    """
    G = wheel_matrix(params.b, params.delta)
    x = np.linalg.solve(G.T, params.r * np.asarray(omega, dtype=float).T).T
    # A component that is exactly 0 (a stuck axis: wheels 2 and 3 at the same count give
    # v = 0) comes out of the solve as +-1e-18 with a sign that depends on the LAPACK
    # kernel of the CPU, and MPC-COMP's sgn(x) (eq. 16) turns that sign into a full
    # friction-compensation voltage.  The solve's forward error is at most
    # ~3n eps (|G'^-1| |G'| |x|)_i (partial pivoting, n = 3; Skeel's bound); 16 eps of it
    # is zero, while one encoder count is ~1e-6 m/s or more: below it, exactly 0.
    skeel = np.abs(np.linalg.inv(G.T)) @ np.abs(G.T)
    return round_off_zero(x, np.abs(x) @ skeel.T)


def round_off_zero(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``x`` with the components at or below 16 eps ``scale`` set to exactly 0.

    ``scale`` bounds what the rounding errors of ``x`` are relative to (e.g. |A| |x| + |B| |u|
    for x = A x + B u); 16 eps of it is round-off, whose sign depends on the CPU's kernels
    (FMA or not), and a sgn(x) of eq. (16) must not see it.
    """
    x = np.asarray(x, dtype=float)
    return np.where(np.abs(x) <= 16.0 * np.finfo(float).eps * np.asarray(scale), 0.0, x)


def rotation(theta: float) -> np.ndarray:
    """R_o(theta) of eq. (2): world -> body coordinates."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def pose_rate(pose: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """d[x_r, y_r, theta]/dt = R_o(theta)' [v, v_n, w] (eq. 1) [m/s, m/s, rad/s]."""
    return rotation(float(pose[2])).T @ np.asarray(twist, dtype=float)


def integrate_pose(pose: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """Pose after ``dt`` [s] under a constant body twist: the exact flow of eq. (1).

    With the twist held, the robot moves on a circle (a line when w = 0); this
    is the closed-form SE(2) exponential, exact for any dt.
    """
    x, y, theta = (float(c) for c in pose)
    v, vn, w = (float(c) for c in twist)
    wt = w * dt
    if abs(wt) < 1e-6:  # series of sin(wt)/w and (1 - cos(wt))/w
        s_over = dt * (1.0 - wt * wt / 6.0)
        c_over = dt * (wt / 2.0 - wt**3 / 24.0)
    else:
        s_over = math.sin(wt) / w
        c_over = (1.0 - math.cos(wt)) / w
    dx_body = s_over * v - c_over * vn
    dy_body = c_over * v + s_over * vn
    c, s = math.cos(theta), math.sin(theta)
    return np.array([x + c * dx_body - s * dy_body, y + s * dx_body + c * dy_body, theta + wt])
