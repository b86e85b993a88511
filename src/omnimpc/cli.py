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
FIGURES = {"fig2": "fig2"}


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

    p = sub.add_parser("reproduce", help="reproduce the paper's figures in simulation")
    p.add_argument("figure", choices=[*FIGURES, "all"])
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--params", metavar="FILE.toml")
    p.set_defaults(func=_cmd_reproduce)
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
