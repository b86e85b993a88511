"""Fig. 4: velocity control, the inner loop alone (Sec. IV-A).

Two runs from rest, each with two reference steps of 3 s:
(a, b) xbar = [0.3, 0.3, 0] then [0.6, 0.6, 0]; (c, d) [0.5, 0, 1] then
[0.7, 0, 2].  Panels: velocities with references, tracking errors, motor
voltages.  Steady-state error per reference: mean |x - xbar| over the last
1 s of its step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plots
from ..controllers import make_controller
from ..guidance import VelocityProfile
from ..loop import run_closed_loop
from ..params import TABLE_I, RobotParams
from .setup import robot

__all__ = ["run", "REFERENCES", "STEP_S", "step_profile"]

REFERENCES = ([0.3, 0.3, 0.0], [0.6, 0.6, 0.0], [0.5, 0.0, 1.0], [0.7, 0.0, 2.0])
STEP_S = 3.0


def step_profile(first, second):
    """[v, v_n, w] reference: ``first`` for STEP_S seconds, then ``second``."""
    return lambda t: first if t < STEP_S else second


def _panels(out: Path, tag: str, res, refs) -> None:
    t = res["t_s"]
    x = np.column_stack([res["v"], res["vn"], res["w"]])
    xbar = np.column_stack([res["vbar"], res["vnbar"], res["wbar"]])
    u = np.column_stack([res["u1"], res["u2"], res["u3"]])
    label = f"xbar = {refs[0]} then {refs[1]}"
    fig, ax = plots.new_axes(f"Fig. 4({tag[0]}): velocities, {label}", "t [s]",
                             "velocity [m/s, rad/s]")
    for i, name in enumerate(("v", "v_n", "w")):
        ax.plot(t, x[:, i], color=plots.COLORS[i], label=name)
        ax.plot(t, xbar[:, i], color=plots.COLORS[i], **plots.REF_STYLE, label=f"{name} ref")
    ax.legend(ncol=3, fontsize=8)
    plots.save(fig, out / f"fig4{tag[0]}_velocities.png")
    fig, ax = plots.new_axes(f"Fig. 4({tag[0]}): tracking errors", "t [s]",
                             "xbar - x [m/s, rad/s]")
    for i, name in enumerate(("v", "v_n", "w")):
        ax.plot(t, xbar[:, i] - x[:, i], color=plots.COLORS[i], label=f"e_{name}")
    ax.legend()
    plots.save(fig, out / f"fig4{tag[0]}_errors.png")
    fig, ax = plots.new_axes(f"Fig. 4({tag[1]}): motor voltages", "t [s]", "u [V]")
    for i in range(3):
        ax.plot(t, u[:, i], color=plots.COLORS[i], label=f"u{i + 1}")
    ax.axhline(6.0, color="k", **plots.REF_STYLE, label="|u| = 6 V")
    ax.axhline(-6.0, color="k", **plots.REF_STYLE)
    ax.legend(ncol=4, fontsize=8)
    plots.save(fig, out / f"fig4{tag[1]}_voltages.png")


def run(out_dir: str | Path, params: RobotParams = TABLE_I,
        controller: str = "MPC-COMP") -> tuple[dict, str]:
    """Run Fig. 4 into ``out_dir``; return ``(metrics, report_md)``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    steady, max_u, settle = {}, 0.0, {}
    for tag, refs in (("ab", REFERENCES[:2]), ("cd", REFERENCES[2:])):
        ctrl = make_controller(controller, params)
        res = run_closed_loop(ctrl, VelocityProfile(step_profile(*refs), params.T_s),
                              robot(params), 2 * STEP_S, log_path=out / f"fig4{tag}.csv",
                              stop_when_done=False)
        _panels(out, tag, res, refs)
        t = res["t_s"]
        x = np.column_stack([res["v"], res["vn"], res["w"]])
        u = np.column_stack([res["u1"], res["u2"], res["u3"]])
        max_u = max(max_u, float(np.abs(u).max()))
        for j, ref in enumerate(refs):
            start = j * STEP_S
            tail = (t >= start + STEP_S - 1.0) & (t < start + STEP_S)
            key = str(ref)
            steady[key] = np.abs(x[tail] - ref).mean(axis=0).tolist()
            inside = np.all(np.abs(x - ref) <= 0.02 * np.abs(ref) + 0.005, axis=1)
            seg = (t >= start) & (t < start + STEP_S)
            # settling: first time after which the segment stays within the band
            idx = np.where(seg & ~inside)[0]
            last_out = t[idx[-1]] + params.T_s if idx.size else start
            settle[key] = float(last_out - start)
    metrics = {"fig4": {"controller": controller, "steady_state_error": steady,
                        "settling_time_s": settle, "max_abs_u_V": max_u}}
    lines = ["## Fig. 4 - velocity control (inner loop)", "",
             f"Controller {controller}; each reference held {STEP_S:.0f} s from the previous one.",
             "", "| reference [v, v_n, w] | steady-state error mean abs(e) (last 1 s) | "
             "settling (2 % + 5 mm/s band) | paper |", "|---|---|---|---|"]
    for ref in REFERENCES:
        e = steady[str(ref)]
        lines.append(f"| {ref} | {e[0]:.4f}, {e[1]:.4f}, {e[2]:.4f} | "
                     f"{settle[str(ref)]:.2f} s | tracked, within 6 V |")
    lines += ["", f"Largest abs(u) in Fig. 4: {max_u:.2f} V (paper: constraints respected).",
              "The small steady-state error comes from R = 0.01 I weighing the voltage",
              "against Q = 100 I with ubar = 0 (the paper's tuning); `ubar=\"steady\"`",
              "removes it.", ""]
    return metrics, "\n".join(lines)
