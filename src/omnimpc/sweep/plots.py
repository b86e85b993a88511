"""Sweep plots: heat maps over two axes, box plots over seeds, the compensation map.

* ``heat_<experiment>_<metric>.png``: the metric's mean over seeds (and any
  other swept axes) on a grid of two swept axes, one panel per controller.
* ``box_<experiment>_<metric>.png``: for each controller, the spread of the
  metric over seeds and the other axes at each value of the first swept axis.
* An axis with more than :data:`MAX_CATEGORIES` values (a random design draws a
  new one per sample) is shown in :data:`BINS` equal bins of its range; values
  below round-off print as 0 (metrics.rounded).
* ``compensation_map.png``: Fig. 5's dead-zone width of each controller over
  wheel-speed noise x Cs/C; on the MPC-COMP panels (and their variants) a
  cell is marked where the paper's claim holds: the width is smaller than
  MPC-LMI's at the same point by at least :data:`CLAIM_MARGIN` for every seed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import plots
from .metrics import rounded

__all__ = ["heat_maps", "box_plots", "compensation_map", "claim_cells", "CLAIM_MARGIN",
           "MAIN_METRICS"]

#: "considerably smaller": at most 75 % of MPC-LMI's width
CLAIM_MARGIN = 0.75
#: an axis with more distinct values than this (a random design's) is shown in BINS bins
MAX_CATEGORIES = 8
BINS = 6
#: the widest box plot [in]: 11 in at plots.save's dpi
BOX_MAX_WIDTH = 11.0

MAIN_METRICS = {
    "square": ("time_to_goal_G1_s", "peak_position_error_m", "max_orientation_error_deg",
               "max_abs_u_V", "completed"),
    "fig4ab": ("steady_error_1_v", "steady_error_2_v", "settling_time_1_s", "max_abs_u_V"),
    "fig4cd": ("steady_error_1_w", "steady_error_2_w", "settling_time_1_s", "max_abs_u_V"),
    "deadzone": ("deadzone_width_mps", "deadzone_span_mps", "max_abs_u_V"),
    "circle": ("rms_position_error_m", "max_position_error_m", "max_abs_u_V"),
    "figure8": ("rms_position_error_m", "max_position_error_m", "max_abs_u_V"),
}


def _finite(v) -> bool:
    return v is not None and not isinstance(v, str) and math.isfinite(float(v))


def _categories(values):
    """An axis's categories, ``(labels, index_of)``: its values, or, for more than
    :data:`MAX_CATEGORIES` numbers (a random design draws a new one per sample),
    :data:`BINS` equal bins over their range, labelled by their bounds."""
    vals = sorted(set(values))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
    if not numeric or len(vals) <= MAX_CATEGORIES:
        at = {v: k for k, v in enumerate(vals)}
        return [v if isinstance(v, str) else f"{v:g}" for v in vals], at.__getitem__
    edges = np.linspace(float(vals[0]), float(vals[-1]), BINS + 1)

    def index_of(v):
        return min(int(np.searchsorted(edges, float(v), side="right")) - 1, BINS - 1)

    return [f"{a:.3g}-{b:.3g}" for a, b in zip(edges[:-1], edges[1:], strict=True)], index_of


def _grid(rows, ax_x, ax_y, metric, cats):
    """The metric's mean per cell of ``cats`` = (x categories, y categories)."""
    (xs, xi), (ys, yi) = cats
    sums = np.zeros((len(ys), len(xs)))
    counts = np.zeros_like(sums)
    for r in rows:
        if _finite(r[metric]):
            i, j = yi(r[ax_y]), xi(r[ax_x])
            sums[i, j] += float(r[metric])
            counts[i, j] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return xs, ys, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _cats(rows, ax_x, ax_y):
    return _categories([r[ax_x] for r in rows]), _categories([r[ax_y] for r in rows])


def _controllers(rows):
    seen = []
    for r in rows:
        if r["controller"] not in seen:
            seen.append(r["controller"])
    return seen


def _panel_grid(n):
    cols = min(n, 3)
    return (n + cols - 1) // cols, cols


