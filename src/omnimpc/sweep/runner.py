"""One sweep point -> one results row: build the run, run it (C batch or Python loop), measure.

Runs whose controller runs in C (:func:`omnimpc.fastloop.supports`: every MPC-COMP
variant and PID) on the simulated robot go through :func:`omnimpc.fastloop.run_batch`,
all of a batch in one C call; the others (MPC-LMI, the MuJoCo robot) through
:func:`omnimpc.loop.run_closed_loop`.  Both give the raw metrics of
:mod:`omnimpc.sweep.metrics`; a run is the same whichever way it goes (the
fast loop is tested against the Python loop).

The experiments are the paper's, with the settings of ``omnimpc reproduce``:
``square`` (Table II, 40 s at most, done 1 s after the last goal), ``fig4ab``
and ``fig4cd`` (Fig. 4's two pairs of 3 s steps), ``deadzone`` (Fig. 5's
0.3 sin(2 pi t / 16 s) m/s for 32 s), ``circle`` and ``figure8`` (the paths
of ``omnimpc compare``).
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import lru_cache

from .. import fastloop
from ..controllers import make_controller
from ..discretize import discretize
from ..experiments import fig4, fig5
from ..experiments.setup import ROBOT
from ..guidance import (
    TABLE_II,
    CirclePath,
    FigureEightPath,
    GoalGuidance,
    PathGuidance,
    SineProfile,
    StepProfile,
    VelocityProfile,
)
from ..loop import run_closed_loop
from ..model import continuous_model
from ..mpc import MPCComp
from ..params import RobotParams
from ..plant import Plant, PlantConfig
from ..threads import one_core
from .config import Point
from .metrics import flatten, raw_from_log

__all__ = ["run_points", "build", "MPC_FAMILY"]

#: controllers that take the tuning axes (Q, R, H_p, H_u, bound, sign_at_rest): every
#: MPCComp of omnimpc.controllers; the value is the sign_at_rest they keep whatever the
#: axis says (None: the axis's)
MPC_FAMILY = {"MPC-COMP": None, "MPC-COMP-REF": "reference", "MPC-NOCOMP": None,
              "MPC-COMP-W": "robust", "MPC-COMP-OF": "robust"}
#: controllers the sweep runs in the C loop (omnimpc.fastloop) on the simulated robot
C_CONTROLLERS = (*MPC_FAMILY, "PID")


def experiment(name: str, T_s: float):
    """(guidance, duration, pose0, stop_when_done, kind, metric kwargs) of an experiment."""
    if name == "square":
        return GoalGuidance(TABLE_II), 40.0, (0.0, 0.0, 0.0), True, "goals", {"goals": TABLE_II}
    if name in ("fig4ab", "fig4cd"):
        refs = fig4.REFERENCES[:2] if name == "fig4ab" else fig4.REFERENCES[2:]
        prof = StepProfile(refs[0], refs[1], fig4.STEP_S)
        return (VelocityProfile(prof, T_s), 2 * fig4.STEP_S, (0.0, 0.0, 0.0), False, "steps",
                {"profile": prof})
    if name == "deadzone":
        prof = SineProfile(fig5.AMPLITUDE, fig5.PERIOD)
        return (VelocityProfile(prof, T_s), fig5.DURATION, (0.0, 0.0, 0.0), False, "sine",
                {"profile": prof})
    path = CirclePath(radius=0.5, speed=0.3, centre=(0.0, 0.5)) if name == "circle" \
        else FigureEightPath(size=0.6, period=16.0)
    return (PathGuidance(path, T_s), path.duration, tuple(float(v) for v in path.pose(0.0)),
            False, "path", {"path": path})


@lru_cache(maxsize=256)
def _controller(name: str, params: RobotParams, cpr: int, noise_std: float, Q, R, H_p, H_u,
                bound, sign_at_rest, friction_scale):
    # the controller of omnimpc.controllers (its tuning: robust sign, observer, ...) for the
    # robot's encoder and measured noise, with the swept tuning on top
    base = make_controller(name, params, encoder_cpr=cpr or None, noise_std=noise_std)
    tuning = replace(base.tuning, Q=Q, R=R, H_p=H_p, H_u=H_u, bound=bound,
                     sign_at_rest=MPC_FAMILY[name] or sign_at_rest,
                     friction_scale=friction_scale)
    return MPCComp(discretize(continuous_model(params)), tuning, u_max=params.u_max,
                   compensation=base.compensation, name=name, params=params)


def controller_for(point: Point, params: RobotParams):
    """The controller of a point, built on the controller's (nominal) parameters, for the
    point's encoder and noise (the robust sign's thresholds) and identified friction."""
    v = point.values
    if point.controller in MPC_FAMILY:
        scale = tuple(1.0 + float(v[f"friction_error_{i}"]) for i in (1, 2, 3))
        return _controller(point.controller, params, int(v["encoder_cpr"]),
                           float(v["noise_std"]), float(v["Q"]), float(v["R"]),
                           int(v["H_p"]), int(v["H_u"]), v["bound"], v["sign_at_rest"], scale)
    return make_controller(point.controller, params)


def plant_params(point: Point, params: RobotParams) -> RobotParams:
    """The simulated robot's true parameters: mismatch of M, I_n, B, C and Cs = ratio x C."""
    v = point.values
    kM, kI = 1.0 + v["mismatch_M"], 1.0 + v["mismatch_I_n"]
    kB, kC = 1.0 + v["mismatch_B"], 1.0 + v["mismatch_C"]
    C = (params.C_v * kC, params.C_vn * kC, params.C_w * kC)
    r = v["cs_ratio"]
    return params.replace(M=params.M * kM, I_n=params.I_n * kI, B_v=params.B_v * kB,
                          B_vn=params.B_vn * kB, B_w=params.B_w * kB, C_v=C[0], C_vn=C[1],
                          C_w=C[2], Cs_v=r * C[0], Cs_vn=r * C[1], Cs_w=r * C[2])


