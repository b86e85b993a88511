"""Fig. 6 and Table II: the square, the full cascade (Sec. IV-C).

From pose (0, 0, 0) at rest the robot visits G1..G4 of Table II with the
goal-sequence guidance of eqs. (30)-(32) (arrival within 2 cm, or past the
goal).  Metrics, each defined here and in the report:

* ``time_to_goal_s``: time from reaching the previous goal (or the start)
  to reaching this one, for the four goals.
* ``peak_position_error_m``: the largest distance of the robot from the
  straight segment of the leg it is on (start -> G1, G1 -> G2, ...).
* ``max_orientation_error_deg``: the largest |thetabar - theta| once the
  heading transition after a goal switch has settled, i.e. from the first
  time |thetabar - theta| <= 2 % of that switch's heading step (0.02 x 90 deg)
  until the next switch.  A leg whose transition does not settle before the
  next switch contributes nothing; the transition is reported separately:
  ``heading_transition`` gives, per leg, the 2 % settling time (null if not
  settled), the heading error at arrival, and the overshoot.
* ``max_abs_u_V``: the largest |u_i| over the run.
* ``max_abs_w_after_transition_radps``: the largest true |w| over the same
  windows as the orientation error (after each heading transition settled):
  a robot that spins while it should translate shows here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import plots
from ..controllers import available, make_controller
from ..guidance import TABLE_II, GoalGuidance
from ..loop import run_closed_loop
from ..params import TABLE_I, RobotParams
from .output import file_label
from .setup import MODEL_PLANT, PlantSpec

__all__ = ["run", "square_metrics", "segment_distance", "PAPER"]

PAPER = {"time_to_goal_s": [6.45, 2.3, 6.25, 2.3], "peak_position_error_m": 0.05,
         "max_orientation_error_deg": 10.0, "max_abs_u_V": 5.0}


def segment_distance(p: np.ndarray, a, b) -> np.ndarray:
    """Distance [m] of points p (N, 2) from the segment a -> b."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    s = np.clip(((p - a) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


def square_metrics(res, goals=TABLE_II, start=(0.0, 0.0, 0.0)) -> dict:
    """The Fig. 6 metrics of a run (see the module docstring)."""
    t = res["t_s"]
    xy = np.column_stack([res["x_m"], res["y_m"]])
    theta = res["theta_rad"]
    u = np.column_stack([res["u1"], res["u2"], res["u3"]])
    arrivals = list(res.arrivals)
    bounds = [0.0, *arrivals]
    w_true = res["w_true"] if "w_true" in res.log else res["w"]
    if not np.isfinite(w_true).any():  # a robot: no ground truth, the measured w
        w_true = res["w"]
    peak_pos, post, transitions, w_post = 0.0, [], [], []
    prev_heading = start[2]
    for i, g in enumerate(goals):
        t0 = bounds[i] if i < len(bounds) else math.inf
        t1 = bounds[i + 1] if i + 1 < len(bounds) else t[-1] + 1.0
        leg = (t >= t0) & (t < t1)
        a = start[:2] if i == 0 else (goals[i - 1].x, goals[i - 1].y)
        if leg.any():
            peak_pos = max(peak_pos, float(segment_distance(xy[leg], a, (g.x, g.y)).max()))
        err = np.degrees(g.theta - theta[leg])
        step = abs(math.degrees(g.theta - prev_heading))
        settled = np.where(np.abs(err) <= 0.02 * step)[0] if step > 0 else np.arange(err.size)
        entry = {"goal": f"G{i + 1}", "heading_step_deg": step, "settling_time_s": None,
                 "error_at_arrival_deg": None, "overshoot_deg": 0.0}
        if err.size:
            sign = math.copysign(1.0, g.theta - prev_heading) if step > 0 else 1.0
            entry["overshoot_deg"] = float(max(0.0, -(err * sign).min()))
            if i + 1 < len(bounds):
                entry["error_at_arrival_deg"] = float(err[-1])
        if settled.size:
            entry["settling_time_s"] = float(t[leg][settled[0]] - t0)
            post.append(float(np.abs(err[settled[0]:]).max()))
            w_post.append(float(np.abs(w_true[leg][settled[0]:]).max()))
        transitions.append(entry)
        prev_heading = g.theta
    ttg = [round(b - a, 9) for a, b in zip(bounds, bounds[1:], strict=False)]
    return {
        "time_to_goal_s": ttg,
        "completed": len(arrivals) == len(goals),
        "peak_position_error_m": peak_pos,
        "max_orientation_error_deg": max(post) if post else None,
        "heading_transition": transitions,
        "max_abs_u_V": float(np.abs(u).max()),
        "max_abs_w_after_transition_radps": max(w_post) if w_post else None,
    }


