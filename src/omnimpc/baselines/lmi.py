"""MPC-LMI: the baseline of the paper's Sec. IV-B (its reference [10]).

Araújo, Conceição, Oliveira, Pitanga, "Model Predictive Control based on
LMIs Applied to an Omni-Directional Mobile Robot", IFAC World Congress 2011.

Incremental model (the sgn term is neglected in the prediction):

    dx(k+1) = A_d dx(k) + B_d du(k),     y(k+1) = y(k) + dx(k+1),  y = x

Cost over the horizon, for a move sequence dU = [du(k), ..., du(k+N_u-1)]:

    J(k) = sum_{i=1..N_y} |y(k+i) - r(k+i)|_Q^2 + sum_{j=0..N_u-1} |du(k+j)|_R^2

J(k) <= gamma is written, by a Schur complement, as the LMI

    [[gamma, e'], [e, I]] >= 0,   e = [Q_c^1/2 (Y - R); R_c^1/2 dU]   (affine in dU)

A second move sequence dUf, planned at k+1 from the state dU's first move
leads to, has the bound J(k+1) <= gamma_f by the same LMI.  With
gamma_prev >= gamma >= gamma_f and gamma >= gamma_eps the bound cannot
increase from step to step while it is above gamma_eps (the 2011 paper's
stability argument).  Limits: |u(k+j)| <= u_max on both sequences,
|du| <= du_max.  Objective: min gamma_f.  The first move du(k) is applied.

gamma itself is not in the objective, so the solver may return any
feasible value; the step reports the least one the solution admits,
gamma* = max(J(k; dU*), gamma_f*, gamma_eps) (<= the solver's gamma <=
gamma_prev), and the next step's gamma_prev is this gamma*.

Set up once with cvxpy Parameters (x(k), dx(k), u(k-1), the references,
gamma_prev) and solved each step by Clarabel (an interior-point conic
solver); SCS is the fallback solver.  When the reference changes between
steps the monotonicity constraint does not apply (the cost is a different
function), so gamma_prev is released (set to ``gamma_free``).  If a solve is
infeasible or fails, it is retried once with gamma_prev released; if that
fails too the previous voltage is held (du = 0), clipped, and the result is
flagged ``fallback``.

The references beyond k+N_y needed by the k+1 plan repeat the last one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .._core import DEFAULT_U_MAX
from ..contracts import ControlResult, Status
from ..discretize import DiscreteModel
from ..errors import ParameterError

__all__ = ["LMITuning", "MPCLMI", "LMIResult"]


@dataclass
class LMIResult(ControlResult):
    """A step of MPC-LMI: the runner's fields plus the cost bounds."""

    gamma: float = math.nan
    gamma_f: float = math.nan
    retried: bool = False


@dataclass(frozen=True)
class LMITuning:
    """Tuning of MPC-LMI; defaults: the 2014 comparison (N_y = N_u = 3, Q = 100 I,
    R = 0.01 I, |u| <= 6 V) and the 2011 paper (|du| <= 1 V, gamma_eps = 800).

    Attributes
    ----------
    Q, R : float
        Output and move weights (scalar x I).
    N_y, N_u : int
        Output and control horizons [samples].
    u_max, du_max : float
        Amplitude [V] and rate [V per sample] limits.
    gamma_eps : float
        Floor of the cost bound.
    gamma_free : float
        Stands for "no bound" on gamma (when released).
    solver : str
        cvxpy solver name, default "CLARABEL".
    """

    Q: float = 100.0
    R: float = 0.01
    N_y: int = 3
    N_u: int = 3
    u_max: float = DEFAULT_U_MAX
    du_max: float = 1.0
    gamma_eps: float = 800.0
    gamma_free: float = 1e9
    solver: str = "CLARABEL"

    def __post_init__(self) -> None:
        for name in ("Q", "R", "u_max", "du_max", "gamma_eps", "gamma_free"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "must be a finite number > 0")
        if not (1 <= self.N_u <= self.N_y <= 20):
            raise ParameterError("N_u", self.N_u, f"need 1 <= N_u <= N_y = {self.N_y} <= 20")
        if self.solver not in cp.installed_solvers():
            raise ParameterError("solver", self.solver,
                                 f"not installed (have {cp.installed_solvers()})")


