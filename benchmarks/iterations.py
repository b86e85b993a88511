"""Iteration counts of the controller step on the fixed benchmark set: the exact
regression measure of the solvers (wall time is not).

    .venv/bin/python benchmarks/iterations.py            # print and write iterations.json
    .venv/bin/python benchmarks/iterations.py --check    # compare with the committed file

A change in these numbers means the solver's path changed; whether that is
right is decided by the correctness tests (quadprog, KKT), not by this file.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import bench
from omnimpc import TABLE_I
from omnimpc.discretize import discretize
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp, MPCTuning

FILE = Path(__file__).with_name("iterations.json")


def counts() -> dict:
    d = discretize(continuous_model(TABLE_I))
    inst = bench.make_instances()
    out = {"instances": len(inst)}
    for name, tuning in (("ipm", MPCTuning(solver="ipm")),
                         ("ipm_pure", MPCTuning(solver="ipm", polish=0, tol=1e-14)),
                         ("active_set", MPCTuning(solver="active_set")),
                         ("ipm_bound_horizon", MPCTuning(solver="ipm", bound="horizon")),
                         ("active_set_bound_horizon",
                          MPCTuning(solver="active_set", bound="horizon"))):
        ctrl = MPCComp(d, tuning)
        its = [ctrl.step(inst.x[k], inst.xbar[k]).iterations for k in range(len(inst))]
        hist = Counter(its)
        out[name] = {"total": sum(its), "max": max(its),
                     "histogram": {str(k): hist[k] for k in sorted(hist)}}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with iterations.json")
    args = ap.parse_args()
    now = counts()
    print(json.dumps(now, indent=2))
    if args.check:
        old = json.loads(FILE.read_text())
        if old != now:
            print("iteration counts changed (see above vs benchmarks/iterations.json)",
                  file=sys.stderr)
            return 1
        return 0
    FILE.write_text(json.dumps(now, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
