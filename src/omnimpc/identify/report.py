"""Report of an identification: a text table, a JSON-able dict, plots of the fits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import plots
from .estimate import Identification
from .plan import AXES

__all__ = ["report_text", "report_dict", "plot_fit", "plot_rejected"]

_ORDER = ("B_v", "B_vn", "B_w", "C_v", "C_vn", "C_w", "M", "I_n")
_VEL_UNIT = {"v": "m/s", "vn": "m/s", "w": "rad/s"}
_FORCE = {"v": "F_v [N]", "vn": "F_vn [N]", "w": "Gamma [N m]"}


def report_text(res: Identification) -> str:
    """The estimates with intervals, the residuals and the warnings, as plain text."""
    level = next(iter(res.estimates.values())).level if res.estimates else 0.95
    delay = f"input delay {res.input_delay} sample(s)"
    if res.delay_scores:
        delay += " (chosen; transient rms residual " + ", ".join(
            f"{v:.3g} for {d}" for d, v in sorted(res.delay_scores.items())) + ")"
    lines = [f"identification: {res.passes} pass(es), sample time {1000 * res.T:.0f} ms, "
             f"{delay}", f"{100 * level:.0f} % confidence intervals: {res.ci_method}", "",
             f"{'param':<6} {'estimate':>11} {'CI low':>11} {'CI high':>11} {'+-%':>6} "
             f"{'given':>11} {'n':>4}  unit"]
    # the per-axis B and C were fitted but not written when the wheel model was (the
    # file then has B_* = C_* = 0: the same friction is not counted twice)
    axis_written = res.friction_model != "wheel"
    for name in _ORDER:
        e = res.estimates.get(name)
        if e is None or (not axis_written and name[0] in "BC"):
            continue
        pm = 100 * (e.ci[1] - e.value) / e.value if e.value > 0 else math.inf
        lines.append(f"{name:<6} {e.value:>11.5g} {e.ci[0]:>11.5g} {e.ci[1]:>11.5g} "
                     f"{pm:>6.2f} {e.prior:>11.5g} {e.n:>4}  {e.unit}")
    if not axis_written:
        lines.append("(per-axis B and C not written: the wheel model was, below; --json has "
                     "their fits)")
    lines.append("")
    lines.append("friction fit F = B vel + C sgn(vel) (steady states), residuals:")
    for ax, f in res.friction.items():
        r = f.fit.residuals
        unit = "N m" if ax == "w" else "N"
        lo, hi = res.breakaway.get(ax, (math.nan, math.nan))
        seen = (f"stuck at {lo:.4g}" if math.isfinite(lo) else "no stuck hold") + ", " + (
            f"broke away at {hi:.4g}" if math.isfinite(hi) else "no step from rest")
        lines.append(f"  {ax:>2}: {r.size} segments, rms {np.sqrt(np.mean(r**2)):.3g} {unit}, "
                     f"max {np.abs(r).max():.3g} {unit}; drive at rest: {seen} {unit} "
                     f"(Cs_{ax} written: {getattr(res.params, 'Cs_' + ax):.4g})")
    for name, fit in res.inertia.items():
        r = fit.fit.residuals
        lines.append(f"transient fit {name}: {len(fit.transients)} transients, {r.size} samples, "
                     f"rms residual {np.sqrt(np.mean(r**2)):.3g} (m/s or rad/s)")
    if res.wheel is not None:
        w = res.wheel
        v = w.coulomb_V
        lines.append("")
        lines.append("friction at the wheels tau_i = Cw_i sgn(omega_i) + Bw_i omega_i "
                     "(every steady segment, Coriolis removed; docs/identification.md 5.7):")
        for i in range(3):
            lines.append(f"  wheel {i + 1}: Cw = {w.Cw[i]:.5g} N m ({v[i]:.4g} V; CI "
                         f"{w.Cw_ci[i, 0]:.4g}..{w.Cw_ci[i, 1]:.4g}), Bw = {w.Bw[i]:.4g} N m s/rad "
                         f"(CI {w.Bw_ci[i, 0]:.3g}..{w.Bw_ci[i, 1]:.3g}), {w.fits[i].vel.size} "
                         "points")
    if res.comparison is not None:
        c = res.comparison
        lines.append("")
        lines.append(f"friction model: residuals of the {c['segments']} steady segments as wheel "
                     f"torque [{c['unit']}]:")
        lines.append(f"  per wheel: rms {c['wheel']['rms']:.4g}, max {c['wheel']['max']:.4g}")
        if c.get("axis"):
            lines.append(f"  per axis:  rms {c['axis']['rms']:.4g}, max {c['axis']['max']:.4g}")
        lines.append(f"  -> {c['better']} friction explains the data better; written: "
                     f"{res.friction_model} (identify fit --friction axis|wheel chooses)")
    if res.warnings:
        lines.append("")
        lines += [f"warning: {w}" for w in res.warnings]
    return "\n".join(lines) + "\n"


def report_dict(res: Identification) -> dict:
    """JSON-able summary: estimates, residuals, segments, warnings."""

    def num(v):
        return None if v is None or not math.isfinite(v) else float(v)

    return {
        "estimates": {n: {"value": e.value, "ci": [e.ci[0], e.ci[1]], "std": e.std,
                          "level": e.level, "unit": e.unit, "given": e.prior, "n": e.n}
                      for n, e in res.estimates.items()},
        "ci_method": res.ci_method,
        "friction_residuals": {ax: f.fit.residuals.tolist() for ax, f in res.friction.items()},
        "inertia_rms_residual": {n: float(np.sqrt(np.mean(f.fit.residuals**2)))
                                 for n, f in res.inertia.items()},
        "breakaway_bracket": {ax: [num(lo), num(hi)] for ax, (lo, hi) in res.breakaway.items()},
        "segments": [{k: (num(v) if isinstance(v, float) else v) for k, v in row.items()}
                     for row in res.steady],
        "warnings": list(res.warnings),
        "input_delay": res.input_delay,
        "delay_scores": {str(d): v for d, v in res.delay_scores.items()},
        "passes": res.passes,
        "sample_time_s": res.T,
        "friction_model": res.friction_model,
        "model_comparison": res.comparison,
        "wheel_friction": None if res.wheel is None else {
            "Cw_Nm": res.wheel.Cw.tolist(), "Bw_Nms": res.wheel.Bw.tolist(),
            "coulomb_V": res.wheel.coulomb_V.tolist(), "Cw_ci": res.wheel.Cw_ci.tolist(),
            "Bw_ci": res.wheel.Bw_ci.tolist()},
    }


def plot_fit(res: Identification, out_dir: str | Path) -> list[Path]:
    """PNG per axis: drive force against velocity, data and fitted lines; and transients.

    Returns the files written (``identify_friction_<axis>.png``,
    ``identify_transients_<M|I_n>.png``).
    """
    out = Path(out_dir)
    files = []
    for ax, f in res.friction.items():
        j = AXES.index(ax)
        fig, axes = plots.new_axes(f"Friction along {ax}: F = B {ax} + C sgn({ax})",
                                   plots.AXIS_LABELS[j], _FORCE[ax])
        c = plots.COLORS[j]
        axes.plot(f.vel, f.force, "o", color=c, label="steady states")
        bad = f.fit.weights < 0.3
        if bad.any():
            axes.plot(f.vel[bad], f.force[bad], "x", color="k", ms=9, label="down-weighted")
        stuck = [row["force"] for row in res.steady if row["axis"] == ax and row["steady"]
                 and not row["moving"]]
        if stuck:
            axes.plot(np.zeros(len(stuck)), stuck, "s", mfc="none", color="0.4",
                      label="stuck (drive at rest)")
        vmax = float(np.abs(f.vel).max())
        for sgn in (1.0, -1.0):
            v = np.linspace(0.0, sgn * vmax * 1.05, 50)
            axes.plot(v, f.B * v + f.C * sgn, "k", **plots.REF_STYLE,
                      label=f"fit B = {f.B:.4g}, C = {f.C:.4g}" if sgn > 0 else None)
        axes.legend(fontsize=8)
        files.append(plots.save(fig, out / f"identify_friction_{ax}.png"))
    for name, fit in res.inertia.items():
        unit = "kg" if name == "M" else "kg m^2"
        fig, axes = plots.new_axes(f"Transients: {name} = {fit.value:.4g} {unit}",
                                   "time since the voltage change [s]",
                                   "velocity [m/s, rad/s]")
        for tr, model in zip(fit.transients, fit.models, strict=True):
            t = (np.arange(tr.y.size) + 1) * res.T
            c = plots.COLORS[tr.axis]
            axes.plot(t, tr.y, ".", color=c, ms=3)
            axes.plot(t, model, "-", color=c, lw=0.8)
        for j in sorted({tr.axis for tr in fit.transients}):
            axes.plot([], [], ".-", color=plots.COLORS[j],
                      label=f"{AXES[j]}: measured (dots), model sample averages (lines)")
        axes.legend(fontsize=8)
        files.append(plots.save(fig, out / f"identify_transients_{name}.png"))
    return files


def plot_rejected(details: dict, out_dir: str | Path) -> list[Path]:
    """PNG per hold the steady-state rule rejected (an IdentificationError's details):
    the samples on the judged axis, the window after the skip, its half means, why."""
    out = Path(out_dir)
    files = []
    for k, h in enumerate(details.get("rejected", [])):
        y = np.array([np.nan if v is None else v for v in h["y"]], dtype=float)
        T = h["T_s"]
        t = h["t0_s"] + (np.arange(y.size) + 1) * T
        j = AXES.index(h["axis"])
        fig, ax = plots.new_axes(f"rejected {h['axis']} hold at t = {h['t0_s']:.2f} s",
                                 "t [s]", plots.AXIS_LABELS[j])
        ax.plot(t, y, ".-", color=plots.COLORS[j], ms=3, lw=0.6, label="samples")
        skip = int(h["skip"])
        if skip < y.size:
            ax.axvspan(t[skip] - T, t[-1], color="0.9", label="window after the skip")
            win = y[skip:]
            half = win.size // 2
            if half:
                for part, c in ((win[:half], "k"), (win[win.size - half:], "r")):
                    ax.hlines(np.nanmean(part), t[skip], t[-1], colors=c, linestyles="--",
                              lw=0.8)
        fig.text(0.01, 0.01, h["reason"][:150], fontsize=6)
        ax.legend(fontsize=7)
        files.append(plots.save(fig, out / f"identify_rejected_{k:02d}_{h['axis']}.png"))
    return files