def incremental_prediction(model: DiscreteModel, N_y: int, N_u: int):
    """Y = Fx dx(k) + Fy y(k) + G dU for the incremental model (moves held at 0 after N_u)."""
    A, B = model.Ad, model.Bd
    n = 3
    Fx = np.zeros((n * N_y, n))
    Fy = np.zeros((n * N_y, n))
    G = np.zeros((n * N_y, n * N_u))
    # dx(k+i) = A^i dx + sum_{j<i} A^(i-1-j) B du_j ;  y(k+i) = y + sum_{m=1..i} dx(k+m)
    Apow = [np.linalg.matrix_power(A, i) for i in range(N_y + 1)]
    for i in range(1, N_y + 1):
        rows = slice(n * (i - 1), n * i)
        Fy[rows] = np.eye(n)
        Fx[rows] = sum(Apow[m] for m in range(1, i + 1))
        for j in range(min(i, N_u)):
            # du_j enters dx(k+m) for m > j with A^(m-1-j) B
            G[rows, n * j : n * j + n] = sum(Apow[m - 1 - j] for m in range(j + 1, i + 1)) @ B
    return Fx, Fy, G


class MPCLMI:
    """MPC-LMI of Araújo et al. (2011) behind the runner's step interface.

    ``step(x, xbar)`` takes x(k) [m/s, m/s, rad/s] and references
    x(k+1..k+N_y) (rows); returns a :class:`~omnimpc.loop.ControlResult`
    whose ``gamma`` and ``gamma_f`` attributes are the optimal bounds.
    """

    def __init__(self, model: DiscreteModel, tuning: LMITuning | None = None,
                 name: str = "MPC-LMI") -> None:
        t = tuning or LMITuning()
        self.model, self.tuning, self.name = model, t, name
        self.H_p = t.N_y
        n, Ny, Nu = 3, t.N_y, t.N_u
        Fx, Fy, G = incremental_prediction(model, Ny, Nu)
        self._pred = (Fx, Fy, G)
        sq, sr = math.sqrt(t.Q), math.sqrt(t.R)

        self.p_dx = cp.Parameter(n, name="dx")
        self.p_y = cp.Parameter(n, name="y")
        self.p_u_prev = cp.Parameter(n, name="u_prev")
        self.p_ref = cp.Parameter(n * Ny, name="ref")  # r(k+1..k+N_y)
        self.p_ref_next = cp.Parameter(n * Ny, name="ref_next")  # r(k+2..k+1+N_y)
        self.p_gamma_prev = cp.Parameter(nonneg=True, name="gamma_prev")

        dU = cp.Variable(n * Nu, name="dU")
        dUf = cp.Variable(n * Nu, name="dUf")
        gamma = cp.Variable(name="gamma")
        gamma_f = cp.Variable(name="gamma_f")

        def lmi(bound, dx0, y0, moves, ref):
            e = cp.hstack([sq * (Fx @ dx0 + Fy @ y0 + G @ moves - ref), sr * moves])
            m = e.shape[0]
            col = cp.reshape(e, (m, 1), order="F")
            return cp.bmat([[cp.reshape(bound, (1, 1), order="F"), col.T],
                            [col, np.eye(m)]]) >> 0

        # state at k+1 after the first move of dU
        dx1 = model.Ad @ self.p_dx + model.Bd @ dU[:n]
        y1 = self.p_y + dx1

        def amplitude(u0, moves):
            cum = np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n))  # u(k+j) = u0 + sum du
            u = cp.hstack([u0] * Nu) + cum @ moves
            return [u <= t.u_max, u >= -t.u_max]

        cons = [
            lmi(gamma, self.p_dx, self.p_y, dU, self.p_ref),
            lmi(gamma_f, dx1, y1, dUf, self.p_ref_next),
            gamma <= self.p_gamma_prev,
            gamma >= gamma_f,
            gamma >= t.gamma_eps,
            cp.abs(dU) <= t.du_max,
            cp.abs(dUf) <= t.du_max,
            *amplitude(self.p_u_prev, dU),
            *amplitude(self.p_u_prev + dU[:n], dUf),
        ]
        self.problem = cp.Problem(cp.Minimize(gamma_f), cons)
        if not self.problem.is_dpp():  # parameters must enter affinely for one-time setup
            raise RuntimeError("MPC-LMI problem is not DPP")
        self._vars = (dU, dUf, gamma, gamma_f)
        self.reset()

    def reset(self) -> None:
        """Back to rest: u(k-1) = 0, no previous state, gamma released."""
        self.u_prev = np.zeros(3)
        self.x_prev = None
        self.ref_prev = None
        self.gamma_prev = self.tuning.gamma_free
        self.history: list[tuple[float, float]] = []  # (gamma, gamma_f) per solved step

    def _solve(self) -> bool:
        try:
            self.problem.solve(solver=self.tuning.solver)
        except cp.error.SolverError:
            return False
        return self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)

    def step(self, x, xbar) -> ControlResult:
        """One MPC-LMI step (one conic solve, or two on a retry)."""
        t0 = time.perf_counter()
        t = self.tuning
        x = np.asarray(x, dtype=float)
        xbar = np.asarray(xbar, dtype=float).reshape(-1, 3)
        if xbar.shape[0] != t.N_y:
            raise ValueError(f"xbar: {xbar.shape[0]} rows, expected N_y = {t.N_y}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xbar))):
            return self._hold(Status.INVALID_INPUT, t0)
        dx = np.zeros(3) if self.x_prev is None else x - self.x_prev
        ref = xbar.reshape(-1)
        if self.ref_prev is None or not np.allclose(ref, self.ref_prev, atol=1e-12):
            self.gamma_prev = t.gamma_free  # a new reference: a new cost function
        self.p_dx.value, self.p_y.value, self.p_u_prev.value = dx, x, self.u_prev
        self.p_ref.value = ref
        self.p_ref_next.value = np.concatenate([ref[3:], ref[-3:]])
        self.p_gamma_prev.value = self.gamma_prev
        ok = self._solve()
        retried = False
        if not ok and self.gamma_prev < t.gamma_free:
            self.p_gamma_prev.value = t.gamma_free
            ok, retried = self._solve(), True
        self.x_prev, self.ref_prev = x, ref
        if not ok:
            return self._hold(Status.NUMERICAL, t0)
        dU, _, _, gamma_f = self._vars
        du = np.clip(dU.value[:3], -t.du_max, t.du_max)
        u = np.clip(self.u_prev + du, -t.u_max, t.u_max)
        self.u_prev = u
        g_f = float(gamma_f.value)
        gamma = max(self.cost(dx, x, dU.value, ref), g_f, t.gamma_eps)
        self.gamma_prev = gamma
        self.history.append((gamma, g_f))
        stats = self.problem.solver_stats
        return LMIResult(u=tuple(u), u_c=tuple(u), status=Status.SOLVED,
                         iterations=int(stats.num_iters or 0), fallback=False,
                         solve_time=time.perf_counter() - t0, gamma=gamma, gamma_f=g_f,
                         retried=retried)

    def cost(self, dx, y, dU, ref) -> float:
        """J(k) of a move sequence dU from state (dx, y) for references ref (stacked)."""
        Fx, Fy, G = self._pred
        e = Fx @ dx + Fy @ y + G @ dU - ref
        return float(self.tuning.Q * e @ e + self.tuning.R * dU @ dU)

    def _hold(self, status: int, t0: float) -> ControlResult:
        u = np.clip(self.u_prev, -self.tuning.u_max, self.tuning.u_max)
        return ControlResult(u=tuple(u), u_c=tuple(u), status=status, fallback=True,
                             solve_time=time.perf_counter() - t0)