def plant_config(point: Point) -> PlantConfig:
    v = point.values
    cpr = int(v["encoder_cpr"])
    return PlantConfig(dt=ROBOT.dt, electrical=ROBOT.electrical,
                       encoder_cpr=None if cpr == 0 else cpr, noise_std=float(v["noise_std"]),
                       input_delay=int(v["input_delay"]), seed=int(point.seed))


def build(point: Point, params: RobotParams):
    """Everything a run needs: (controller, guidance, plant params, config, duration, pose0,
    stop_when_done, kind, metric kwargs)."""
    g, duration, pose0, stop, kind, kw = experiment(point.experiment, params.T_s)
    return (controller_for(point, params), g, plant_params(point, params), plant_config(point),
            duration, pose0, stop, kind, kw)


def _python_run(point: Point, params: RobotParams) -> dict:
    ctrl, g, pp, cfg, duration, pose0, stop, kind, kw = build(point, params)
    if point.plant == "mujoco":
        from ..mujoco_robot import MuJoCoConfig, MuJoCoPlant

        plant = MuJoCoPlant(pp, MuJoCoConfig(floor_friction=float(point.values["floor_friction"]),
                                             wheel_breakaway_V=float(
                                                 point.values["wheel_breakaway_V"]),
                                             encoder_cpr=cfg.encoder_cpr,
                                             noise_std=cfg.noise_std,
                                             input_delay=cfg.input_delay, seed=cfg.seed))
    else:
        plant = Plant(pp, cfg)
    plant.reset(pose=pose0)
    if hasattr(ctrl, "reset"):
        ctrl.reset()
    res = run_closed_loop(ctrl, g, plant, duration, stop_when_done=stop, progress=False)
    return raw_from_log(kind, res, params.T_s, pose0=pose0, **kw)


def _row(point: Point, index: int, engine: str, wall: float, raw: dict) -> dict:
    return {"run_id": point.run_id, "index": index, "experiment": point.experiment,
            "controller": point.controller, "plant": point.plant, "rep": point.rep,
            "seed": point.seed, **point.values, "engine": engine, "wall_s": wall,
            **flatten(raw)}


def run_points(items, params: RobotParams) -> list[dict]:
    """``items``: (index, Point) pairs -> their results rows (same order), on one core's
    worth of CPU (:func:`omnimpc.threads.one_core`: a Dask worker per core stays there)."""
    with one_core():
        return _run_points(list(items), params)


def _run_points(items: list, params: RobotParams) -> list[dict]:
    rows: dict[int, dict] = {}
    fast = []
    for k, (index, point) in enumerate(items):
        if point.plant == "simulated":
            ctrl, g, pp, cfg, duration, pose0, stop, _, _ = build(point, params)
            if fastloop.supports(ctrl):
                fast.append((k, index, point, fastloop.FastRun(ctrl, g, pp, cfg, duration,
                                                               pose0, stop)))
                continue
        t0 = time.perf_counter()
        raw = _python_run(point, params)
        rows[k] = _row(point, index, "python", time.perf_counter() - t0, raw)
    if fast:
        t0 = time.perf_counter()
        results = fastloop.run_batch([f[3] for f in fast])
        wall = (time.perf_counter() - t0) / len(fast)
        for (k, index, point, _), res in zip(fast, results, strict=True):
            rows[k] = _row(point, index, "c", wall, res.metrics)
    return [rows[k] for k in range(len(items))]
