"""What every ``omnimpc`` verb shares: exit codes, option helpers, messages, safe writes.

Exit status, the same for every verb (README "Exit status"):

    0    ok
    1    bad input (a file, a line, a value) or a run that did not complete
    2    usage (argparse: an unknown option, a missing argument)
    3    the robot link failed (no answer, lost, device error)
    130  interrupted (SIGINT; 143 for SIGTERM), after a clean stop
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from pathlib import Path

from ..atomic import atomic_path
from ..errors import InputError

__all__ = [
    "EXIT_OK", "EXIT_FAILED", "EXIT_USAGE", "EXIT_LINK", "EXIT_INTERRUPTED",
    "error", "warn", "info", "StopFlag", "add_params", "add_tuning",
    "positive_float", "nonneg_float", "positive_int", "write_text", "write_json",
    "json_safe", "dumps", "shorten", "output_dir", "output_file",
]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_LINK = 3
EXIT_INTERRUPTED = 130

_MAX_SHOWN = 120  # characters of a value echoed back in a message


def shorten(text: str, limit: int = _MAX_SHOWN) -> str:
    """``text`` cut to ``limit`` characters, saying how long it was."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def error(msg: str) -> None:
    """The one line a user error gets on stderr."""
    print(f"omnimpc: error: {msg}", file=sys.stderr, flush=True)


def warn(msg: str) -> None:
    print(f"omnimpc: warning: {msg}", file=sys.stderr, flush=True)


def info(msg: str) -> None:
    print(f"omnimpc: {msg}", file=sys.stderr, flush=True)


class StopFlag:
    """Set by SIGINT/SIGTERM; loops poll it and stop cleanly (motors off first)."""

    def __init__(self) -> None:
        self.signum = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._set)

    def _set(self, signum, frame) -> None:
        self.signum = signum

    def __call__(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum) if self.signum is not None else EXIT_OK


# ---- option types: argparse turns their ValueError into a usage error naming the option
def _number(kind, test, rule):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{shorten(text)!r}: not a number") from None
        if not test(value):
            raise argparse.ArgumentTypeError(f"{shorten(text)}: {rule}")
        return value
    parse.__name__ = kind.__name__
    return parse


def _finite(v: float) -> bool:
    return v == v and v not in (float("inf"), float("-inf"))


positive_float = _number(float, lambda v: _finite(v) and v > 0, "must be > 0")
nonneg_float = _number(float, lambda v: _finite(v) and v >= 0, "must be >= 0")
positive_int = _number(int, lambda v: v >= 1, "must be an integer >= 1")


def add_params(p, help_: str = "robot parameters (default: Table I)") -> None:
    p.add_argument("--params", metavar="FILE.toml", help=help_)


def _volts3(text: str):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{shorten(text)!r}: not a number") from None
    if len(vals) not in (1, 3) or not all(_finite(v) and v >= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"{shorten(text)}: one or three values >= 0")
    return vals[0] if len(vals) == 1 else tuple(vals)


