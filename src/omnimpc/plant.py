"""Simulated robot: body dynamics with stick-slip friction, motors, encoders.

What it adds to the controller's model (eq. 13):

* stick-slip: an axis at rest stays at rest while its net drive force is at
  most the static level ``Cs_*`` (>= Coulomb ``C_*``); a moving axis feels
  Coulomb ``C sgn(vel)`` + viscous ``B vel``, and Coulomb friction never
  pushes it through zero (a crossing ends in a stick, then the break-away
  test decides);
* voltage saturation at +-u_max;
* optional armature dynamics L_a di/dt = u - R_a i - K_v w_rotor (eq. 11),
  integrated exactly over each step (its 66 us time constant needs no tiny
  step);
* optional encoder quantisation (counts per wheel revolution) and Gaussian
  wheel-speed noise, seeded;
* optional one-sample input delay (the radio link);
* its own parameters, which may differ from the controller's.

Friction acts per body axis, as in eqs. (4)-(6).  The integration step
``dt`` is independent of T_s: velocities by Heun's method with the friction
direction held over the step (convergence is tested), pose by the exact SE(2)
flow of eq. (1) with the step's mean twist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contracts import Measurement
from .encoder import Encoders
from .errors import InputError, ParameterError
from .model import body_twist, continuous_model, integrate_pose
from .motor import Motors
from .params import TABLE_I, RobotParams, wheel_matrix

__all__ = ["PlantConfig", "Plant", "Measurement", "checked_voltages"]


@dataclass(frozen=True)
class PlantConfig:
    """Options of the simulated robot.

    Attributes
    ----------
    dt : float
        Integration step [s], default 1e-3; independent of T_s but at most
        T_s (checked by :class:`Plant` against its ``RobotParams.T_s``).
    electrical : bool
        Integrate the armature current (L_a) instead of neglecting it. Default False.
    encoder_cpr : int or None
        Encoder counts per wheel revolution; velocities are then measured as
        count differences over the sample.  None (default): exact velocities.
    noise_std : float
        Std of Gaussian noise on measured wheel speeds [rad/s], default 0.
    input_delay : int
        Control samples between command and application: 0 (default) or 1.
    seed : int
        Seed of the noise generator.
    """

    dt: float = 1e-3
    electrical: bool = False
    encoder_cpr: int | None = None
    noise_std: float = 0.0
    input_delay: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt >= 1e-5):
            raise ParameterError("dt", self.dt, "must be a finite step >= 1e-5 s")
        if self.encoder_cpr is not None and (
            not isinstance(self.encoder_cpr, int) or self.encoder_cpr < 1
        ):
            raise ParameterError("encoder_cpr", self.encoder_cpr, "must be a positive integer")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ParameterError("noise_std", self.noise_std, "must be >= 0")
        if self.input_delay not in (0, 1):
            raise ParameterError("input_delay", self.input_delay, "must be 0 or 1")


def checked_voltages(u) -> np.ndarray:
    """``u`` as 3 finite voltages [V], or :class:`InputError`: a controller must never send
    anything else to a plant."""
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.shape != (3,) or not np.all(np.isfinite(u)):
        raise InputError(f"u = {u!r}: need 3 finite motor voltages [V]")
    return u


class Plant:
    """The simulated robot.  ``step(u)`` holds ``u`` for one sample and measures.

    Parameters
    ----------
    params : RobotParams
        The plant's true parameters (may differ from the controller's).
    config : PlantConfig
        Simulation options.
    """

    def __init__(self, params: RobotParams = TABLE_I, config: PlantConfig | None = None) -> None:
        self.params = params
        self.config = config or PlantConfig()
        if self.config.dt > params.T_s:
            raise ParameterError("dt", self.config.dt,
                                 f"must be <= RobotParams.T_s = {params.T_s!r} s (the sample)")
        tau = 1.0 / float(np.max(np.abs(np.linalg.eigvals(continuous_model(params).A))))
        if self.config.dt > tau:  # Heun's method diverges beyond dt = 2 tau
            raise ParameterError("dt", self.config.dt, f"must be <= the robot's fastest time "
                                 f"constant {tau:.3g} s (the integration would diverge)")
        G = wheel_matrix(params.b, params.delta)
        self._G = [[float(v) for v in row] for row in G]
        self.motors = Motors(params, self.config.electrical)
        self.encoders = Encoders(self.config.encoder_cpr, self.config.noise_std,
                                 self.config.seed)
        self._mass = (params.M, params.M, params.I_n)
        self._B = (params.B_v, params.B_vn, params.B_w)
        self._C = (params.C_v, params.C_vn, params.C_w)
        self._Cs = (params.Cs_v, params.Cs_vn, params.Cs_w)
        self.reset()

    def reset(self, pose=(0.0, 0.0, 0.0), x=(0.0, 0.0, 0.0)) -> None:
        """Place the robot at ``pose`` [m, m, rad] with body velocity ``x``, time 0."""
        self.t = 0.0
        self.pose = np.array(pose, dtype=float)
        self.x = [float(c) for c in x]
        self.current = [0.0, 0.0, 0.0]  # armature currents [A]
        if self.config.electrical:
            self.current = self.motors.steady_current([0.0, 0.0, 0.0], self._rim_speeds(self.x))
        self.wheel_angle = [0.0, 0.0, 0.0]  # wheel shaft angles [rad]
        self.encoders.reset(self.wheel_angle)
        self._u_pending = np.zeros(3)

    # -- physics ---------------------------------------------------------
    def _rim_speeds(self, x):
        G = self._G
        return [G[0][i] * x[0] + G[1][i] * x[1] + G[2][i] * x[2] for i in range(3)]

    def _accel(self, u, x, regime, current):
        """Body accelerations with the friction direction ``regime`` held (0: stuck)."""
        f = self.motors.forces(u, self._rim_speeds(x), current)
        G = self._G
        acc = [0.0, 0.0, 0.0]
        forces = [0.0, 0.0, 0.0]
        for j in range(3):
            F = G[j][0] * f[0] + G[j][1] * f[1] + G[j][2] * f[2]  # eqs. (7)-(9)
            forces[j] = F
            if regime[j] != 0.0:  # eqs. (4)-(6)
                acc[j] = (F - self._B[j] * x[j] - self._C[j] * regime[j]) / self._mass[j]
        return acc, forces

    def _substep(self, u, h):
        x_old = self.x
        el = self.config.electrical
        # each stage uses the current's mean over the step (the current settles
        # in L_a/R_a = 66 us, much faster than the step)
        motors = self.motors
        cur0 = motors.current(u, h, self._rim_speeds(x_old), self.current, mean=True) \
            if el else None
        regime = [math.copysign(1.0, v) if v != 0.0 else 0.0 for v in x_old]
        a1, forces = self._accel(u, x_old, regime, cur0)
        breakaway = False
        for j in range(3):
            if regime[j] == 0.0 and abs(forces[j]) > self._Cs[j]:
                regime[j] = math.copysign(1.0, forces[j])  # net drive beats static friction
                breakaway = True
        if breakaway:
            a1, _ = self._accel(u, x_old, regime, cur0)
        # Heun's method with the friction direction held over the step
        x_pred = [x_old[j] + h * a1[j] for j in range(3)]
        cur1 = motors.current(u, h, self._rim_speeds(x_pred), self.current, mean=True) \
            if el else None
        a2, _ = self._accel(u, x_pred, regime, cur1)
        x_new = [0.0, 0.0, 0.0]
        for j in range(3):
            nxt = x_old[j] + 0.5 * h * (a1[j] + a2[j])
            # Coulomb friction cannot drive the velocity through zero: stick
            x_new[j] = nxt if nxt * regime[j] > 0.0 else 0.0
        mean = [(x_old[j] + x_new[j]) * 0.5 for j in range(3)]
        self.pose = integrate_pose(self.pose, mean, h)
        rim = self._rim_speeds(mean)
        for i in range(3):
            self.wheel_angle[i] += rim[i] / self.params.r * h
        self.x = x_new
        if el:
            self.current = motors.current(u, h, self._rim_speeds(x_new), self.current,
                                          mean=False)

    # -- interface -------------------------------------------------------
    def step(self, u, T: float | None = None) -> Measurement:
        """Apply voltages ``u`` [V] for one sample ``T`` [s] (default T_s); measure.

        ``u`` is saturated at +-u_max.  Non-finite voltages raise
        :class:`InputError`: a controller must never send them.
        """
        u = checked_voltages(u)
        T = self.params.T_s if T is None else float(T)
        if self.config.input_delay:
            u, self._u_pending = self._u_pending, u
        u_applied = np.clip(u, -self.params.u_max, self.params.u_max)
        ua = [float(c) for c in u_applied]
        n_sub = max(1, round(T / self.config.dt))
        h = T / n_sub
        for _ in range(n_sub):
            self._substep(ua, h)
        self.t += T
        return self._measure(T, u_applied)

    def _measure(self, T: float, u_applied: np.ndarray) -> Measurement:
        exact_speeds = None
        if self.config.encoder_cpr is None:
            exact_speeds = np.array(self._rim_speeds(self.x)) / self.params.r
        omega = self.encoders.sample(self.wheel_angle, T, exact_speeds)
        exact = self.config.encoder_cpr is None and self.config.noise_std == 0.0
        return Measurement(
            x=np.array(self.x) if exact else body_twist(self.params, omega),
            pose=self.pose.copy(),
            u_applied=u_applied,
            t=self.t,
            wheel_speeds=omega,
        )

    @property
    def state(self) -> np.ndarray:
        """True body velocities [v, v_n, w] [m/s, m/s, rad/s]."""
        return np.array(self.x)