def _heat(ax, xs, ys, z, title, ax_x, ax_y, label, vmin=None, vmax=None):
    im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis", vmin=vmin, vmax=vmax)
    rot = 30 if max(map(len, xs), default=0) > 5 else 0  # bin labels: "0.0125-0.025"
    ax.set_xticks(range(len(xs)), xs, fontsize=7, rotation=rot)
    ax.set_yticks(range(len(ys)), ys, fontsize=7)
    ax.set_xlabel(ax_x)
    ax.set_ylabel(ax_y)
    ax.set_title(title, fontsize=9)
    scale = float(np.nanmax(np.abs(z))) if np.isfinite(z).any() else 1.0
    for i in range(z.shape[0]):
        for j in range(z.shape[1]):
            if math.isfinite(z[i, j]):
                ax.text(j, i, f"{rounded(float(z[i, j]), scale):.3g}", ha="center",
                        va="center", fontsize=6, color="w")
    return im


def heat_maps(rows, axes2, out: Path) -> list[Path]:
    """One PNG per experiment and metric over the two axes ``axes2``."""
    written = []
    ax_x, ax_y = axes2
    for exp in sorted({r["experiment"] for r in rows}):
        er = [r for r in rows if r["experiment"] == exp]
        ctrls = _controllers(er)
        cats = _cats(er, ax_x, ax_y)
        for metric in MAIN_METRICS.get(exp, ()):
            if not any(_finite(r[metric]) for r in er):
                continue
            zs = [(_grid([r for r in er if r["controller"] == c], ax_x, ax_y, metric, cats), c)
                  for c in ctrls]
            finite = [v for (_, _, z), _ in zs for v in z.ravel() if math.isfinite(v)]
            lo, hi = (min(finite), max(finite)) if finite else (0, 1)
            nr, nc = _panel_grid(len(ctrls))
            fig, axs = plots.new_figure(nr, nc, size=(3.6 * nc, 3.0 * nr), squeeze=False)
            im = None
            for k, ((xs, ys, z), c) in enumerate(zs):
                im = _heat(axs[k // nc][k % nc], xs, ys, z, f"{exp}: {c}", ax_x, ax_y, metric,
                           lo, hi)
            for k in range(len(zs), nr * nc):
                axs[k // nc][k % nc].set_visible(False)
            if im is not None:
                fig.colorbar(im, ax=axs, label=f"{metric} (mean over seeds)")
            written.append(plots.save(fig, out / f"heat_{exp}_{metric}.png"))
    return written


def box_plots(rows, axis: str, out: Path) -> list[Path]:
    """One PNG per experiment and metric: per controller, boxes over seeds at each value of
    ``axis``."""
    written = []
    for exp in sorted({r["experiment"] for r in rows}):
        er = [r for r in rows if r["experiment"] == exp]
        ctrls = _controllers(er)
        xs, index_of = _categories([r[axis] for r in er])
        for metric in MAIN_METRICS.get(exp, ()):
            if metric == "completed" or not any(_finite(r[metric]) for r in er):
                continue
            width_in = min(BOX_MAX_WIDTH, max(6.4, 0.6 * len(xs) * len(ctrls)))
            fig, ax = plots.new_axes(f"{exp}: {metric} over seeds", axis, metric,
                                     size=(width_in, 3.8))
            width = 0.8 / max(len(ctrls), 1)
            for k, c in enumerate(ctrls):
                data = [[float(r[metric]) for r in er if r["controller"] == c
                         and index_of(r[axis]) == x and _finite(r[metric])]
                        for x in range(len(xs))]
                pos = [i + (k - (len(ctrls) - 1) / 2) * width for i in range(len(xs))]
                keep = [(p, d) for p, d in zip(pos, data, strict=True) if d]
                if not keep:
                    continue
                bp = ax.boxplot([d for _, d in keep], positions=[p for p, _ in keep],
                                widths=width * 0.9, patch_artist=True, manage_ticks=False)
                color = f"C{k}"
                for patch in bp["boxes"]:
                    patch.set_facecolor(color)
                    patch.set_alpha(0.5)
                ax.plot([], [], color=color, linewidth=6, alpha=0.5, label=c)
            ax.set_xticks(range(len(xs)), xs, fontsize=7,
                          rotation=30 if max(map(len, xs), default=0) > 5 else 0)
            ax.legend(fontsize=7)
            written.append(plots.save(fig, out / f"box_{exp}_{metric}.png"))
    return written


def claim_cells(rows, controller: str = "MPC-COMP", reference: str = "MPC-LMI",
                margin: float = CLAIM_MARGIN, ref_widths: dict | None = None) -> dict:
    """{(noise_std, cs_ratio): (holds, n_seeds)}: Fig. 5's claim per cell, from the
    deadzone runs: for every seed, width(controller) <= margin x width(reference) at the
    same point (same seed; the reference's mean over seeds if a seed is missing).
    ``ref_widths`` {(noise_std, cs_ratio): width} gives the reference's widths instead of
    its runs (only those cells are judged)."""
    dz = [r for r in rows if r["experiment"] == "deadzone"]
    ref: dict = {k: {None: float(w)} for k, w in (ref_widths or {}).items()}
    for r in dz if ref_widths is None else ():
        if r["controller"] == reference and _finite(r["deadzone_width_mps"]):
            ref.setdefault((r["noise_std"], r["cs_ratio"]), {})[r["seed"]] = \
                float(r["deadzone_width_mps"])
    out = {}
    for r in dz:
        if r["controller"] != controller or not _finite(r["deadzone_width_mps"]):
            continue
        key = (r["noise_std"], r["cs_ratio"])
        if key not in ref:
            continue
        w_ref = ref[key].get(r["seed"], float(np.mean(list(ref[key].values()))))
        ok = float(r["deadzone_width_mps"]) <= margin * w_ref
        holds, n = out.get(key, (True, 0))
        out[key] = (holds and ok, n + 1)
    return out


def compensation_map(rows, out: Path, name: str = "compensation_map.png",
                     ref_widths: dict | None = None, ref_label: str = "MPC-LMI's") -> Path | None:
    """``compensation_map.png`` (see the module docstring), or None without deadzone runs
    over noise_std x cs_ratio.  ``ref_widths``: as for :func:`claim_cells`."""
    dz = [r for r in rows if r["experiment"] == "deadzone"]
    if not dz:
        return None
    ctrls = _controllers(dz)
    order = [c for c in ctrls if c.startswith("MPC-COMP")] + \
            [c for c in ("MPC-NOCOMP", "MPC-LMI", "PID") if c in ctrls] + \
            [c for c in ctrls if not c.startswith("MPC-COMP")
             and c not in ("MPC-NOCOMP", "MPC-LMI", "PID")]
    cats = _cats(dz, "noise_std", "cs_ratio")
    (_, xi), (_, yi) = cats
    grids = [(_grid([r for r in dz if r["controller"] == c], "noise_std", "cs_ratio",
                    "deadzone_width_mps", cats), c) for c in order]
    finite = [v for (_, _, z), _ in grids for v in z.ravel() if math.isfinite(v)]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    nr, nc = _panel_grid(len(order))
    fig, axs = plots.new_figure(nr, nc, size=(3.8 * nc, 3.2 * nr), squeeze=False)
    im = None
    have_ref = "MPC-LMI" in ctrls or bool(ref_widths)
    for k, ((xs, ys, z), c) in enumerate(grids):
        ax = axs[k // nc][k % nc]
        im = _heat(ax, xs, ys, z, f"dead-zone width: {c}", "noise std [rad/s]", "Cs/C",
                   "width", lo, hi)
        if have_ref and c.startswith("MPC-COMP"):
            boxed: dict = {}  # a bin (random designs) holds where each of its points does
            for (noise, cs), (holds, _) in claim_cells(dz, c, ref_widths=ref_widths).items():
                cell = (xi(noise), yi(cs))
                boxed[cell] = boxed.get(cell, True) and holds
            for (j, i), holds in boxed.items():
                if holds:
                    ax.add_patch(_rect(j, i))
            ax.set_title(f"dead-zone width: {c}\n(boxed: <= {CLAIM_MARGIN:.0%} of {ref_label}, "
                         "every seed)", fontsize=8)
    for k in range(len(grids), nr * nc):
        axs[k // nc][k % nc].set_visible(False)
    if im is not None:
        fig.colorbar(im, ax=axs, label="dead-zone width [m/s] (mean over seeds)")
    return plots.save(fig, out / name)


def _rect(j, i):
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2)