def add_plant(p, *, cpr_default=None, noise_default=None, seed_delay: bool = True,
              noise_help: str = "default 0") -> None:
    """--plant {model,mujoco} and the MuJoCo robot's options (omnimpc.mujoco_robot);
    ``noise_help`` states the default of --noise where the command picks one per plant."""
    g = p.add_argument_group("plant", "the simulated robot (docs/model.md sec. 10, "
                             "omnimpc.mujoco_robot)")
    g.add_argument("--plant", choices=["model", "mujoco"], default="model",
                   help="omnimpc's plant of eq. (13) with stick-slip (default) or the MuJoCo "
                        "robot (friction at the wheels, rollers; needs omnimpc[mujoco])")
    g.add_argument("--breakaway", type=_volts3, default=None, metavar="V[,V,V]",
                   help="MuJoCo: wheel break-away friction as a stall voltage per wheel "
                        "(default 1.5 V)")
    g.add_argument("--wheel-viscous", type=_volts3, default=None, metavar="NMS[,NMS,NMS]",
                   help="MuJoCo: wheel viscous friction [N m s/rad] (default 1e-3)")
    g.add_argument("--floor-friction", type=positive_float, default=None, metavar="MU",
                   help="MuJoCo: roller-floor friction coefficient (default 1.0)")
    g.add_argument("--rotor-inertia", type=nonneg_float, default=None, metavar="KG_M2",
                   help="MuJoCo: motor rotor inertia, reflected l^2 J at the wheel "
                        "(default 4.0e-7, Maxon A-max 22)")
    g.add_argument("--rollers", type=int, default=None, metavar="N",
                   help="MuJoCo: rollers per wheel, 6..64 (default 20)")
    g.add_argument("--roller-damping", type=nonneg_float, default=None, metavar="NMS",
                   help="MuJoCo: roller bearing friction [N m s/rad] (default 1e-7)")
    g.add_argument("--roller-mass", type=positive_float, default=None, metavar="FRACTION",
                   help="MuJoCo: mass of one wheel's rollers as a fraction of M (0.015)")
    g.add_argument("--cpr", type=int, default=cpr_default, metavar="COUNTS",
                   help="encoder counts per wheel revolution, 0: exact speeds (model: "
                        "38912, MuJoCo: 1216)")
    g.add_argument("--noise", type=nonneg_float, default=noise_default, metavar="RAD_S",
                   help=f"std of the wheel-speed noise [rad/s] ({noise_help})")
    if seed_delay:
        g.add_argument("--plant-seed", type=int, default=0, metavar="N",
                       help="seed of the plant's noise (default 0)")
        g.add_argument("--plant-delay", type=int, default=0, choices=[0, 1],
                       help="input delay of the plant [samples] (default 0)")


# --option (argparse dest) -> MuJoCoConfig field
_MUJOCO_OPTIONS = (("floor_friction", "floor_friction"), ("rotor_inertia", "rotor_inertia"),
                   ("rollers", "rollers_per_wheel"), ("roller_damping", "roller_damping"),
                   ("roller_mass", "rollers_mass_fraction"))


def plant_spec(args, *, model_config=None, extra=None):
    """The PlantSpec of the --plant options (omnimpc.experiments.setup)."""
    from dataclasses import replace

    from ..experiments.setup import ROBOT, PlantSpec

    cpr = getattr(args, "cpr", None)
    noise = getattr(args, "noise", None)
    if args.plant == "mujoco":
        from ..errors import require_extra
        from ..mujoco_robot import MuJoCoConfig

        require_extra("mujoco", "the MuJoCo robot (--plant mujoco)")  # before any work

        kw = {"seed": args.plant_seed, "input_delay": args.plant_delay}
        kw.update(extra or {})
        if args.breakaway is not None:
            kw["wheel_breakaway_V"] = args.breakaway
        if args.wheel_viscous is not None:
            kw["wheel_viscous"] = args.wheel_viscous
        for opt, field in _MUJOCO_OPTIONS:
            if getattr(args, opt, None) is not None:
                kw[field] = getattr(args, opt)
        if cpr is not None:
            kw["encoder_cpr"] = cpr if cpr > 0 else None
        if noise is not None:
            kw["noise_std"] = noise
        return PlantSpec("mujoco", mujoco_config=MuJoCoConfig(**kw))
    for name in ("breakaway", "wheel_viscous", *(o for o, _ in _MUJOCO_OPTIONS)):
        if getattr(args, name, None) is not None:
            from ..errors import InputError

            raise InputError(f"--{name.replace('_', '-')} applies to --plant mujoco only")
    cfg = model_config or ROBOT
    changes = {}
    if cpr is not None:
        changes["encoder_cpr"] = cpr if cpr > 0 else None
    if noise is not None:
        changes["noise_std"] = noise
    if args.plant_seed:
        changes["seed"] = args.plant_seed
    if args.plant_delay:
        changes["input_delay"] = args.plant_delay
    changes.update(extra or {})
    return PlantSpec("model", model_config=replace(cfg, **changes) if changes else cfg)


