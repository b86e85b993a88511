"""An independent formulation of the paper's QP (18)-(23), solved by quadprog.

Built from scratch, not from omnimpc.mpc: the predicted states are affine in
u_a = [u_c(k), ..., u_c(k+H_u-1), u_f(k)], so their maps are found by
simulating eq. (17) on the unit vectors; the cost (18) is assembled as a sum
of squares; u_f enters through the equality A_E u_a = b_E of eq. (22) and the
input bound through the rows of eq. (23).
"""

from __future__ import annotations

import numpy as np
import quadprog


def simulate(model, x0, U, H_p, H_u):
    """x(k+1..k+H_p) of eq. (17) for U = [u_c(k), ..., u_c(k+H_u-1)] (held after H_u)."""
    xs, x = [], np.asarray(x0, dtype=float)
    for i in range(H_p):
        x = model.Ad @ x + model.Bd @ U[min(i, H_u - 1)]
        xs.append(x)
    return np.concatenate(xs)


def reference_u(model, x, xbar, *, Q=100.0, R=0.01, H_p=3, H_u=3, u_max=6.0,
                bound="first", ubar=None, sgn=None, compensation=True):
    """u(k) = u_c(k) + u_f(k) solving (18) with quadprog; returns (u, u_f, active)."""
    n = 3 * H_u + 3
    Q = np.asarray(Q) * np.eye(3) if np.ndim(Q) == 0 else np.asarray(Q)
    R = np.asarray(R) * np.eye(3) if np.ndim(R) == 0 else np.asarray(R)
    xbar = np.asarray(xbar, dtype=float).reshape(-1)
    ubar = np.zeros((H_u, 3)) if ubar is None else np.asarray(ubar, dtype=float).reshape(H_u, 3)
    s = np.sign(x) if sgn is None else np.asarray(sgn, dtype=float)

    def split(ua):
        return [ua[3 * j : 3 * j + 3] for j in range(H_u)], ua[3 * H_u :]

    # state prediction: X = c0 + J ua  (u_f does not enter eq. 17)
    c0 = simulate(model, x, [np.zeros(3)] * H_u, H_p, H_u)
    J = np.zeros((3 * H_p, n))
    for col in range(3 * H_u):
        e = np.zeros(n)
        e[col] = 1.0
        J[:, col] = simulate(model, np.zeros(3), split(e)[0], H_p, H_u)
    # input residuals: u(k) = u_c(k) + u_f, u(k+j) = u_c(k+j)
    L = np.zeros((3 * H_u, n))
    L[:, : 3 * H_u] = np.eye(3 * H_u)
    L[:3, 3 * H_u :] = np.eye(3)
    Qc = np.kron(np.eye(H_p), Q)
    Rc = np.kron(np.eye(H_u), R)
    # cost = |c0 + J ua - xbar|_Qc^2 + |L ua - ubar|_Rc^2 -> 1/2 ua' P ua - q' ua
    P = 2 * (J.T @ Qc @ J + L.T @ Rc @ L)
    q = -2 * (J.T @ Qc @ (c0 - xbar) - L.T @ Rc @ ubar.reshape(-1))
    # equality (22): B_d u_f = -K_d sgn(x)  (or u_f = 0 without compensation)
    AE = np.zeros((3, n))
    if compensation:
        AE[:, 3 * H_u :] = model.Bd
        bE = -model.Kd @ s
    else:
        AE[:, 3 * H_u :] = np.eye(3)
        bE = np.zeros(3)
    # inequalities (23): |u(k)| <= u_max (and |u_c(k+j)| <= u_max for "horizon")
    rows = [L[:3]] if bound == "first" else [L]
    AI = np.vstack(rows)
    C = np.vstack([AE, -AI, AI]).T  # quadprog: C' ua >= b
    b = np.concatenate([bE, -u_max * np.ones(AI.shape[0]), -u_max * np.ones(AI.shape[0])])
    # P is singular along u_f; u_f is pinned by the equality, so add its square
    # penalty |B_d u_f - b_E|^2 which is zero on the feasible set and makes P PD.
    P_pd = P + 2 * AE.T @ AE
    q_pd = q + 2 * AE.T @ bE
    sol = quadprog.solve_qp(P_pd, q_pd, C, b, meq=3)
    ua = sol[0]
    u_c, u_f = split(ua)
    u = u_c[0] + u_f
    active = bool(np.any(np.abs(np.abs(AI @ ua) - u_max) < 1e-7))
    return u, u_f, active