def _panels(out: Path, runs: dict) -> None:
    fig, ax = plots.new_axes("Fig. 6(a): trajectory", "x_r [m]", "y_r [m]", size=(5.0, 5.0))
    gx = [0.0] + [g.x for g in TABLE_II]
    gy = [0.0] + [g.y for g in TABLE_II]
    ax.plot(gx, gy, "k", **plots.REF_STYLE, label="reference (straight legs)")
    ax.plot([g.x for g in TABLE_II], [g.y for g in TABLE_II], "ks", label="goals")
    for i, g in enumerate(TABLE_II):
        ax.annotate(f"G{i + 1}", (g.x, g.y), textcoords="offset points", xytext=(6, 6))
    main = next(iter(runs))
    for name, res in runs.items():  # the paper's controller (first) on top of its variants
        ax.plot(res["x_m"], res["y_m"], label=name, zorder=3 if name == main else 2,
                linewidth=2.0 if name == main else 1.2)
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="center")
    plots.save(fig, out / "fig6a_trajectory.png")

    name, res = next(iter(runs.items()))  # the first controller's detail panels
    t = res["t_s"]
    goal_of = np.searchsorted(np.array(res.arrivals), t, side="right")
    goal_of = np.minimum(goal_of, len(TABLE_II) - 1)
    ref = np.array([[TABLE_II[k].x, TABLE_II[k].y, TABLE_II[k].theta] for k in goal_of])
    fig, ax = plots.new_axes(f"Fig. 6(b): pose, {name}", "t [s]", "x_r, y_r [m]")
    for i, (key, lab) in enumerate((("x_m", "x_r"), ("y_m", "y_r"))):
        ax.plot(t, res[key], color=plots.COLORS[i], label=lab)
        ax.plot(t, ref[:, i], color=plots.COLORS[i], **plots.REF_STYLE, label=f"{lab} goal")
    # the heading in degrees where a person reads it (the log keeps radians), on its own axis
    ax_th = ax.twinx()
    ax_th.plot(t, np.degrees(res["theta_rad"]), color=plots.COLORS[2], label="theta")
    ax_th.plot(t, np.degrees(ref[:, 2]), color=plots.COLORS[2], **plots.REF_STYLE,
               label="theta goal")
    ax_th.set_ylabel("theta [deg]")
    lines = ax.get_legend_handles_labels()
    lines_th = ax_th.get_legend_handles_labels()
    ax.legend(lines[0] + lines_th[0], lines[1] + lines_th[1], ncol=3, fontsize=8)
    plots.save(fig, out / "fig6b_pose.png")

    fig, ax = plots.new_axes(f"Fig. 6(c): velocities, {name}", "t [s]", "velocity [m/s, rad/s]")
    for i, (key, lab) in enumerate((("v", "v"), ("vn", "v_n"), ("w", "w"))):
        ax.plot(t, res[key], color=plots.COLORS[i], label=lab)
        ax.plot(t, res[key + "bar"], color=plots.COLORS[i], **plots.REF_STYLE, label=f"{lab} ref")
    ax.legend(ncol=3, fontsize=8)
    plots.save(fig, out / "fig6c_velocities.png")

    fig, ax = plots.new_axes(f"Fig. 6(d): motor voltages, {name}", "t [s]", "u [V]")
    for i in range(3):
        ax.plot(t, res[f"u{i + 1}"], color=plots.COLORS[i], label=f"u{i + 1}")
    ax.axhline(6.0, color="k", **plots.REF_STYLE, label="|u| = 6 V")
    ax.axhline(-6.0, color="k", **plots.REF_STYLE)
    ax.legend(ncol=4, fontsize=8)
    plots.save(fig, out / "fig6d_voltages.png")


CONTROLLERS_FIG6 = ("MPC-COMP", "MPC-NOCOMP", "MPC-LMI", "PID", "MPC-COMP-W", "MPC-COMP-OF")
METRICS = ("time_to_goal_s", "peak_position_error_m", "max_orientation_error_deg",
           "max_abs_u_V", "completed", "heading_transition", "max_abs_w_after_transition_radps")


