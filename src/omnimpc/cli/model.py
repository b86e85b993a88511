"""``omnimpc params``, ``model`` and ``solve``: the robot and the controller step by hand."""

from __future__ import annotations

import json
import sys

from ..errors import InputError
from ..params import dump_params, load_params
from ._common import EXIT_FAILED, EXIT_OK, add_params, add_tuning, dumps, error, shorten

__all__ = ["add_parsers"]


def _cmd_params(args) -> int:
    sys.stdout.write(dump_params(load_params(args.params)))
    return EXIT_OK


def _cmd_model(args) -> int:
    from ..discretize import discretize
    from ..model import continuous_model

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
        print(dumps(out))
    else:
        for key, value in out.items():
            print(f"{key} = {value}")
    return EXIT_OK


def controller_from_args(args, params, ubar: str = "zero"):
    """MPC-COMP for the robot in ``params`` with the CLI's tuning flags."""
    from ..discretize import discretize
    from ..model import continuous_model
    from ..mpc import MPCComp, MPCTuning

    tuning = MPCTuning(Q=args.q, R=args.r, H_p=args.hp, H_u=args.hu, u_max=args.umax,
                       bound=args.bound, solver=args.solver, ubar=ubar)
    return MPCComp(discretize(continuous_model(params)), tuning, u_max=params.u_max,
                   compensation=not args.no_compensation)


MAX_LINE = 1 << 20  # bytes of one request; H_p = 64 needs about 5 kB


def _requests(fh):
    """(line number, bytes or None, error or None) per line of the binary stream ``fh``;
    a line longer than MAX_LINE is skipped in bounded pieces (memory stays bounded)."""
    lineno = 0
    while True:
        chunk = fh.readline(MAX_LINE + 1)
        if not chunk:
            return
        lineno += 1
        if len(chunk) > MAX_LINE and not chunk.endswith(b"\n"):
            while True:
                rest = fh.readline(MAX_LINE)
                if not rest or rest.endswith(b"\n"):
                    break
            yield lineno, None, f"line longer than {MAX_LINE} bytes"
            continue
        yield lineno, chunk, None


def _solve_line(ctrl, raw: bytes):
    """Parse one JSONL request; returns (x, ref, ubar) or raises InputError."""
    import numpy as np

    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8: byte 0x{raw[exc.start]:02x} at column {exc.start + 1}"
                         ) from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not JSON: {exc.msg} at column {exc.colno}") from None
    except ValueError as exc:  # e.g. an integer literal of more than 4300 digits
        raise InputError(f"not JSON: {shorten(str(exc))}") from None
    except RecursionError:
        raise InputError("not JSON: nested too deeply") from None
    if not isinstance(obj, dict):
        raise InputError("expected a JSON object with keys x and ref")
    unknown = set(obj) - {"x", "ref", "ubar"}
    if unknown:
        raise InputError(f"unknown key(s) {shorten(sorted(unknown))}; allowed: x, ref, ubar")

    def array(key, shape):
        if key not in obj:
            raise InputError(f"missing key {key!r}")
        try:
            a = np.array(obj[key], dtype=float)
        except (TypeError, ValueError, OverflowError, RecursionError) as exc:
            raise InputError(f"{key} = {shorten(repr(obj[key]))}: not numbers "
                             f"({shorten(str(exc), 60)})") from None
        if a.shape != shape:
            raise InputError(f"{key}: shape {list(a.shape)}, expected {list(shape)}")
        return a

    x = array("x", (3,))
    ref = array("ref", (ctrl.H_p, 3))
    ubar = array("ubar", (ctrl.H_u, 3)) if "ubar" in obj else np.zeros((ctrl.H_u, 3))
    return x, ref, ubar


def _cmd_solve(args) -> int:
    from ..contracts import Status

    params = load_params(args.params)
    # ubar "given" with zeros is ubar = 0; lines may carry their own ubar
    ctrl = controller_from_args(args, params, ubar="given")
    source = sys.stdin.buffer if args.input == "-" else open(args.input, "rb")  # noqa: SIM115
    failures = 0
    with source:
        for lineno, raw, problem in _requests(source):
            if raw is not None and not raw.strip():
                continue
            try:
                if problem is not None:
                    raise InputError(problem)
                x, ref, ubar = _solve_line(ctrl, raw)
            except InputError as exc:
                failures += 1
                error(f"{args.input}:{lineno}: {exc}")
                print(dumps({"line": lineno, "error": str(exc)}), flush=True)
                continue
            if not args.sequence:  # each line on its own: no plan carried from the last
                ctrl.reset()
            r = ctrl.step(x, ref, ubar)
            out = {
                "u": list(r.u),
                "u_c": list(r.u_c),
                "u_f": list(r.u_f),
                "status": Status(r.status).name.lower(),
                "iterations": r.iterations,
                "fallback": r.fallback,
            }
            print(dumps(out), flush=True)
    return EXIT_FAILED if failures else EXIT_OK


def add_parsers(sub) -> None:
    p = sub.add_parser("params", help="print the robot parameters as TOML (Table I by default)")
    add_params(p, "parameter file to load")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("model", help="print A, B, K and the ZOH A_d, B_d, K_d")
    add_params(p)
    p.add_argument("--ts", type=float, default=None, metavar="SECONDS",
                   help="sample time [s] (default: T_s of the parameters)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("solve", help="MPC-COMP steps for JSON lines {x, ref[, ubar]}")
    p.add_argument("--input", required=True, metavar="FILE.jsonl", help="requests ('-': stdin)")
    p.add_argument("--sequence", action="store_true",
                   help="the lines are consecutive steps of one closed loop: a failed solve "
                        "falls back on the previous line's plan (default: each line alone)")
    add_params(p)
    add_tuning(p)
    p.set_defaults(func=_cmd_solve)
