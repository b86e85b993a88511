"""Per-run metrics of a sweep: the ones of ``metrics.json`` plus completion, stall and spin.

Raw metrics come from the C loop (:mod:`omnimpc.fastloop`, computed as the run
goes) or, for runs of the Python loop, from :func:`raw_from_log`, which uses
the experiments' own metric functions on the log:

* square (Fig. 6): :func:`omnimpc.experiments.fig6.square_metrics`: time to
  each goal, peak position error, largest orientation error after each heading
  transition settled, ``completed`` = every goal reached;
* fig4ab / fig4cd (Fig. 4): the steady-state error (mean abs error over the
  last 1 s of each step) and the settling time into the 2 % + 5 mm/s band of
  :mod:`omnimpc.experiments.fig4`;
* deadzone (Fig. 5): :func:`omnimpc.experiments.fig5.deadzone_metrics`
  (width and span, on the true v against vbar(t));
* circle, figure8: :func:`omnimpc.experiments.compare.path_metrics`;
  ``completed`` = largest position error <= 0.1 m.

Flags for every run: ``stall_s`` is the longest time the robot sat at rest
(true velocity exactly 0 on all three axes) while the reference xbar(k+1)
asked for motion (translation >= 0.05 m/s or rotation >= 0.1 rad/s);
``stalled`` = stall_s >= 1 s.  ``spin`` = the largest true |w| exceeds the
largest |wbar| by more than 1 rad/s.  :func:`flatten` turns raw metrics into
the columns of one row of ``results.parquet`` (NaN where a metric does not
apply to the experiment).  ``nonfinite`` (controller answers that were not
finite, replaced by 0 V) is counted by the C loop; the Python loop's log does
not keep it (0).
"""

from __future__ import annotations

import math

import numpy as np

from ..experiments.compare import path_metrics
from ..experiments.fig5 import deadzone_metrics
from ..experiments.fig6 import square_metrics

__all__ = ["raw_from_log", "flatten", "METRIC_COLUMNS", "STALL_MIN_S", "SPIN_MARGIN",
           "ROUNDOFF", "rounded"]

#: A metric smaller than this times its scale is round-off, shown as 0: the metrics are SI
#: quantities computed from signals of order 0.01..10 in double precision (2.2e-16 per
#: operation, a few thousand operations per run), and every physical resolution they see
#: (an encoder count, 1 mV) is more than 1e-6 of them.
ROUNDOFF = 1e-12


def rounded(value: float, scale: float = 1.0) -> float:
    """``value`` with round-off removed: 0.0 where ``|value|`` <= ROUNDOFF x max(scale, 1)
    (``scale``: the largest magnitude of the same quantity shown beside it), else itself;
    an exact zero then prints as 0, not 7.35e-17."""
    return 0.0 if abs(value) <= ROUNDOFF * max(abs(scale), 1.0) else value

STALL_MIN_S = 1.0
SPIN_MARGIN = 1.0  # rad/s
_NAN = math.nan
N_GOALS = 4

METRIC_COLUMNS = (
    "completed", "stalled", "spin", "stall_s", "max_abs_u_V", "max_abs_w", "rows",
    "nonfinite", "fallbacks", "max_iterations",
    *(f"time_to_goal_G{i + 1}_s" for i in range(N_GOALS)),
    "peak_position_error_m", "max_orientation_error_deg",
    "rms_position_error_m", "max_position_error_m", "max_heading_error_deg",
    "deadzone_width_mps", "deadzone_span_mps",
    *(f"steady_error_{j + 1}_{a}" for j in range(2) for a in ("v", "vn", "w")),
    "settling_time_1_s", "settling_time_2_s",
)


def _flags(log, T_s: float) -> dict:
    xt = np.column_stack([log["v_true"], log["vn_true"], log["w_true"]])
    xb = np.column_stack([log["vbar"], log["vnbar"], log["wbar"]])
    moving = (np.hypot(xb[:, 0], xb[:, 1]) >= 0.05) | (np.abs(xb[:, 2]) >= 0.1)
    rest = np.all(xt == 0.0, axis=1)
    run, best = 0, 0
    for s in moving & rest:
        run = run + 1 if s else 0
        best = max(best, run)
    w = float(np.abs(xt[:, 2]).max()) if xt.size else 0.0
    wb = float(np.abs(xb[:, 2]).max()) if xb.size else 0.0
    return {"stall_s": best * T_s, "stalled": int(best * T_s >= STALL_MIN_S), "max_abs_w": w,
            "max_abs_wbar": wb, "spin": int(w > wb + SPIN_MARGIN)}


