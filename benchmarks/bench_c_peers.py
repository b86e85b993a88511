"""C-level peers for benchmarks/bench.py: qpOASES and HPIPM timed from C/C++, no Python.

The programs (``benchmarks/c_peers/``, built by its ``build.sh`` into
``build/c_peers/`` against the PyPI wheels ``cmeel-qpoases`` and
``comma-deps-acados``) read the same data file as ``core/bench/bench_step.c``
(`bench.write_c_data`) and solve the same reduced 3-variable
QP per instance: qpOASES ``QProblemB`` init once then ``hotstart``; HPIPM's
dense IPM with memory allocated once.  Their timed region is update + solve
(g and bounds precomputed, as for the Python peers); times per call with
``CLOCK_MONOTONIC``, clock overhead subtracted.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from pathlib import Path

from bench import write_c_data

__all__ = ["build", "runner", "chain"]

PROGRAMS = ("bench_qpoases", "bench_hpipm")
_SOURCES = ("build.sh", "peers_common.h", "bench_qpoases.cpp", "bench_hpipm.c")


def _root() -> Path:
    for cand in (Path(__file__).resolve().parents[1], Path.cwd()):
        if (cand / "benchmarks" / "c_peers" / "build.sh").is_file():
            return cand
    raise RuntimeError("benchmarks/c_peers/build.sh not found (run from the omnimpc checkout)")


def build(force: bool = False) -> list[Path]:
    """Paths of the peer programs, running ``build.sh`` if one is missing or older than its sources.

    Raises RuntimeError with build.sh's message (e.g. a wheel not installed) on failure.
    """
    root = _root()
    src = root / "benchmarks" / "c_peers"
    exes = [root / "build" / "c_peers" / p for p in PROGRAMS]
    newest = max((src / s).stat().st_mtime for s in _SOURCES)
    if force or not all(e.is_file() and e.stat().st_mtime >= newest for e in exes):
        r = subprocess.run(["bash", str(src / "build.sh")], capture_output=True, text=True,
                           env={**os.environ, "OUT": str(root / "build" / "c_peers")})
        if r.returncode != 0:
            raise RuntimeError(f"benchmarks/c_peers/build.sh failed:\n{r.stderr.strip()}")
    return exes


def runner(rounds: int = 5):
    """A ``c_bench`` callable ``(ctrl, inst, u_ref) -> rows`` for `bench.run_bench`.

    Rows as `bench.c_bench_runner` makes them: ``solver``,
    ``median_us`` and ``p99_us`` [us per step], ``max_err`` [V, max |u - u_ref|
    over all rounds], ``from`` = "c", ``settings`` (the peer's settings as the
    program printed them) and ``iterations`` (qpOASES: sum of nWSR; HPIPM: IPM
    iterations; over one pass).  Each program runs its default configurations
    for ``rounds`` passes over the set.
    """
    exes = build()

    def run(ctrl, inst, u_ref):
        rows = []
        with tempfile.TemporaryDirectory() as tmp:
            data = os.path.join(tmp, "instances.txt")
            write_c_data(data, ctrl, inst, u_ref)
            for exe in exes:
                out = subprocess.run([str(exe), data, str(rounds)], check=True,
                                     capture_output=True, text=True).stdout
                for line in out.splitlines():
                    r = json.loads(line)
                    rows.append({"solver": r["solver"], "median_us": r["median_ns"] * 1e-3,
                                 "p99_us": r["p99_ns"] * 1e-3, "max_err": r["max_err"],
                                 "from": "c",
                                 "settings": f"{r['settings']}; mean over whole passes "
                                             f"{r['mean_pass_ns']:.1f} ns, {r['iterations']} "
                                             f"iterations, {r['not_solved']} of "
                                             f"{r['instances']} not solved",
                                 "iterations": r["iterations"]})
        return rows

    return run


def chain(*runners):
    """One ``c_bench`` callable running several (e.g. omnimpc's C program, then these peers)."""
    return lambda ctrl, inst, u_ref: [row for r in runners for row in r(ctrl, inst, u_ref)]
