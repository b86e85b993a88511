"""``omnimpc compare``: chosen controllers on one experiment, one table.

Experiments: ``square`` (Fig. 6 / Table II), ``deadzone`` (Fig. 5), and the
time-parameterised paths ``circle``, ``figure8`` and ``waypoints`` (a CSV of
t,x,y,theta).  Path metrics: RMS and largest distance from the path
position at the same time, largest heading error, largest |u|.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plots
from ..controllers import make_controller
from ..errors import ParameterError
from ..guidance import CirclePath, FigureEightPath, PathGuidance, WaypointPath
from ..loop import run_closed_loop
from ..params import TABLE_I, RobotParams
from . import fig5, fig6
from .output import file_label
from .setup import MODEL_PLANT, PlantSpec

__all__ = ["run", "EXPERIMENTS", "path_metrics"]

EXPERIMENTS = ("square", "deadzone", "circle", "figure8", "waypoints")


def path_metrics(res, path) -> dict:
    """Tracking metrics of a run against a time-parameterised path."""
    t = res["t_s"]
    ref = np.array([path.pose(tk) for tk in t])
    d = np.hypot(res["x_m"] - ref[:, 0], res["y_m"] - ref[:, 1])
    u = np.column_stack([res["u1"], res["u2"], res["u3"]])
    return {
        "rms_position_error_m": float(np.sqrt(np.mean(d**2))),
        "max_position_error_m": float(d.max()),
        "max_heading_error_deg": float(np.degrees(np.abs(res["theta_rad"] - ref[:, 2])).max()),
        "max_abs_u_V": float(np.abs(u).max()),
    }


def _path(experiment: str, waypoints):
    if experiment == "circle":
        return CirclePath(radius=0.5, speed=0.3, centre=(0.0, 0.5))
    if experiment == "figure8":
        return FigureEightPath(size=0.6, period=16.0)
    if waypoints is None:
        raise ParameterError("waypoints", None, "experiment 'waypoints' needs --waypoints FILE.csv")
    return WaypointPath.from_csv(waypoints)


def run(out_dir: str | Path, controllers, experiment: str = "square",
        params: RobotParams = TABLE_I, waypoints=None,
        plant: PlantSpec = MODEL_PLANT) -> tuple[dict, str]:
    """Run ``experiment`` for each controller name; write logs, PNGs, metrics, report."""
    if experiment not in EXPERIMENTS:
        raise ParameterError("experiment", experiment, f"must be one of {', '.join(EXPERIMENTS)}")
    out = Path(out_dir)
    if experiment == "square":
        return fig6.run(out, params, controllers=tuple(controllers), plant=plant)
    if experiment == "deadzone":
        return fig5.run(out, params, controllers=list(controllers), plant=plant)
    path = _path(experiment, waypoints)
    out.mkdir(parents=True, exist_ok=True)
    metrics, runs = {}, {}
    for name in controllers:
        start = path.pose(0.0)
        res = run_closed_loop(make_controller(name, params, **plant.controller_options()),
                              PathGuidance(path, params.T_s),
                              plant.make(params, pose=start), path.duration,
                              log_path=out / f"{experiment}_{file_label(name)}.csv",
                              stop_when_done=False)
        runs[name], metrics[name] = res, path_metrics(res, path)
    fig, ax = plots.new_axes(f"{experiment}: trajectory", "x_r [m]", "y_r [m]", size=(5, 5))
    tt = np.linspace(0.0, path.duration, 400)
    ref = np.array([path.pose(tk) for tk in tt])
    ax.plot(ref[:, 0], ref[:, 1], "k", **plots.REF_STYLE, label="path")
    for name, res in runs.items():
        ax.plot(res["x_m"], res["y_m"], label=name)
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    plots.save(fig, out / f"{experiment}_trajectory.png")
    lines = [f"## {experiment}", "", "| controller | RMS position error | max position error | "
             "max heading error | max abs(u) |", "|---|---|---|---|---|"]
    for name, m in metrics.items():
        lines.append(f"| {name} | {100 * m['rms_position_error_m']:.2f} cm | "
                     f"{100 * m['max_position_error_m']:.2f} cm | "
                     f"{m['max_heading_error_deg']:.2f} deg | {m['max_abs_u_V']:.2f} V |")
    by_metric = {k: {n: metrics[n][k] for n in metrics} for k in next(iter(metrics.values()))}
    return {experiment: by_metric}, "\n".join(lines) + "\n"
