"""What every closed-loop experiment shares: the simulated robot and the sample time."""

from __future__ import annotations

from ..params import RobotParams
from ..plant import Plant, PlantConfig

__all__ = ["ROBOT", "robot"]

# The simulated robot of Figs. 4-6: stick-slip friction (Cs = 1.25 C), armature
# dynamics, 512-line quadrature encoders on the motors (x4, gear 19 -> 38 912
# counts per wheel revolution), no noise, so runs are exactly repeatable.
ROBOT = PlantConfig(electrical=True, encoder_cpr=512 * 4 * 19)


def robot(params: RobotParams, config: PlantConfig = ROBOT, pose=(0.0, 0.0, 0.0)) -> Plant:
    """A fresh simulated robot at ``pose`` [m, m, rad], at rest."""
    plant = Plant(params, config)
    plant.reset(pose=pose)
    return plant