def add_tuning(p) -> None:
    """MPC-COMP's tuning flags (omnimpc.mpc.MPCTuning; defaults: the paper's)."""
    p.add_argument("--hp", type=int, default=3, help="prediction horizon H_p (default 3)")
    p.add_argument("--hu", type=int, default=3, help="control horizon H_u (default 3)")
    p.add_argument("--q", type=float, default=100.0, help="state weight, Q = q I (default 100)")
    p.add_argument("--r", type=float, default=0.01, help="input weight, R = r I (default 0.01)")
    p.add_argument("--umax", type=float, default=None, help="voltage bound [V] (default u_max)")
    p.add_argument("--bound", choices=["first", "horizon"], default="first",
                   help="bound u(k) only (paper) or every move of the horizon")
    p.add_argument("--solver", choices=["ipm", "active_set"], default="ipm")
    p.add_argument("--no-compensation", action="store_true", help="u_f = 0 (MPC-NOCOMP)")


# ---- outputs: checked before the work starts, written whole or not at all
def _probe_dir(d: Path, what: str, target: Path | None = None) -> None:
    what = f"{what} {target if target is not None else d}"
    where = f" (into {d})" if target is not None else ""
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".omnimpc-probe-")
        os.close(fd)
        os.unlink(tmp)
    except FileExistsError:
        raise InputError(f"{what}: {d} exists and is not a directory") from None
    except NotADirectoryError:
        raise InputError(f"{what}: a part of the path is a file, not a directory") from None
    except OSError as exc:
        raise InputError(f"{what}: cannot write there{where}: {exc.strerror}") from None


RUN_MARKER = ".omnimpc-run.json"  # which run wrote a results directory


def output_dir(path, what: str = "--out", run: str | None = None,
               force: bool = False) -> Path | None:
    """``path`` as a directory the command can write into (created), or InputError now.

    ``run`` names what writes there (e.g. ``"compare square, plant mujoco"``): a directory
    that holds another run's results (its marker names another run) is refused unless
    ``force``, so one verb never silently replaces another's report beside stale CSVs.
    """
    if path is None:
        return None
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(f"{what} {d}: exists and is not a directory")
    _probe_dir(d, what)
    if run is not None:
        marker = d / RUN_MARKER
        try:
            before = json.loads(marker.read_text(encoding="utf-8")).get("run")
        except (OSError, ValueError, AttributeError):
            before = None
        if before is not None and before != run and not force:
            raise InputError(f"{what} {d}: holds the results of another run ({before}); "
                             "choose another directory, or --force to write over them")
        write_text(marker, json.dumps({"run": run}) + "\n")
    return d


def output_file(path, what: str = "--out") -> Path | None:
    """``path`` as a file the command can write (its directory created), or InputError now."""
    if path is None or str(path) == "-":
        return None if path is None else Path("-")
    f = Path(path)
    if f.is_dir():
        raise InputError(f"{what} {f}: is a directory, not a file")
    _probe_dir(f.parent, what, f)
    return f



def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary file in the same directory, then
    rename), so a failure never leaves a half-written or misleading file."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)


def json_safe(obj):
    """``obj`` with every NaN or infinite float replaced by None (JSON has neither)."""
    if isinstance(obj, float):
        return obj if _finite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def dumps(obj, **kw) -> str:
    """Strict JSON of ``obj`` (non-finite numbers as null)."""
    return json.dumps(json_safe(obj), allow_nan=False, default=str, **kw)


def write_json(path, obj) -> None:
    """``obj`` as indented JSON, atomically (non-finite numbers as null)."""
    if path:
        write_text(path, dumps(obj, indent=2) + "\n")