def raw_from_log(kind: str, res, T_s: float, *, goals=None, path=None, profile=None,
                 pose0=(0.0, 0.0, 0.0)) -> dict:
    """The raw metrics (the keys of :func:`omnimpc.fastloop.run_batch`'s) of a logged run.

    ``kind``: "goals", "path", "sine" or "steps"; ``res``: a RunResult (or anything with
    the log columns and ``arrivals``).
    """
    u = np.column_stack([res["u1"], res["u2"], res["u3"]])
    out = {"rows": int(len(res["t_s"])), "max_abs_u": float(np.abs(u).max()),
           "nonfinite": 0, "fallbacks": int(np.sum(res["fallback"])),
           "max_iterations": int(np.max(res["iterations"])), "completed": 1,
           "arrivals": list(getattr(res, "arrivals", [])), **_flags(res, T_s)}
    nan = _NAN
    out.update(peak_position_error=nan, max_orientation_error_deg=nan, rms_position_error=nan,
               max_position_error=nan, max_heading_error_deg=nan, deadzone_width=nan,
               deadzone_span=nan, steady_error=[[nan] * 3, [nan] * 3],
               settling_time_step=[nan, nan])
    if kind == "goals":
        m = square_metrics(res, goals, start=tuple(pose0))
        out["completed"] = int(m["completed"])
        out["peak_position_error"] = m["peak_position_error_m"]
        v = m["max_orientation_error_deg"]
        out["max_orientation_error_deg"] = nan if v is None else v
    elif kind == "path":
        m = path_metrics(res, path)
        out["rms_position_error"] = m["rms_position_error_m"]
        out["max_position_error"] = m["max_position_error_m"]
        out["max_heading_error_deg"] = m["max_heading_error_deg"]
        out["completed"] = int(m["max_position_error_m"] <= 0.1)
    elif kind == "sine":
        t = res["t_s"]
        vbar = np.array([profile(tk)[0] for tk in t])
        out["deadzone_width"], out["deadzone_span"] = deadzone_metrics(res["v_true"], vbar)
    elif kind == "steps":  # omnimpc.experiments.fig4.run's arithmetic
        t = res["t_s"]
        x = np.column_stack([res["v"], res["vn"], res["w"]])
        for j, ref in enumerate((profile.first, profile.second)):
            start = j * profile.step_s
            tail = (t >= start + profile.step_s - 1.0) & (t < start + profile.step_s)
            out["steady_error"][j] = np.abs(x[tail] - ref).mean(axis=0).tolist()
            inside = np.all(np.abs(x - ref) <= 0.02 * np.abs(ref) + 0.005, axis=1)
            seg = (t >= start) & (t < start + profile.step_s)
            idx = np.where(seg & ~inside)[0]
            last_out = t[idx[-1]] + T_s if idx.size else start
            out["settling_time_step"][j] = float(last_out - start)
    return out


def _num(v) -> float:
    return _NAN if v is None else float(v)


def flatten(raw: dict) -> dict:
    """Raw metrics -> the metric columns of a results row (floats, NaN where none)."""
    arr = list(raw.get("arrivals", []))
    bounds = [0.0, *arr]
    ttg = [round(b - a, 9) for a, b in zip(bounds, bounds[1:], strict=False)]
    row = {
        "completed": bool(raw["completed"]), "stalled": bool(raw["stalled"]),
        "spin": bool(raw["spin"]), "stall_s": float(raw["stall_s"]),
        "max_abs_u_V": float(raw["max_abs_u"]), "max_abs_w": float(raw["max_abs_w"]),
        "rows": int(raw["rows"]), "nonfinite": int(raw["nonfinite"]),
        "fallbacks": int(raw["fallbacks"]), "max_iterations": int(raw["max_iterations"]),
        "peak_position_error_m": _num(raw["peak_position_error"]),
        "max_orientation_error_deg": _num(raw["max_orientation_error_deg"]),
        "rms_position_error_m": _num(raw["rms_position_error"]),
        "max_position_error_m": _num(raw["max_position_error"]),
        "max_heading_error_deg": _num(raw["max_heading_error_deg"]),
        "deadzone_width_mps": _num(raw["deadzone_width"]),
        "deadzone_span_mps": _num(raw["deadzone_span"]),
        "settling_time_1_s": _num(raw["settling_time_step"][0]),
        "settling_time_2_s": _num(raw["settling_time_step"][1]),
    }
    for i in range(N_GOALS):
        row[f"time_to_goal_G{i + 1}_s"] = ttg[i] if i < len(ttg) else _NAN
    for j in range(2):
        for k, a in enumerate(("v", "vn", "w")):
            row[f"steady_error_{j + 1}_{a}"] = _num(raw["steady_error"][j][k])
    return row
