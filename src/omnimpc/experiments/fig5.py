"""Fig. 5: dead-zone compensation (Sec. IV-B).

A reference vbar(t) = 0.3 sin(2 pi t / 16 s) m/s (v_n = w = 0) crosses zero
four times in 32 s (slow enough near zero, 6 mm/s per sample, to resolve the
dead zone).  Every controller of :data:`CONTROLLERS_FIG5` drives the
same simulated robot (stick-slip, Cs = 1.25 C).  Panels: v against vbar,
the per-step computation time, the motor voltages.

Dead-zone metrics (``stuck`` = |true v| <= ``tol`` while vbar(t) != 0; ``tol``
is 0 on omnimpc's plant, whose stick-slip holds v exactly at 0, and
:data:`PHYSICS_TOLERANCE` = 1 mm/s on a physics plant such as the MuJoCo
robot, where a wheel at rest still creeps; the metrics report it):

* ``deadzone_width_mps``: the largest |vbar| at which the robot is stuck.
* ``deadzone_span_mps``: for each episode at rest (true v = 0) during
  which vbar != 0, the span max(vbar) - min(vbar) of the reference it sat
  through; the largest span.  This is the width the paper's Fig. 5(a) shows: with the
  paper's sgn(0) = 0 a robot at rest gets no compensation, so MPC-COMP and
  MPC-NOCOMP break away from rest at the same |vbar| (same width), but the
  compensated robot keeps moving down to vbar ~ 0 where the uncompensated one
  sticks early (smaller span).  MPC-COMP-REF (reference sign at rest)
  compensates at rest too and shrinks both.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import plots
from ..controllers import available, make_controller
from ..guidance import VelocityProfile
from ..loop import run_closed_loop
from ..params import TABLE_I, RobotParams
from .output import file_label
from .setup import MODEL_PLANT, PlantSpec

__all__ = ["run", "CONTROLLERS_FIG5", "AMPLITUDE", "PERIOD", "deadzone_metrics", "DeadZone",
           "PHYSICS_TOLERANCE"]

CONTROLLERS_FIG5 = ["MPC-COMP", "MPC-COMP-REF", "MPC-NOCOMP", "MPC-LMI", "PID", "MPC-COMP-W",
                    "MPC-COMP-OF"]
#: |v| at or below which a physics plant counts as stuck [m/s]
PHYSICS_TOLERANCE = 1e-3
AMPLITUDE, PERIOD, DURATION = 0.3, 16.0, 32.0


def reference(t: float) -> list[float]:
    """[vbar, 0, 0] [m/s] at time t [s]."""
    return [AMPLITUDE * math.sin(2.0 * math.pi * t / PERIOD), 0.0, 0.0]


class DeadZone(tuple):
    """(width, span) [m/s], with the tolerance ``tol`` [m/s] they were computed with."""

    def __new__(cls, width: float, span: float, tol: float):
        obj = super().__new__(cls, (width, span))
        obj.tol = tol
        return obj

    @property
    def width(self) -> float:
        return self[0]

    @property
    def span(self) -> float:
        return self[1]


def deadzone_metrics(v_true: np.ndarray, vbar: np.ndarray, tol: float = 0.0) -> DeadZone:
    """(width, span) [m/s] of the dead zone; see the module docstring.

    ``tol`` [m/s]: |v| <= tol counts as at rest (0: exactly 0, omnimpc's plant;
    :data:`PHYSICS_TOLERANCE` for a physics plant).  The result's ``tol``
    says which one was used.
    """
    if not (math.isfinite(tol) and tol >= 0.0):
        from ..errors import ParameterError

        raise ParameterError("tol", tol, "must be a finite speed >= 0 [m/s]")
    rest = (v_true == 0.0) if tol == 0.0 else (np.abs(v_true) <= tol)
    stuck = rest & (vbar != 0.0)
    width = float(np.abs(vbar[stuck]).max()) if stuck.any() else 0.0
    span = 0.0
    k = 0
    while k < rest.size:  # each episode at rest: the reference span it sat through
        j = k
        while j < rest.size and rest[j]:
            j += 1
        if j > k and stuck[k:j].any():
            span = max(span, float(vbar[k:j].max() - vbar[k:j].min()))
        k = j + 1
    return DeadZone(width, span, float(tol))


def run(out_dir: str | Path, params: RobotParams = TABLE_I,
        controllers=None, plant: PlantSpec = MODEL_PLANT) -> tuple[dict, str]:
    """Run Fig. 5 into ``out_dir`` on ``plant``; return ``(metrics, report_md)``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names, skipped = available(list(controllers or CONTROLLERS_FIG5))
    runs = {}
    for name in names:
        ctrl = make_controller(name, params, **plant.controller_options())
        res = run_closed_loop(ctrl, VelocityProfile(reference, params.T_s), plant.make(params),
                              DURATION, log_path=out / f"fig5_{file_label(name)}.csv",
                              stop_when_done=False)
        runs[name] = res

    fig, ax = plots.new_axes("Fig. 5(a): velocity v, dead zone", "t [s]", "v [m/s]")
    t = runs[names[0]]["t_s"]
    vbar = np.array([reference(tk)[0] for tk in t])
    for name in names:  # the paper's controller (first) on top of its variants
        ax.plot(t, runs[name]["v_true"], label=name, zorder=3 if name == names[0] else 2,
                linewidth=2.0 if name == names[0] else 1.2)
    ax.plot(t, vbar, "k", **plots.REF_STYLE, label="vbar")
    ax.legend(fontsize=8)
    plots.save(fig, out / "fig5a_velocity.png")

    # the dead zone is what Fig. 5 is about: the zero crossings of vbar, magnified
    crossings = [c for c in (PERIOD / 2, PERIOD, 1.5 * PERIOD) if c < DURATION]
    fig, axes = plots.new_figure(1, len(crossings), size=(3.2 * len(crossings), 3.2),
                                 sharey=True)
    for ax, c in zip(np.atleast_1d(axes), crossings, strict=True):
        near = (t >= c - 1.5) & (t <= c + 1.5)
        for name in names:
            ax.plot(t[near], runs[name]["v_true"][near], label=name, linewidth=1.0)
        ax.plot(t[near], vbar[near], "k", **plots.REF_STYLE, label="vbar")
        ax.set_title(f"Fig. 5(a) zoom: t = {c:g} s", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.set_ylim(-0.1, 0.1)
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("v [m/s]")
    np.atleast_1d(axes)[-1].legend(fontsize=7)
    plots.save(fig, out / "fig5a_zoom_zero_crossings.png")

    fig, ax = plots.new_axes("Fig. 5(b): computation time per step", "t [s]", "time [ms]")
    for name in names:
        res = runs[name]
        ax.plot(res["t_s"], res["step_time_s"] * 1e3, label=name, linewidth=0.8)
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    plots.save(fig, out / "fig5b_step_time.png")

    fig, axes = plots.new_figure(len(names), 1, size=(6.4, 2.2 * len(names)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, name in zip(axes, names, strict=True):
        res = runs[name]
        for i in range(3):
            ax.plot(res["t_s"], res[f"u{i + 1}"], color=plots.COLORS[i], label=f"u{i + 1}")
        ax.set_title(f"Fig. 5(c): motor voltages, {name}", fontsize=9)
        ax.set_ylabel("u [V]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(ncol=3, fontsize=8)
    axes[-1].set_xlabel("t [s]")
    plots.save(fig, out / "fig5c_voltages.png")

    width, span, times = {}, {}, {}
    tol = PHYSICS_TOLERANCE if plant.physics else 0.0
    for name in names:
        res = runs[name]
        width[name], span[name] = deadzone_metrics(res["v_true"], vbar, tol)
        st = res["step_time_s"] * 1e3
        times[name] = {"median": float(np.median(st)), "max": float(st.max())}
    metrics = {"fig5": {"deadzone_width_mps": width, "deadzone_span_mps": span,
                        "step_time_ms": times, "reference": {
                            "amplitude_mps": AMPLITUDE, "period_s": PERIOD},
                        "deadzone_tolerance_mps": tol}}
    lines = ["## Fig. 5 - dead-zone compensation", "",
             f"vbar(t) = {AMPLITUDE} sin(2 pi t / {PERIOD:.0f} s) m/s for {DURATION:.0f} s, "
             + ("same robot and limits for every controller." if not plant.physics else
                f"same robot ({plant.describe()}) and limits for every controller.  At "
                f"rest means abs(v) <= {tol * 1e3:g} mm/s (a physics plant creeps)."), "",
             "| controller | dead-zone width (max stuck abs(vbar)) | dead-zone span | "
             "step time median / max |", "|---|---|---|---|"]
    for name in names:
        lines.append(f"| {name} | {width[name]:.4f} m/s | {span[name]:.4f} m/s | "
                     f"{1e3 * times[name]['median']:.1f} / {1e3 * times[name]['max']:.1f} µs |")
    lines += ["", "The zero crossings magnified: fig5a_zoom_zero_crossings.png."]
    lines += ["", "Paper: the dead zone of MPC-COMP is considerably smaller than MPC-LMI's,",
              "but not eliminated; MPC-COMP has the lower computation time.", ""]
    lines += _findings(width, span, times)
    lines += [f"- {s}" for s in skipped]
    # the claim's sweep runs on the model plant: judged against this run's MPC-LMI only when
    # this run is on the model plant too (widths of two plants are not comparable), and only
    # for the paper's figure (reproduce), not for a comparison that did not ask for it
    if controllers is None and not plant.physics and {"MPC-COMP", "MPC-LMI"} <= set(names):
        from . import fig5_claim

        claim, claim_lines = fig5_claim.run(out, params, width.get("MPC-LMI"))
        metrics["fig5"].update(claim)
        lines += claim_lines
    elif controllers is None and plant.physics:
        lines += ["", "Where the paper's claim holds (noise x Cs/C) is a sweep on the model plant: "
                  "`omnimpc reproduce fig5` without --plant, or `omnimpc sweep --example`.", ""]
    return metrics, "\n".join(lines)


def _findings(width: dict, span: dict, times: dict) -> list[str]:
    """Plain statements computed from this run's numbers."""
    out = []
    if "MPC-COMP" in width and "MPC-NOCOMP" in width:
        out.append(
            f"- MPC-COMP vs MPC-NOCOMP: width {width['MPC-COMP']:.4f} vs "
            f"{width['MPC-NOCOMP']:.4f} m/s, span {span['MPC-COMP']:.4f} vs "
            f"{span['MPC-NOCOMP']:.4f} m/s.  With the paper's sgn(0) = 0 both are the same "
            "controller while the robot is at rest, so they break away at the same reference; "
            "the compensation shows in the span (the compensated robot follows vbar down to "
            "zero, the uncompensated one sticks early)."
        )
    if "MPC-COMP-REF" in width:
        others = {k: v for k, v in width.items() if k != "MPC-COMP-REF"}
        best = all(width["MPC-COMP-REF"] < v for v in others.values())
        out.append(
            f"- MPC-COMP-REF (reference sign at rest) has width {width['MPC-COMP-REF']:.4f} m/s"
            + (", the smallest of all." if best else ".")
        )
    if "MPC-LMI" in width and "MPC-COMP" in width:
        rel = "smaller" if width["MPC-COMP"] < width["MPC-LMI"] else "not smaller"
        out.append(
            f"- MPC-COMP's width is {rel} than MPC-LMI's ({width['MPC-COMP']:.4f} vs "
            f"{width['MPC-LMI']:.4f} m/s).  MPC-LMI's incremental model has integral action: "
            "while the robot is stuck its voltage keeps rising (1 V per step at most) until it "
            "breaks away."
        )
        ratio = times["MPC-LMI"]["median"] / times["MPC-COMP"]["median"]
        out.append(f"- Median step time: MPC-LMI / MPC-COMP = {ratio:.0f} (same run, same "
                   "machine; MPC-LMI solves an SDP with Clarabel through cvxpy).")
    return out + [""]
