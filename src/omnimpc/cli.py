"""The ``omnimpc`` command line."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from .errors import InputError, ParameterError
from .params import dump_params, load_params

__all__ = ["main"]

# figure name -> module under omnimpc.experiments with run(out_dir, params)
FIGURES = {"fig2": "fig2", "fig4": "fig4", "fig5": "fig5", "fig6": "fig6"}


def _cmd_params(args) -> int:
    sys.stdout.write(dump_params(load_params(args.params)))
    return 0


def _cmd_model(args) -> int:
    from .discretize import discretize
    from .model import continuous_model

    params = load_params(args.params)
    cont = continuous_model(params)
    disc = discretize(cont, args.ts)
    out = {
        "T_s": disc.T_s,
        "A": cont.A.tolist(),
        "B": cont.B.tolist(),
        "K": cont.K.tolist(),
        "Ad": disc.Ad.tolist(),
        "Bd": disc.Bd.tolist(),
        "Kd": disc.Kd.tolist(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            print(f"{key} = {value}")
    return 0


def _cmd_reproduce(args) -> int:
    from .experiments.output import write_metrics

    params = load_params(args.params)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = list(FIGURES) if args.figure == "all" else [args.figure]
    sections = ["# omnimpc reproduction of Barreto S. et al. (2014)", ""]
    metrics_path = out / "metrics.json"
    if metrics_path.exists() and args.figure == "all":
        metrics_path.unlink()
    for name in names:
        module = importlib.import_module(f".experiments.{FIGURES[name]}", __package__)
        print(f"omnimpc: reproducing {name} ...", file=sys.stderr, flush=True)
        metrics, report = module.run(out, params=params)
        write_metrics(metrics_path, metrics)
        sections.append(report)
    (out / "report.md").write_text("\n".join(sections), encoding="utf-8")
    print(f"omnimpc: wrote {out}/ (report.md, metrics.json, PNG, CSV)", file=sys.stderr)
    return 0


def _controller_from_args(args, params, ubar: str = "zero"):
    """MPC-COMP for the robot in ``params`` with the CLI's tuning flags."""
    from .discretize import discretize
    from .model import continuous_model
    from .mpc import MPCComp, MPCTuning

    tuning = MPCTuning(Q=args.q, R=args.r, H_p=args.hp, H_u=args.hu, u_max=args.umax,
                       bound=args.bound, solver=args.solver, ubar=ubar)
    return MPCComp(discretize(continuous_model(params)), tuning, u_max=params.u_max,
                   compensation=not args.no_compensation)


