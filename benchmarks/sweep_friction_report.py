"""The tables of benchmarks/sweep_friction.toml's results: where each controller completes the
square, stalls or spins, by how the friction was identified, by encoder and by input delay
(and of benchmarks/sweep_mujoco.toml's: by break-away and floor friction).

    .venv/bin/python benchmarks/sweep_friction_report.py sweep-friction/

Each cell is "completed / stalled / spin" as percentages of its runs (omnimpc.sweep.metrics:
``completed`` all four goals reached; ``stalled`` at rest >= 1 s while the reference asks
for motion; ``spin`` |w| 1 rad/s beyond any |wbar|; a run may stall and spin).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

from omnimpc.sweep.driver import read_results

ORDER = ("MPC-COMP", "MPC-COMP-W", "MPC-COMP-OF", "MPC-NOCOMP", "PID")


def friction_class(r: dict) -> str:
    e = [r[f"friction_error_{i}"] for i in (1, 2, 3)]
    if all(v == 0.0 for v in e):
        return "as identified (0 %)"
    if max(e) <= 0.0:
        return "under-estimated (-50 %)"
    if min(e) >= 0.0:
        return "over-estimated (+100 %)"
    return "mixed (-50 % and +100 %)"


def cell(rs: list) -> str:
    n = len(rs)
    pct = [100.0 * sum(bool(r[k]) for r in rs) / n for k in ("completed", "stalled", "spin")]
    return " / ".join(f"{p:.0f}" for p in pct)


def median_cell(rs: list, metric: str, scale: float) -> str:
    vals = sorted(float(r[metric]) * scale for r in rs
                  if r[metric] is not None and math.isfinite(float(r[metric])))
    return f"{statistics.median(vals):.3g}" if vals else "-"


def table(rows: list, key, title: str, cell=cell) -> list[str]:
    groups = sorted({key(r) for r in rows}, key=str)
    ctrls = [c for c in ORDER if any(r["controller"] == c for r in rows)]
    out = [f"| {title} | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for g in groups:
        cells = [cell([r for r in rows if key(r) == g and r["controller"] == c]) for c in ctrls]
        n = sum(1 for r in rows if key(r) == g) // max(len(ctrls), 1)
        out.append(f"| {g} ({n} runs each) | " + " | ".join(cells) + " |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="the sweep's --out directory")
    args = ap.parse_args(argv)
    rows = [r for r in read_results(args.out) if r["experiment"] == "square"]
    if not rows:
        print(f"{args.out}: no square runs", file=sys.stderr)
        return 1
    lines = [f"{len(rows)} runs; each cell: completed / stalled / spin [% of runs]", ""]
    lines += table(rows, lambda r: "all", "runs") + [""]
    if rows[0]["plant"] == "mujoco":  # benchmarks/sweep_mujoco.toml
        key = lambda r: (f"break-away {r['wheel_breakaway_V']:g} V, "  # noqa: E731
                         f"floor {r['floor_friction']:g}")
        lines += table(rows, key, "MuJoCo robot") + ["", "Median peak distance from the "
                                                     "square's sides [mm]:", ""]
        lines += table(rows, key, "MuJoCo robot (peak error, mm)",
                       cell=lambda rs: median_cell(rs, "peak_position_error_m", 1e3))
        print("\n".join(lines))
        return 0
    lines += table(rows, friction_class, "friction identified") + [""]
    lines += table(rows, lambda r: f"{r['encoder_cpr']} counts, delay {r['input_delay']}",
                   "encoder, input delay") + [""]
    lines += table(rows, lambda r: f"noise {r['noise_std']:g} rad/s", "wheel-speed noise")
    lines += ["", "Median peak distance from the square's sides [mm], and median largest |w| "
              "[rad/s] (the square asks for at most 1.57 rad/s):", ""]
    lines += table(rows, friction_class, "friction identified (peak error, mm)",
                   cell=lambda rs: median_cell(rs, "peak_position_error_m", 1e3)) + [""]
    lines += table(rows, lambda r: f"{r['encoder_cpr']} counts, delay {r['input_delay']}",
                   "encoder, input delay (max abs w)",
                   cell=lambda rs: median_cell(rs, "max_abs_w", 1.0))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
