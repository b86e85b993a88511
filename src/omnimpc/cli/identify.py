"""``omnimpc identify plan|simulate|fit``: friction and inertia from experiments.

* ``plan``: the excitation sequence as CSV (omnimpc.identify.plan);
* ``simulate``: play a plan on the simulated robot, write a runner-format
  log (to try the workflow without a robot);
* ``fit``: identify B, C per axis, M and I_n from a log; write a complete
  parameter TOML, a report (stdout), plots and JSON on request.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from ..errors import InputError
from ..params import dump_params, load_params
from ._common import (
    EXIT_OK,
    add_params,
    add_plant,
    dumps,
    info,
    output_dir,
    output_file,
    plant_spec,
    warn,
    write_text,
)
from .logs import add_viz_options, viz_session

__all__ = ["add_parsers"]


def _axes(text: str) -> tuple[str, ...]:
    from ..identify import AXES

    axes = tuple(a.strip() for a in text.split(",") if a.strip())
    bad = [a for a in axes if a not in AXES]
    if bad or not axes:
        raise InputError(f"--axes {text!r}: a comma-separated subset of {','.join(AXES)}")
    return axes


def _cmd_probe(args) -> int:
    from ..identify import write_plan
    from ..identify.probe import design_probe

    params = load_params(args.params)
    plan = design_probe(params, ramp_s=args.ramp, ramp_top=args.ramp_top)
    write_text(args.out, write_plan(plan))
    info(f"wrote {args.out} ({plan.t.size} rows, {plan.duration:.1f} s): break-away ramps per "
         "axis and per wheel, a step per axis; play it (omnimpc run --plan, or identify "
         "simulate), then omnimpc identify plan --probe LOG.csv")
    return EXIT_OK


def _cmd_plan(args) -> int:
    from ..identify import design_plan, write_plan

    params = load_params(args.params)
    output_file(args.out)
    probe = None
    if args.probe:
        from ..identify.probe import analyze_probe

        probe = analyze_probe(args.probe, params)
        print(probe.summary(), file=sys.stderr)
    plan = design_plan(params, levels=args.levels, spacing=args.spacing, margin=args.margin,
                       top=args.top, hold=args.hold, rest=args.rest, axes=_axes(args.axes),
                       probe=probe)
    text = write_plan(plan)
    if args.out is None:
        sys.stdout.write(text)
    else:
        write_text(args.out, text)
    print(plan.summary(), file=sys.stderr)
    if args.out is not None:
        info(f"wrote {args.out} ({plan.t.size} rows)")
    return EXIT_OK


def _cmd_simulate(args) -> int:
    from ..identify import read_plan, simulate_plan
    from ..plant import PlantConfig

    params = load_params(args.params)
    output_file(args.out)
    plan = read_plan(args.plan)
    if args.plant == "model":  # the identification defaults of the model plant
        if args.cpr is None:
            args.cpr = 512 * 4 * 19
        if args.noise is None:
            args.noise = 0.02
    args.plant_seed, args.plant_delay = args.seed, args.input_delay
    spec = plant_spec(args, model_config=PlantConfig(electrical=True))
    simulate_plan(plan, spec.make(params),
                  viz_session(args, "identify simulate", params=params).target(args.out))
    info(f"wrote {args.out} ({plan.t.size} rows, {plan.duration:.1f} s simulated on "
         f"{spec.describe()})")
    return EXIT_OK


def _cmd_fit(args) -> int:
    from ..identify import identify, plot_fit, report_dict, report_text

    params = load_params(args.params)
    # every output is checked before the fit: nothing is written unless all can be
    output_file(args.out)
    output_dir(args.plot, "--plot")
    output_file(args.json, "--json")
    from ..identify.result import IdentificationError

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = identify(args.log, params, axes=_axes(args.axes),
                           input_delay=args.input_delay, sampling=args.sampling,
                           level=args.level, inertia=not args.no_inertia,
                           friction=args.friction)
        except IdentificationError as exc:
            # the message says what failed and the fix; the evidence goes where asked
            if args.json:
                write_text(Path(args.json), dumps({"error": str(exc), **exc.details},
                                                  indent=1))
            if args.plot:
                from ..identify.report import plot_rejected

                plot_rejected(exc.details, args.plot)
            raise
    for w in caught:
        if not any(str(w.message) == r for r in res.warnings):
            warn(str(w.message))
    report = report_text(res)
    toml = dump_params(res.params)
    if args.out is None:
        sys.stdout.write(toml)
        sys.stderr.write(report)
    else:
        write_text(args.out, toml)
        sys.stdout.write(report)
        info(f"wrote {args.out}")
    if args.plot:
        files = plot_fit(res, args.plot)
        info(f"wrote {len(files)} plot(s) to {args.plot}/")
    if args.json:
        write_text(Path(args.json), dumps(report_dict(res), indent=1))
    return EXIT_OK


def add_parsers(sub) -> None:
    p = sub.add_parser("identify", help="identify friction and inertia from experiments "
                       "(plan, simulate, fit)")
    isub = p.add_subparsers(dest="identify_command", required=True)

    q = isub.add_parser("probe", help="write the break-away probe (a plan: slow ramps per axis "
                        "and per wheel, a step per axis)")
    add_params(q, "best knowledge of the robot (default Table I)")
    q.add_argument("--out", required=True, metavar="probe.csv")
    q.add_argument("--ramp", type=float, default=6.0, metavar="SECONDS",
                   help="length of each ramp (6 s)")
    q.add_argument("--ramp-top", type=float, default=0.6, metavar="FRACTION",
                   help="ramps end at this fraction of saturation (0.6)")
    q.set_defaults(func=_cmd_probe)

    q = isub.add_parser("plan", help="write the excitation sequence (CSV t_s,u1,u2,u3,segment,"
                        "axis, one row per control period)")
    add_params(q, "best guess of the robot (Table I)")
    q.add_argument("--out", metavar="plan.csv", help="output file (default: stdout)")
    q.add_argument("--levels", type=int, default=6, help="levels U per sign and axis (6)")
    q.add_argument("--spacing", choices=["geometric", "linear"], default="geometric")
    q.add_argument("--margin", type=float, default=1.3,
                   help="lowest U as a multiple of the break-away voltage (1.3)")
    q.add_argument("--top", type=float, default=0.9,
                   help="highest U as a fraction of the saturation level (0.9)")
    q.add_argument("--hold", type=float, default=None, metavar="SECONDS",
                   help="hold every level this long (default: 15 time constants, >= 1.5 s; "
                   "4x for w)")
    q.add_argument("--rest", type=float, default=1.0, metavar="SECONDS",
                   help="rest at the start (1 s)")
    q.add_argument("--axes", default="v,vn,w", help="axes to excite (v,vn,w)")
    q.add_argument("--probe", metavar="PROBE-LOG.csv",
                   help="log of the break-away probe (omnimpc identify probe): levels from the "
                        "measured break-away, holds from the measured rise, and each wheel "
                        "alone")
    q.set_defaults(func=_cmd_plan)

    q = isub.add_parser("simulate", help="play a plan on the simulated robot, write a log")
    q.add_argument("plan", metavar="PLAN.csv")
    q.add_argument("--out", required=True, metavar="LOG.csv|.mcap")
    add_params(q, "the simulated robot's true parameters")
    # --cpr, --noise: model plant 38912 counts/rev and 0.02 rad/s, MuJoCo 1216 and 0
    add_plant(q, seed_delay=False, noise_help="default: model plant 0.02, MuJoCo 0")
    q.add_argument("--input-delay", type=int, default=0, choices=[0, 1])
    q.add_argument("--seed", type=int, default=0)
    add_viz_options(q, live=False)
    q.set_defaults(func=_cmd_simulate)

    q = isub.add_parser("fit", help="identify B, C, M, I_n from a log; write parameter TOML")
    q.add_argument("log", metavar="LOG.csv", help="runner/supervisor log of the plan")
    add_params(q, "known motor and geometry, prior friction and inertia (Table I)")
    q.add_argument("--out", metavar="robot.toml",
                   help="identified parameters (default: TOML on stdout, report on stderr)")
    q.add_argument("--plot", metavar="DIR", help="write the fit plots (PNG) here")
    q.add_argument("--json", metavar="FILE.json", help="write the report as JSON")
    q.add_argument("--axes", default="v,vn,w", help="axes to identify (others kept)")
    q.add_argument("--input-delay", type=int, default=None, metavar="SAMPLES",
                   help="samples between a logged voltage and its effect (default: read from "
                   "the steps from rest in the log, else chosen among 0, 1, 2 by the "
                   "transient fit)")
    q.add_argument("--sampling", choices=["average", "instant"], default="average",
                   help="velocity samples: encoder counts over the sample (average, default) "
                   "or speeds at the instant")
    q.add_argument("--level", type=float, default=0.95, help="confidence level (0.95)")
    q.add_argument("--no-inertia", action="store_true", help="keep M and I_n as given")
    q.add_argument("--friction", choices=["auto", "axis", "wheel"], default="auto",
                   help="friction model written: per body axis (the paper), at the wheels, or "
                        "whichever explains the steady states better (auto, default)")
    q.set_defaults(func=_cmd_fit)
