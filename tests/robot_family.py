"""A family of robots omnimpc's identification did not see, and the README workflow on them.

Issue 21, item 3: each robot is built by the project's MuJoCo generator
(omnimpc.mujoco_robot) with ``omnimpc identify simulate --plant mujoco`` and
its options, and its truth -- the friction of each wheel joint -- is read back
from the MJCF the generator wrote (``frictionloss`` and ``damping`` of the
joints ``wheel1..3``), not from the options that made it.

``run_workflow`` plays the README's identification workflow with its commands
as written (omnimpc.cli.main in-process): params, probe, simulate the probe,
plan --probe, simulate the plan, fit with --plot and --json; then the square
with MPC-COMP-W and MPC-COMP-OF on the identified TOML (omnimpc compare).
The tests (test_identify_family.py) and benchmarks/identify_family.py use it.
"""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnimpc import TABLE_I, dump_params
from omnimpc.params import RobotParams

__all__ = ["Robot", "FAMILY", "mjcf_truth", "truth_params", "run_workflow", "square",
           "SQUARE_IDEAL"]

SQUARE_IDEAL = (5.0, 2.0, 5.0, 2.0)  # s: 1 m legs at 0.2 m/s, 1 m at 0.5 m/s


@dataclass(frozen=True)
class Robot:
    """One robot of the family: its datasheet (what the user's TOML holds) and the
    MuJoCo options of ``omnimpc identify simulate`` that build it."""

    key: str
    hard: str                      # what is hard about it
    params: RobotParams            # the datasheet: motor, geometry, mass (friction: Table I's)
    flags: tuple = ()              # --plant mujoco options
    config: dict = field(default_factory=dict)  # the same as MuJoCoConfig fields
    # False: no controller meets the square's limits on this robot, not even with the
    # truth (truth_params); the identified TOML is then held to the truth's square
    square_limits: bool = True

    def mujoco_config(self):
        from omnimpc.mujoco_robot import MuJoCoConfig

        return MuJoCoConfig(**self.config)


def _robot(key, hard, params=TABLE_I, square_limits=True, **cfg):
    flag = {"wheel_breakaway_V": "--breakaway", "wheel_viscous": "--wheel-viscous",
            "rotor_inertia": "--rotor-inertia", "rollers_per_wheel": "--rollers",
            "roller_damping": "--roller-damping", "rollers_mass_fraction": "--roller-mass",
            "encoder_cpr": "--cpr", "noise_std": "--noise", "floor_friction": "--floor-friction"}
    flags = []
    for k, v in cfg.items():
        text = ",".join(f"{x:g}" for x in v) if isinstance(v, tuple) else f"{v:g}"
        flags += [flag[k], text]
    return Robot(key, hard, params, tuple(flags), dict(cfg), square_limits)


# (a) light and strong: 0.9 kg (wheel load 2.9 N, traction limit ~2.9 N at mu = 1) with
# motors of half the armature resistance (twice the torque per volt): steps slip
LIGHT = TABLE_I.replace(M=0.9, I_n=0.6 * TABLE_I.I_n, R_a=0.5 * TABLE_I.R_a)

FAMILY = {
    "a": _robot("a", "light (0.9 kg), motors twice as strong: the wheels slip on steps",
                LIGHT, wheel_breakaway_V=0.75),
    # 5.7x the mass to accelerate at 6 V: with the truth, MPC-COMP-W/-OF leave the square's
    # corners by 6.8/7.1 cm -- the robot, not the model, misses the 5 cm
    "b": _robot("b", "rotor armature: time constants ~6x Table I's", square_limits=False,
                rotor_inertia=1.6e-5),
    "c": _robot("c", "10 heavy rollers per wheel with bearing friction: the speeds ripple",
                rollers_per_wheel=10, rollers_mass_fraction=0.06, roller_damping=2e-5),
    "d": _robot("d", "per-wheel friction unequal by +-30 %",
                wheel_breakaway_V=(1.05, 1.5, 1.95), wheel_viscous=(0.7e-3, 1e-3, 1.3e-3)),
    "e": _robot("e", "coarse encoders (300 counts/rev) with noise 0.05 rad/s",
                encoder_cpr=300, noise_std=0.05),
    "f05": _robot("f05", "0.5 V break-away (today's robot)", wheel_breakaway_V=0.5),
    "f15": _robot("f15", "1.5 V break-away (today's robot)", wheel_breakaway_V=1.5),
}


