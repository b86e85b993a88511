"""``omnimpc reproduce`` and ``compare``: the paper's experiments and your own comparisons."""

from __future__ import annotations

import importlib

from ..errors import ParameterError
from ..params import load_params
from ._common import EXIT_OK, add_params, add_plant, info, output_dir, plant_spec, write_text
from .logs import add_viz_options, viz_session

__all__ = ["add_parsers", "FIGURES"]

# figure name -> module under omnimpc.experiments with run(out_dir, params)
FIGURES = {"fig2": "fig2", "fig4": "fig4", "fig5": "fig5", "fig6": "fig6"}
EXPERIMENTS = ("square", "deadzone", "circle", "figure8", "waypoints")
# the figures that drive a plant (fig2 and fig4 are the model's own responses)
CLOSED_LOOP = ("fig5", "fig6")


def _cmd_reproduce(args) -> int:
    from ..experiments.output import write_metrics

    params = load_params(args.params)
    plant = plant_spec(args)
    out = output_dir(args.out, run=f"reproduce, plant {plant.kind}", force=args.force)
    names = list(FIGURES) if args.figure == "all" else [args.figure]
    sections = ["# omnimpc reproduction of Barreto S. et al. (2014)", ""]
    metrics_path = out / "metrics.json"
    if metrics_path.exists() and args.figure == "all":
        metrics_path.unlink()
    viz = viz_session(args, "reproduce", params=params)
    for name in names:
        module = importlib.import_module(f"..experiments.{FIGURES[name]}", __package__)
        info(f"reproducing {name} ...")
        with viz.defaults():
            if plant.kind != "model":
                if name not in CLOSED_LOOP:  # open-loop model figures: no plant to choose
                    info(f"  {name} uses the model only; --plant {plant.kind} does not apply")
                    metrics, report = module.run(out, params=params)
                else:
                    metrics, report = module.run(out, params=params, plant=plant)
            else:
                metrics, report = module.run(out, params=params)
        write_metrics(metrics_path, metrics)
        sections.append(report)
    write_text(out / "report.md", "\n".join(sections))
    info(f"wrote {out}/ (report.md, metrics.json, PNG, CSV)")
    return EXIT_OK


def _cmd_compare(args) -> int:
    from ..controllers import CONTROLLERS, EXTRA_OF
    from ..errors import MissingExtraError, has_extra
    from ..experiments import compare
    from ..experiments.output import write_metrics
    from ..sil import parse_spec

    params = load_params(args.params)
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    for n in names:
        if n not in CONTROLLERS and parse_spec(n) is None:
            raise ParameterError("controllers", n, f"unknown; choose from {', '.join(CONTROLLERS)}"
                                 " or exported:DIR (an omnimpc export, compiled here)")
        if n in EXTRA_OF and not has_extra(EXTRA_OF[n]):  # asked for by name: not skipped
            raise MissingExtraError(n, EXTRA_OF[n])
    plant = plant_spec(args)  # options checked before anything is written
    out = output_dir(args.out, run=f"compare {args.experiment}, plant {args.plant}",
                     force=args.force)
    viz = viz_session(args, "compare", params=params)
    try:
        with viz.defaults():
            metrics, report = compare.run(out, names, args.experiment, params, args.waypoints,
                                          plant=plant)
    finally:
        viz.close()
    write_metrics(out / "metrics.json", metrics)
    write_text(out / "report.md", report)
    print(report)
    return EXIT_OK


def add_parsers(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's figures in simulation")
    p.add_argument("figure", choices=[*FIGURES, "all"])
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--force", action="store_true",
                   help="write into a directory that holds another run's results")
    add_params(p)
    add_plant(p)
    add_viz_options(p, mcap_file=False, live=False)
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("compare", help="compare controllers on one experiment")
    p.add_argument("--controllers", default="MPC-COMP,MPC-LMI,PID",
                   help="comma-separated names of omnimpc.controllers (MPC-COMP, MPC-COMP-REF, "
                        "MPC-COMP-W, MPC-COMP-OF, MPC-NOCOMP, MPC-LMI, PID), or exported:DIR / "
                        "exported-float:DIR: the C that omnimpc export wrote into DIR, compiled "
                        "and run in the loop (software in the loop)")
    p.add_argument("--experiment", default="square", choices=EXPERIMENTS)
    p.add_argument("--waypoints", metavar="FILE.csv", help="t,x,y,theta rows (waypoints)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--force", action="store_true",
                   help="write into a directory that holds another run's results")
    add_params(p)
    add_plant(p)
    add_viz_options(p, mcap_file=False)
    p.set_defaults(func=_cmd_compare)
