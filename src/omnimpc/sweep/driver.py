"""Running a sweep on Dask: batches of points, results as Parquet, resumable.

* The points of the configuration (:meth:`SweepConfig.points`, a fixed order)
  not yet in ``DIR`` are cut into batches and submitted to a Dask cluster: a
  local one (one single-threaded worker process per core, or ``workers``) or
  the scheduler at ``scheduler``.
* Each finished batch is written at once, atomically, as
  ``DIR/parts/part-<first index>.parquet``; at the end every part and the
  previous ``DIR/results.parquet`` are merged into a new ``results.parquet``
  (one row per run, sorted by the point's index) and the parts removed.  An
  interrupted sweep keeps its parts, so a rerun computes only the missing
  points (keyed by :attr:`Point.run_id`, a hash of everything that defines
  the run).
* A run depends only on its point (noise seeds included): results are
  deterministic for a given configuration; only ``wall_s`` varies.  Without
  noise the seed has no effect, so the repetitions of a noise-free point are
  computed once and copied (:attr:`Point.outcome_id`).

dask, distributed and pyarrow are the optional extra ``[sweep]``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

from ..atomic import atomic_path
from ..errors import require_extra
from ..params import RobotParams
from .config import SweepConfig
from .runner import run_points

__all__ = ["run_sweep", "need_extra", "read_results", "write_parquet", "limited", "summarise"]

def need_extra():
    """Import the sweep's optional dependencies, or one clear error (MissingExtraError)."""
    require_extra("sweep", "omnimpc sweep")