def run(out_dir: str | Path, params: RobotParams = TABLE_I,
        controllers=CONTROLLERS_FIG6, plant: PlantSpec = MODEL_PLANT) -> tuple[dict, str]:
    """Run the square for each controller into ``out_dir``; return ``(metrics, report_md)``.

    ``metrics["fig6"][metric][controller]`` for each metric of :func:`square_metrics`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    controllers, skipped = available(controllers)
    runs, per = {}, {}
    for name in controllers:
        res = run_closed_loop(make_controller(name, params, **plant.controller_options()),
                              GoalGuidance(TABLE_II), plant.make(params), 40.0,
                              log_path=out / f"fig6_{file_label(name)}.csv")
        runs[name] = res
        per[name] = square_metrics(res)
    _panels(out, runs)
    fig6 = {m: {name: per[name][m] for name in controllers} for m in METRICS}
    report = _report(per, controllers, plant)
    if skipped:
        report += "\n" + "\n".join(f"- {s}" for s in skipped) + "\n"
    return {"fig6": fig6}, report


def _report(per: dict, controllers, plant: PlantSpec = MODEL_PLANT) -> str:
    fmt = ", ".join
    robot_text = ("simulated robot (Table I, stick-slip)" if not plant.physics
                  else plant.describe())
    lines = ["## Fig. 6 / Table II - the square", "",
             f"Every controller drives the same {robot_text} from",
             "(0, 0, 0) at rest; arrival tolerance 2 cm; same voltage limit 6 V.", "",
             "| controller | time to goal G1..G4 [s] | peak position error | "
             "max orientation error after transition | max abs(u) | completed | "
             "max abs(w) after transition |",
             "|---|---|---|---|---|---|---|",
             f"| paper (real robot, MPC-COMP) | {fmt(str(v) for v in PAPER['time_to_goal_s'])} "
             "| < 5 cm | < 10 deg | 5 V | yes | - |"]
    for name in controllers:
        m = per[name]
        lines.append(f"| {name} | {fmt(f'{v:.2f}' for v in m['time_to_goal_s'])} | "
                     f"{100 * m['peak_position_error_m']:.2f} cm | "
                     f"{_deg(m['max_orientation_error_deg'])} | {m['max_abs_u_V']:.2f} V | "
                     f"{'yes' if m['completed'] else 'no'} | "
                     f"{_radps(m['max_abs_w_after_transition_radps'])} |")
    main = controllers[0]
    lines += ["", "*Orientation error after transition*: the largest abs(thetabar - theta) "
              "once the heading transition after a goal switch has settled (the error first "
              "within 2 % of the switch's heading step, 1.8 deg for 90 deg) until the next "
              "switch; the transitions themselves are below."]
    lines += ["", f"Heading transitions of {main} after each goal switch (reported apart from",
              "the orientation error):", "",
              "| leg | heading step | 2 % settling | error at arrival | overshoot |",
              "|---|---|---|---|---|"]
    for e in per[main]["heading_transition"]:
        st = "not settled" if e["settling_time_s"] is None else f"{e['settling_time_s']:.2f} s"
        lines.append(f"| {e['goal']} | {e['heading_step_deg']:.0f} deg | {st} | "
                     f"{_deg(e['error_at_arrival_deg'])} | {e['overshoot_deg']:.2f} deg |")
    if plant.physics:
        lines += ["", "On the physics robot the friction sits at the wheels (docs/model.md",
                  "sec. 11): the paper's per-axis compensation (MPC-COMP) compensates what its",
                  "parameters carry per axis (with a per-wheel parameter file the per-axis",
                  "equivalent of the wheels' friction, with a warning), and",
                  "one encoder count switches it on all three axes; MPC-COMP-W compensates",
                  "each wheel from its own speed, MPC-COMP-OF also removes what is left",
                  "(docs/mpc.md sec. 11-12).  The last column is the largest true |w| after",
                  "the heading transitions: a robot that spins shows there."]
    else:
        lines += ["", "Why the times differ from the paper's: the simulated robot is the model",
                  "of Table I with stick-slip friction, so it covers each 1 m leg at v_nav",
                  "almost exactly (1 m / 0.2 m/s = 5 s, 1 m / 0.5 m/s = 2 s, less the 2 cm",
                  "arrival tolerance).  The paper's 6.45 / 2.3 / 6.25 / 2.3 s were measured on",
                  "the real robot over a radio link, with unmodelled carpet friction, wheel slip",
                  "and delays, and the paper does not say when a goal counted as reached."]
    lines += ["The heading reference of eq. (31) is the error itself (a unit gain), so a",
              "90 deg turn decays with a 1 s time constant and cannot settle within a 2 s",
              "leg: the error at arrival is about 90 deg x e^-2.", ""]
    return "\n".join(lines)


def _radps(v) -> str:
    return "-" if v is None else f"{v:.3f} rad/s"


def _deg(v) -> str:
    return "-" if v is None else f"{v:.2f} deg"
