"""The robot's drive: DC motors on a gearbox, from voltage to traction force (eqs. 10-12).

Per wheel, with gear ratio l and wheel radius r, the armature obeys eq. (11),
L_a di/dt = u - R_a i - K_v l omega (omega the wheel speed = rim speed / r),
and the traction force at the rim is f = l K_t i / r (eqs. 10, 12).  With
the inductance neglected (the controller's model, eq. 13) i follows u at
once and f = k_u u - k_d (rim speed) with the gains of
:func:`omnimpc.model.drive_gains`.  Used by the simulated plant; a physics
engine applies the same law as a torque.
"""

from __future__ import annotations

import math

from .model import drive_gains
from .params import RobotParams

__all__ = ["Motors"]


class Motors:
    """Three identical motors.  ``electrical``: integrate the armature current (L_a)."""

    def __init__(self, params: RobotParams, electrical: bool = False) -> None:
        self.params = params
        self.electrical = bool(electrical)
        self.k_u, self.k_d = drive_gains(params)

    def forces(self, u, rim, current) -> list[float]:
        """Traction forces f [N] at rim speeds ``rim`` [m/s] (eqs. 10-12); ``current`` [A]
        is used when ``electrical``."""
        if not self.electrical:
            return [self.k_u * u[i] - self.k_d * rim[i] for i in range(3)]
        p = self.params
        return [p.l * p.K_t * c / p.r for c in current]

    def steady_current(self, u, rim) -> list[float]:
        """Armature currents [A] once L_a di/dt has died out, eq. (11) with di/dt = 0."""
        p = self.params
        return [(u[i] - p.K_v * p.l * rim[i] / p.r) / p.R_a for i in range(3)]

    def current(self, u, h: float, rim, i_now, mean: bool) -> list[float]:
        """Armature current from eq. (11), L di/dt = u - R i - e, solved exactly over h [s]
        from ``i_now`` with the back-emf e of rim speeds ``rim`` held: its value after h, or
        (``mean``) its mean over the step."""
        p = self.params
        tau = p.L_a / p.R_a
        decay = math.exp(-h / tau) if tau > 0 else 0.0
        w = tau / h * (1.0 - decay) if mean else decay
        i_ss = self.steady_current(u, rim)
        return [i_ss[i] + (i_now[i] - i_ss[i]) * w for i in range(3)]