def mjcf_truth(mjcf: str) -> dict:
    """Coulomb [N m] and viscous [N m s/rad] friction of the joints wheel1..3 of an MJCF."""
    root = ET.fromstring(mjcf)
    joints = {j.get("name"): j for j in root.iter("joint")}
    c = np.array([float(joints[f"wheel{i}"].get("frictionloss")) for i in (1, 2, 3)])
    b = np.array([float(joints[f"wheel{i}"].get("damping")) for i in (1, 2, 3)])
    return {"coulomb_Nm": c, "viscous_Nms": b}


def run_workflow(robot: Robot, work: Path, *, with_square: bool = True) -> dict:
    """The README workflow on ``robot`` in ``work``; the identified TOML's square.

    Returns the exit codes, the wall time of the identification steps, the fit's
    JSON, the truth from the MJCF and the square's metrics per controller.
    """
    from omnimpc.cli import main
    from omnimpc.mujoco_robot import robot_mjcf

    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    my = work / "myrobot.toml"
    my.write_text(dump_params(robot.params))
    f = lambda name: str(work / name)  # noqa: E731
    sim = ["--plant", "mujoco", *robot.flags]
    steps = [
        ["identify", "probe", "--params", f("myrobot.toml"), "--out", f("probe.csv")],
        ["identify", "simulate", f("probe.csv"), "--params", f("myrobot.toml"), *sim,
         "--out", f("probe-log.csv")],
        ["identify", "plan", "--params", f("myrobot.toml"), "--probe", f("probe-log.csv"),
         "--out", f("plan.csv")],
        ["identify", "simulate", f("plan.csv"), "--params", f("myrobot.toml"), *sim,
         "--out", f("log.csv")],
        ["identify", "fit", f("log.csv"), "--params", f("myrobot.toml"), "--out",
         f("robot.toml"), "--plot", f("fit"), "--json", f("fit.json")],
    ]
    out = {"codes": [], "robot": robot.key}
    t0 = time.perf_counter()
    for argv in steps:
        code = main(argv)
        out["codes"].append(code)
        if code != 0:
            out["wall_s"] = time.perf_counter() - t0
            return out
    out["wall_s"] = time.perf_counter() - t0
    out["fit"] = json.loads((work / "fit.json").read_text())
    out["truth"] = mjcf_truth(robot_mjcf(robot.params, robot.mujoco_config()))
    if with_square:
        from omnimpc.params import load_params

        t1 = time.perf_counter()
        out["square"] = square(robot, load_params(work / "robot.toml"))
        out["square_wall_s"] = time.perf_counter() - t1
    return out


def truth_params(robot: Robot) -> RobotParams:
    """The robot as the model should see it: the MJCF's wheel friction, and the mass and
    yaw inertia with the wheels' spin inertia (mujoco_robot.effective_mass_matrix)."""
    from omnimpc.mujoco_robot import effective_mass_matrix, robot_mjcf

    cfg = robot.mujoco_config()
    t = mjcf_truth(robot_mjcf(robot.params, cfg))
    me = np.diag(effective_mass_matrix(robot.params, cfg))
    c, b = t["coulomb_Nm"], t["viscous_Nms"]
    zero = {k: 0.0 for k in ("B_v", "B_vn", "B_w", "C_v", "C_vn", "C_w", "Cs_v", "Cs_vn",
                             "Cs_w")}
    return robot.params.replace(**zero, M=float(me[0]), I_n=float(me[2]), Cw1=c[0], Cw2=c[1],
                                Cw3=c[2], Csw1=c[0], Csw2=c[1], Csw3=c[2], Bw1=b[0], Bw2=b[1],
                                Bw3=b[2])


def square(robot: Robot, params: RobotParams) -> dict:
    """The square's metrics (fig6.square_metrics) of MPC-COMP-W and MPC-COMP-OF on
    ``params`` driving the robot itself (compare --params would also rebuild the MuJoCo
    robot from the identified M and I_n)."""
    from omnimpc.controllers import make_controller
    from omnimpc.experiments.fig6 import square_metrics
    from omnimpc.experiments.setup import PlantSpec
    from omnimpc.guidance import TABLE_II, GoalGuidance
    from omnimpc.loop import run_closed_loop

    spec = PlantSpec("mujoco", mujoco_config=robot.mujoco_config())
    out = {}
    for name in ("MPC-COMP-W", "MPC-COMP-OF"):
        res = run_closed_loop(make_controller(name, params, **spec.controller_options()),
                              GoalGuidance(TABLE_II), spec.make(robot.params), 40.0)
        out[name] = square_metrics(res)
    return out
