"""``omnimpc export``: a controller of omnimpc.controllers as a C99 header + source."""

from __future__ import annotations

import hashlib

from ._common import EXIT_OK, add_params, add_tuning, info, nonneg_float, output_dir, positive_int


def _cmd_export(args) -> int:
    from ..design import DEFAULT_ENCODER_CPR, SIGN
    from ..export import check_prefix, design_for, export_controller
    from ..params import dump_params, load_params

    check_prefix(args.prefix)
    params = load_params(args.params)
    tuning = {"Q": args.q, "R": args.r, "H_p": args.hp, "H_u": args.hu, "u_max": args.umax,
              "bound": args.bound, "solver": args.solver}
    sensor = {"noise_std": args.noise}
    if args.cpr is not None:
        sensor["encoder_cpr"] = args.cpr
    d = design_for(args.controller, params, tuning, compensation=not args.no_compensation,
                   sensor=sensor)
    digest = hashlib.sha256(dump_params(params).encode()).hexdigest()[:16]
    summary = (f"controller {args.controller}: H_p = {d.hp}, H_u = {d.hu}, Q = {args.q} I, "
               f"R = {args.r} I, u_max = {d.u_max} V,\n"
               f"bound {args.bound}, solver {args.solver}, T_s = {params.T_s} s"
               + (f"; robust sign for {args.cpr or DEFAULT_ENCODER_CPR} counts/rev, noise "
                  f"{args.noise} rad/s"
                  if d.sign_mode == SIGN["robust"] else "")
               + (", offset-free (observer)" if d.config_extra.get("observer") else "")
               + f";\nrobot parameters sha256 {digest}... (omnimpc params)")
    out = output_dir(args.out)
    files = export_controller(out, d, args.controller, args.prefix, summary,
                              params=params)
    info(f"wrote {files.header} ({files.header_bytes} bytes), {files.source} "
         f"({files.source_bytes} bytes)")
    return EXIT_OK


def add_parsers(sub) -> None:
    p = sub.add_parser("export", help="a controller as self-contained C99 (header + source)")
    add_params(p)
    p.add_argument("--controller", default="MPC-COMP",
                   help="a controller that runs in the C core: MPC-COMP (default), "
                        "MPC-COMP-REF, MPC-COMP-W, MPC-COMP-OF, MPC-NOCOMP")
    add_tuning(p)
    p.add_argument("--cpr", type=positive_int, default=None, metavar="COUNTS",
                   help="the robot's encoder counts per wheel revolution, for the robust sign "
                        "of MPC-COMP-W/-OF (default omnimpc.design.DEFAULT_ENCODER_CPR, 1216)")
    p.add_argument("--noise", type=nonneg_float, default=0.0, metavar="RAD_S",
                   help="std of the measured wheel speeds [rad/s], for the robust sign "
                        "(default 0)")
    p.add_argument("--prefix", default="omnimpc_robot",
                   help="C name prefix and file name (default omnimpc_robot)")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for PREFIX.h, PREFIX.c")
    p.set_defaults(func=_cmd_export)