def write_parquet(rows: list[dict], path: Path) -> None:
    """``rows`` as a Parquet table at ``path``, atomically (temporary file, then rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(pa.Table.from_pylist(rows), tmp)


def read_results(out: Path) -> list[dict]:
    """Rows of ``results.parquet`` and of any leftover parts (an interrupted run)."""
    import pyarrow.parquet as pq

    rows = []
    files = [out / "results.parquet"] if (out / "results.parquet").exists() else []
    files += sorted((out / "parts").glob("part-*.parquet")) if (out / "parts").exists() else []
    for f in files:
        rows.extend(pq.read_table(f).to_pylist())
    return rows


class _Progress:
    """A one-line progress bar on stderr (a line per 10 % when stderr is not a terminal)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.done = total, enabled and total > 0, 0
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self._shown = -1

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        frac = self.done / self.total
        el = time.perf_counter() - self.t0
        if self.tty:
            bar = "#" * int(30 * frac)
            print(f"\rsweep: [{bar:<30}] {self.done}/{self.total} runs, {el:.1f} s",
                  end="", file=sys.stderr, flush=True)
        elif int(frac * 10) > self._shown:
            self._shown = int(frac * 10)
            print(f"sweep: {self.done}/{self.total} runs, {el:.1f} s", file=sys.stderr,
                  flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def _batches(todo, c_batch: int = 40, py_batch: int = 2):
    """Runs of the fast loop in big batches (one C call each), Python-loop runs in small
    ones (they take 100-1000x longer), each in point order."""
    from .runner import C_CONTROLLERS

    def in_c(point):
        return point.controller in C_CONTROLLERS and point.plant == "simulated"

    fast = [it for it in todo if in_c(it[1])]
    slow = [it for it in todo if not in_c(it[1])]
    out = [slow[i:i + py_batch] for i in range(0, len(slow), py_batch)]
    out += [fast[i:i + c_batch] for i in range(0, len(fast), c_batch)]
    return out


def limited(points, limit: int, seed: int) -> tuple[list, str]:
    """About ``limit`` of ``points`` that span the design: ``(index, point)`` pairs (index in
    ``points``) and a sentence saying how they were chosen.

    Whole cells are taken (an axis combination and a seed, with every experiment and
    controller of it: the summary compares the controllers on the same cells), as many
    as ``limit`` runs hold (at least one), drawn by a shuffle seeded by ``seed`` and
    stratified: each next cell is, of those left, the one whose axis values and seed were
    taken least so far.  The first ``limit`` runs in design order would cover only the
    first value of the first axis.
    """
    import numpy as np

    cells: dict = {}
    for i, p in enumerate(points):
        cells.setdefault((p.axes, p.seed), []).append(i)
    keys = list(cells)
    per = len(points) // max(len(keys), 1)
    want = min(len(keys), max(1, limit // max(per, 1)))
    order = [keys[k] for k in np.random.default_rng(seed).permutation(len(keys))]

    def strata(key):  # the values a cell takes: its varying axes' and its seed
        axes, s = key
        return [(n, v) for n, v in axes if n in varying] + [("seed", s)]

    varying = {n for n, _ in keys[0][0] if len({dict(k[0])[n] for k in keys}) > 1} \
        if keys else set()
    taken: dict = {}
    chosen = []
    if want * len(order) <= 2_000_000:  # stratified; beyond that the shuffle alone
        left = order
        for _ in range(want):
            best = min(range(len(left)),
                       key=lambda j: sum(taken.get(v, 0) for v in strata(left[j])))
            pick = left.pop(best)
            chosen.append(pick)
            for v in strata(pick):
                taken[v] = taken.get(v, 0) + 1
    else:
        chosen = order[:want]
    picked = sorted(i for k in chosen for i in cells[k])
    how = (f"--limit {limit}: {want} of {len(keys)} cells (axis values and seed; "
           f"{len(picked)} runs, every experiment and controller of each), a stratified "
           f"shuffle (seed {seed}) spanning the swept axes")
    return [(i, points[i]) for i in picked], how


def run_sweep(cfg: SweepConfig, out, params: RobotParams, *, workers: int | None = None,
              scheduler: str | None = None, limit: int | None = None,
              progress: bool = True) -> dict:
    """Run the missing points of ``cfg`` (about ``limit`` runs of them: :func:`limited`)
    into ``out``; return ``{"rows": all result rows, "computed": n, "skipped": n,
    "wall_s": s, "subset": how the points were chosen or None}``."""
    need_extra()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    points = list(enumerate(cfg.points()))
    subset = None
    if limit is not None and limit < len(points):
        points, subset = limited([p for _, p in points], limit, cfg.seed)
    previous = read_results(out)
    done = {r["run_id"] for r in previous}
    todo = [(i, p) for i, p in points if p.run_id not in done]
    t0 = time.perf_counter()
    if todo:
        _compute(todo, out, params, workers, scheduler, progress)
    wall = time.perf_counter() - t0
    wanted = {p.run_id for _, p in points}
    rows = {r["run_id"]: r for r in read_results(out)}
    merged = sorted(rows.values(), key=lambda r: r["index"])
    write_parquet(merged, out / "results.parquet")
    for f in (out / "parts").glob("part-*.parquet") if (out / "parts").exists() else []:
        f.unlink()
    if (out / "parts").exists():
        (out / "parts").rmdir()
    these = [r for r in merged if r["run_id"] in wanted]
    return {"rows": these, "computed": len(todo), "skipped": len(points) - len(todo),
            "wall_s": wall, "subset": subset}


def _compute(todo, out: Path, params, workers, scheduler, progress) -> None:
    from distributed import Client, LocalCluster, as_completed

    # repetitions that cannot differ (no noise) are computed once and copied
    copies: dict = {}
    unique = []
    for index, point in todo:
        key = point.outcome_id
        if key not in copies:
            copies[key] = []
            unique.append((index, point))
        else:
            copies[key].append((index, point))
    batches = _batches(unique)
    bar = _Progress(len(todo), progress)
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        n = workers or os.cpu_count() or 1
        # one thread per worker process, and no BLAS threads of their own: the runs are
        # single-threaded C and numpy, and the cores are the workers'
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=40,
                               env={"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                                    "MKL_NUM_THREADS": "1"})
        client = Client(cluster)
    try:
        futures = [client.submit(run_points, b, params, pure=False) for b in batches]
        by_index = dict(unique)
        for fut in as_completed(futures):
            rows = fut.result()
            for r in list(rows):
                for index, point in copies[by_index[r["index"]].outcome_id]:
                    rows.append({**r, "run_id": point.run_id, "index": index, "rep": point.rep,
                                 "seed": point.seed})
            first = min(r["index"] for r in rows)
            write_parquet(rows, out / "parts" / f"part-{first:09d}.parquet")
            bar.update(len(rows))
    finally:
        bar.close()
        client.close()
        if cluster is not None:
            cluster.close()


def _cell(r: dict, swept: list[str]) -> tuple:
    """A run's cell: its swept axis values and its noise seed."""
    return (*(r.get(a) for a in swept), r.get("seed"))


def _median(vals: list[float]) -> float:
    vals = sorted(vals)
    h = len(vals) // 2
    return vals[h] if len(vals) % 2 else 0.5 * (vals[h - 1] + vals[h])


def summarise(rows: list[dict], swept: list[str], subset: str | None = None) -> tuple[dict, str]:
    """Per experiment and controller: runs, completion/stall/spin rates, and the median of
    each metric that applies; as a JSON-ready dict and a Markdown table.

    The controllers of an experiment are compared on the cells (swept axis values and
    seed) where every one of them ran; the runs outside those are counted and left out
    (``summary["_compared"]``).  Medians below round-off are 0 (metrics.rounded).
    ``subset`` says how a ``--limit`` chose the runs (:func:`limited`).
    """
    from .metrics import METRIC_COLUMNS, rounded
    from .plots import MAIN_METRICS

    by_exp: dict = {}
    for r in rows:
        by_exp.setdefault(r["experiment"], {}).setdefault(r["controller"], []).append(r)
    summary: dict = {"_compared": {}}
    lines = ["# Sweep summary", "",
             f"{len(rows)} runs; swept: {', '.join(swept) or 'nothing'}.", ""]
    if subset:
        lines += [f"A subset: {subset}.", ""]
    for exp, per in sorted(by_exp.items()):
        cells = [{_cell(r, swept) for r in rs} for rs in per.values()]
        common = set.intersection(*cells)
        left = sum(_cell(r, swept) not in common for rs in per.values() for r in rs)
        summary["_compared"][exp] = {"cells": len(common), "runs_left_out": left}
        out: dict = {}
        for ctrl, rs in sorted(per.items()):
            rs = [r for r in rs if _cell(r, swept) in common]
            if not rs:
                continue
            s = {"runs": len(rs)}
            for flag in ("completed", "stalled", "spin"):
                s[f"{flag}_fraction"] = sum(bool(r[flag]) for r in rs) / len(rs)
            for m in METRIC_COLUMNS:
                vals = [float(r[m]) for r in rs if r[m] is not None
                        and not isinstance(r[m], bool) and math.isfinite(float(r[m]))]
                if vals and m not in ("rows",):
                    s[f"{m}_median"] = rounded(_median(vals), max(abs(v) for v in vals))
            out[ctrl] = s
        summary[exp] = out
        lines += [f"## {exp}", ""]
        if len(per) > 1:
            lines += [f"All {len(per)} controllers on the same {len(common)} cells (swept "
                      "values and seed)" + (f"; {left} runs outside them left out." if left
                                            else "."), ""]
        if not out:
            lines += ["No cell where every controller ran: nothing to compare.", ""]
            continue
        first = next(iter(out.values()))
        keys = [f"{m}_median" for m in (*MAIN_METRICS.get(exp, ()), "stall_s")
                if f"{m}_median" in first]
        lines += ["| controller | runs | completed | stalled | spin | "
                  + " | ".join(k.removesuffix("_median") + " (median)" for k in keys) + " |",
                  "|---|---|---|---|---|" + "---|" * len(keys)]
        for ctrl, s in out.items():
            vals = " | ".join(f"{s.get(k, float('nan')):.4g}" for k in keys)
            lines.append(f"| {ctrl} | {s['runs']} | {s['completed_fraction']:.0%} | "
                         f"{s['stalled_fraction']:.0%} | {s['spin_fraction']:.0%} | {vals} |")
        lines.append("")
    return summary, "\n".join(lines)