def _solve_line(ctrl, text: str):
    """Parse one JSONL request; returns (x, ref, ubar) or raises InputError."""
    import numpy as np

    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not JSON: {exc.msg} at column {exc.colno}") from exc
    if not isinstance(obj, dict):
        raise InputError("expected a JSON object with keys x and ref")
    unknown = set(obj) - {"x", "ref", "ubar"}
    if unknown:
        raise InputError(f"unknown key(s) {sorted(unknown)}; allowed: x, ref, ubar")

    def array(key, shape):
        if key not in obj:
            raise InputError(f"missing key {key!r}")
        try:
            a = np.array(obj[key], dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{key} = {obj[key]!r}: not numbers") from exc
        if a.shape != shape:
            raise InputError(f"{key}: shape {list(a.shape)}, expected {list(shape)}")
        return a

    x = array("x", (3,))
    ref = array("ref", (ctrl.H_p, 3))
    ubar = array("ubar", (ctrl.H_u, 3)) if "ubar" in obj else np.zeros((ctrl.H_u, 3))
    return x, ref, ubar


def _cmd_solve(args) -> int:
    from .mpc import Status

    params = load_params(args.params)
    # ubar "given" with zeros is ubar = 0; lines may carry their own ubar
    ctrl = _controller_from_args(args, params, ubar="given")
    source = sys.stdin if args.input == "-" else open(args.input, encoding="utf-8")  # noqa: SIM115
    failures = 0
    with source:
        for lineno, text in enumerate(source, start=1):
            if not text.strip():
                continue
            try:
                x, ref, ubar = _solve_line(ctrl, text)
            except InputError as exc:
                failures += 1
                print(f"omnimpc: error: {args.input}:{lineno}: {exc}", file=sys.stderr)
                print(json.dumps({"line": lineno, "error": str(exc)}), flush=True)
                continue
            r = ctrl.step(x, ref, ubar)
            out = {
                "u": list(r.u),
                "u_c": list(r.u_c),
                "u_f": list(r.u_f),
                "status": Status(r.status).name.lower(),
                "iterations": r.iterations,
                "fallback": r.fallback,
            }
            print(json.dumps(out), flush=True)
    return 1 if failures else 0


def _cmd_compare(args) -> int:
    from .controllers import CONTROLLERS
    from .experiments import compare
    from .experiments.output import write_metrics

    params = load_params(args.params)
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    for n in names:
        if n not in CONTROLLERS:
            raise ParameterError("controllers", n, f"unknown; choose from {', '.join(CONTROLLERS)}")
    out = Path(args.out)
    metrics, report = compare.run(out, names, args.experiment, params, args.waypoints)
    write_metrics(out / "metrics.json", metrics)
    (out / "report.md").write_text(report, encoding="utf-8")
    print(report)
    return 0


def _cmd_bench(args) -> int:
    from . import bench, bench_c_peers

    exe = Path(args.c_bench) if args.c_bench else Path("build/core/omnimpc_bench")
    c_bench = None
    if not args.no_c:
        runners = []
        if exe.exists():
            runners.append(bench.c_bench_runner(exe.resolve(), rounds=args.rounds))
        else:
            print(f"omnimpc bench: no C benchmark at {exe} (build it: make bench); "
                  "omnimpc-c rows left out", file=sys.stderr)
        try:
            bench_c_peers.build()
            runners.append(bench_c_peers.runner(args.rounds))
        except RuntimeError as exc:  # reported, never silently dropped
            print(f"omnimpc bench: C peers (qpOASES, HPIPM) left out: {exc}", file=sys.stderr)
        c_bench = bench_c_peers.chain(*runners) if runners else None
    result = bench.run_bench(n_random=args.random, rounds=args.rounds, c_bench=c_bench)
    print(bench.format_table(result))
    if args.json:
        text = bench.to_json(result)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(text + "\n", encoding="utf-8")
            Path(args.json).with_suffix(".full.json").write_text(
                json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


def _add_tuning_flags(p) -> None:
    p.add_argument("--hp", type=int, default=3, help="prediction horizon H_p (default 3)")
    p.add_argument("--hu", type=int, default=3, help="control horizon H_u (default 3)")
    p.add_argument("--q", type=float, default=100.0, help="state weight, Q = q I (default 100)")
    p.add_argument("--r", type=float, default=0.01, help="input weight, R = r I (default 0.01)")
    p.add_argument("--umax", type=float, default=None, help="voltage bound [V] (default u_max)")
    p.add_argument("--bound", choices=["first", "horizon"], default="first",
                   help="bound u(k) only (paper) or every move of the horizon")
    p.add_argument("--solver", choices=["ipm", "active_set"], default="ipm")
    p.add_argument("--no-compensation", action="store_true", help="u_f = 0 (MPC-NOCOMP)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="omnimpc",
        description="Friction-compensated MPC for three-wheeled omnidirectional robots.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("params", help="print the robot parameters as TOML (Table I by default)")
    p.add_argument("--params", metavar="FILE.toml", help="parameter file to load")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("model", help="print A, B, K and the ZOH A_d, B_d, K_d")
    p.add_argument("--params", metavar="FILE.toml")
    p.add_argument("--ts", type=float, default=None, metavar="SECONDS",
                   help="sample time [s] (default: T_s of the parameters)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("solve", help="MPC-COMP steps for JSON lines {x, ref[, ubar]}")
    p.add_argument("--input", required=True, metavar="FILE.jsonl", help="requests ('-': stdin)")
    p.add_argument("--params", metavar="FILE.toml")
    _add_tuning_flags(p)
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("reproduce", help="reproduce the paper's figures in simulation")
    p.add_argument("figure", choices=[*FIGURES, "all"])
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--params", metavar="FILE.toml")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("compare", help="compare controllers on one experiment")
    p.add_argument("--controllers", default="MPC-COMP,MPC-LMI,PID",
                   help="comma-separated names (MPC-COMP, MPC-COMP-REF, MPC-NOCOMP, MPC-LMI, PID)")
    p.add_argument("--experiment", default="square",
                   choices=["square", "deadzone", "circle", "figure8", "waypoints"])
    p.add_argument("--waypoints", metavar="FILE.csv", help="t,x,y,theta rows (waypoints)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--params", metavar="FILE.toml")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("bench", help="time the controller step against peer QP solvers")
    p.add_argument("--json", metavar="FILE", help="write the rows as JSON ('-': stdout)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds (default 5)")
    p.add_argument("--random", type=int, default=1500, help="random instances beside the "
                   "closed-loop ones (default 1500)")
    p.add_argument("--c-bench", metavar="PATH", help="C benchmark program "
                   "(default build/core/omnimpc_bench)")
    p.add_argument("--no-c", action="store_true", help="leave out the C rows")
    p.set_defaults(func=_cmd_bench)

    from . import identify_cli
    from .link import cli as link_cli

    link_cli.add_parsers(sub)
    identify_cli.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``omnimpc`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ParameterError, InputError) as exc:
        print(f"omnimpc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
