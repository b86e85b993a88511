"""What every closed-loop experiment shares: the simulated robot and the sample time.

The robot is omnimpc's own plant (:class:`omnimpc.plant.Plant`, the default and
the paper's figures) or the MuJoCo robot (:class:`omnimpc.mujoco_robot.MuJoCoPlant`,
friction at the wheels, rollers, quantised encoders); :class:`PlantSpec` names
one and builds fresh copies of it.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ParameterError
from ..params import RobotParams
from ..plant import Plant, PlantConfig

__all__ = ["ROBOT", "robot", "PlantSpec", "PLANTS", "MODEL_PLANT"]

# The simulated robot of Figs. 4-6: stick-slip friction (Cs = 1.25 C), armature
# dynamics, 512-line quadrature encoders on the motors (x4, gear 19 -> 38 912
# counts per wheel revolution), no noise, so runs are exactly repeatable.
ROBOT = PlantConfig(electrical=True, encoder_cpr=512 * 4 * 19)

PLANTS = ("model", "mujoco")


@dataclass(frozen=True)
class PlantSpec:
    """Which robot an experiment drives.

    Attributes
    ----------
    kind : {"model", "mujoco"}
        omnimpc's plant (eq. 13 with stick-slip; ``model``, with ``model_config``)
        or the MuJoCo robot (``mujoco``, with ``mujoco_config``, a
        :class:`omnimpc.mujoco_robot.MuJoCoConfig`; None: its defaults).
    model_config : PlantConfig
    mujoco_config : MuJoCoConfig or None
    """

    kind: str = "model"
    model_config: PlantConfig = ROBOT
    mujoco_config: object = None

    def __post_init__(self) -> None:
        if self.kind not in PLANTS:
            raise ParameterError("plant", self.kind, f"must be one of {', '.join(PLANTS)}")

    @property
    def physics(self) -> bool:
        """A physics plant: velocities are never exactly 0 (Fig. 5's tolerance)."""
        return self.kind == "mujoco"

    def _mujoco_config(self):
        from ..mujoco_robot import MuJoCoConfig

        return self.mujoco_config or MuJoCoConfig()

    @property
    def encoder_cpr(self) -> int | None:
        """Counts per wheel revolution of the robot's encoders (None: exact)."""
        if self.kind == "mujoco":
            return self._mujoco_config().encoder_cpr
        return self.model_config.encoder_cpr

    @property
    def noise_std(self) -> float:
        """Noise of the measured wheel speeds [rad/s]."""
        if self.kind == "mujoco":
            return float(self._mujoco_config().noise_std)
        return float(self.model_config.noise_std)

    def controller_options(self) -> dict:
        """Sensor options for :func:`omnimpc.controllers.make_controller`."""
        return {"encoder_cpr": self.encoder_cpr, "noise_std": self.noise_std}

    def make(self, params: RobotParams, pose=(0.0, 0.0, 0.0)):
        """A fresh robot at ``pose`` [m, m, rad], at rest."""
        if self.kind == "mujoco":
            from ..mujoco_robot import MuJoCoPlant

            plant = MuJoCoPlant(params, self._mujoco_config())
            plant.reset(pose=pose)
            return plant
        return robot(params, self.model_config, pose)

    def describe(self) -> str:
        if self.kind == "mujoco":
            c = self._mujoco_config()
            return (f"the MuJoCo robot (omnimpc.mujoco_robot: wheel break-away "
                    f"{', '.join(f'{v:g}' for v in c.wheel_breakaway_V)} V, encoder "
                    f"{c.encoder_cpr} counts/rev, noise {c.noise_std:g} rad/s)")
        return "omnimpc's simulated robot (Table I model, stick-slip)"


MODEL_PLANT = PlantSpec()


def robot(params: RobotParams, config: PlantConfig = ROBOT, pose=(0.0, 0.0, 0.0)) -> Plant:
    """A fresh simulated robot at ``pose`` [m, m, rad], at rest."""
    plant = Plant(params, config)
    plant.reset(pose=pose)
    return plant
