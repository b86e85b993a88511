"""``omnimpc robot-sim``, ``run``, ``link-test`` and ``keygen``: the robot link (docs/protocol.md).

Exit status as every verb (omnimpc.cli._common): 1 also when a run finished
without completing (a goal not reached in time, replies lost in link-test).
"""

from __future__ import annotations

import sys

from ..errors import InputError, ParameterError
from ._common import (
    EXIT_FAILED,
    EXIT_LINK,
    EXIT_OK,
    EXIT_USAGE,
    StopFlag,
    add_params,
    add_plant,
    dumps,
    error,
    nonneg_float,
    output_file,
    plant_spec,
    positive_float,
    positive_int,
    warn,
    write_json,
)
from .logs import add_viz_options, viz_session

#: ``omnimpc run``'s controller: MPC-COMP-OF (per-wheel compensation, the robust sign and
#: offset-free action) is the variant that works best on the MuJoCo robot (friction at
#: the wheels, quantised encoders): it removes the friction and model mismatch the
#: identification left in steady state (docs/mpc.md sec. 12).
DEFAULT_CONTROLLER = "MPC-COMP-OF"
#: ``run --onboard``'s name of the controller: the robot's exported one, which the link
#: does not name (the Makefile's onboard images export MPC-COMP)
ONBOARD_NAME = "onboard"

__all__ = ["add_parsers"]

TRAJECTORIES = ("square", "circle", "figure8", "waypoints")


class _NoKey(Exception):
    """Neither --key nor --insecure: no silent unauthenticated link (usage error)."""


def _key(args, command: str) -> bytes | None:
    """The key of ``--key FILE``; with ``--insecure`` None, after saying once that the link
    is unauthenticated; with neither, :class:`_NoKey` (docs/protocol.md section 9)."""
    if args.key is not None and args.insecure:
        raise _NoKey(f"{command}: --key and --insecure exclude each other")
    if args.key is None:
        if not args.insecure:
            raise _NoKey(f"{command}: no --key FILE: the link would be unauthenticated, anyone "
                         "on the radio channel could command the robot (docs/protocol.md "
                         "section 9); give the link key (omnimpc keygen), or --insecure to "
                         "run without one")
        print(f"omnimpc {command}: --insecure: the link is unauthenticated, anyone on the radio "
              "channel can command the robot (docs/protocol.md section 9)", file=sys.stderr)
        return None
    from ..link.keys import load_key

    return load_key(args.key)


def _no_silent_insecure(func):
    """Run a link verb; a missing --key/--insecure is a usage error (exit 2)."""

    def run(args) -> int:
        try:
            return func(args)
        except _NoKey as exc:
            error(str(exc))
            return EXIT_USAGE

    run.__name__, run.__doc__ = func.__name__, func.__doc__
    return run


# ---- robot-sim ---------------------------------------------------------
def _cmd_robot_sim(args) -> int:
    from ..link.emulator import RobotEmulator
    from ..link.faults import FaultConfig
    from ..link.transport import open_transport
    from ..params import load_params

    params = load_params(args.params)
    for path, what in ((args.log, "--log"), (args.fault_log, "--fault-log"),
                       (args.summary, "--summary")):
        output_file(path, what)
    faults = FaultConfig(drop=args.drop, corrupt=args.corrupt, delay=args.delay,
                         delay_jitter=args.delay_jitter, drop_rx=args.drop_rx, seed=args.seed)
    spec = plant_spec(args)  # a missing extra is the one line, before anything is said
    key = _key(args, "robot-sim")
    viz = viz_session(args, "robot-sim", params=params)
    transport = open_transport(args.port, args.baud)  # a LinkError: exit 3 (omnimpc.cli)
    stop = StopFlag()
    emu = RobotEmulator(transport, params, spec.model_config, watchdog=args.watchdog,
                        apply=args.apply, faults=faults, log_path=viz.target(args.log),
                        fault_log_path=args.fault_log, key=key,
                        plant=spec.make(params) if spec.kind == "mujoco" else None)
    if args.port == "pty":
        print(transport.port, flush=True)  # the one line on stdout: where to connect
    print(f"omnimpc robot-sim: on {transport.port}, period {emu.period_ms} ms, watchdog "
          f"{emu.watchdog * 1e3:.0f} ms, commands applied at {args.apply}"
          + (f", faults {faults}" if faults.active else ""), file=sys.stderr, flush=True)
    try:
        summary = emu.run(duration=args.duration, should_stop=stop)
    finally:
        transport.close()
        viz.close()
    print(f"omnimpc robot-sim: stopped; {dumps(summary)}", file=sys.stderr, flush=True)
    write_json(args.summary, summary)
    return stop.exit_code


# ---- run ---------------------------------------------------------------
def _guidance(args, params):
    from ..guidance import (
        TABLE_II,
        CirclePath,
        FigureEightPath,
        GoalGuidance,
        PathGuidance,
        WaypointPath,
    )

    if args.trajectory == "square":
        return GoalGuidance(TABLE_II), 40.0
    if args.trajectory == "waypoints":
        if not args.waypoints:
            raise InputError("--trajectory waypoints needs --waypoints FILE.csv (t,x,y,theta)")
        path = WaypointPath.from_csv(args.waypoints)
    else:
        path = CirclePath() if args.trajectory == "circle" else FigureEightPath()
    return PathGuidance(path, params.T_s), path.duration


class _LiveLine:
    """Per-period statistics on stderr: one updating line on a terminal, else one line a second."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.shown = False

    def __call__(self, st: dict) -> None:
        if self.quiet or not (self.tty or st["k"] % 20 == 0):
            return
        goal = f" goal {st['goal']}/{st['goals']}" if st.get("goals") else ""
        period = st["period"] * 1e3 if st["period"] == st["period"] else 0.0
        line = (f"t {st['t']:6.2f} s  period {period:5.1f} ms  jitter {st['jitter'] * 1e3:+5.2f} ms"
                f"  compute {st['compute'] * 1e3:5.2f} ms  miss {st['deadline_misses']}"
                f"  timeout {st['timeouts']}  lost {st['lost']}  crc {st['crc']}"
                f"  framing {st['framing']}  robot-stale {st['robot_stale']}{goal}")
        if self.tty:
            sys.stderr.write("\r" + line + "  ")
            self.shown = True
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def end(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


def _cpr(cpr, pong) -> int:
    """The encoder resolution of the robust sign: the robot's (its PONG's counts_per_rev)
    unless ``--cpr`` says otherwise, with a warning when the two disagree."""
    if cpr is None:
        return pong.counts_per_rev
    if cpr != pong.counts_per_rev:
        warn(f"--cpr {cpr} but the robot reports {pong.counts_per_rev} counts/rev: the robust "
             f"sign uses --cpr {cpr} (odometry the robot's); leave --cpr out to use the "
             "robot's")
    return cpr


def _for_robot(controller, args, params, pong, chosen: dict):
    """``controller`` (``run --controller``), rebuilt for the robot's encoder when the
    resolution it was built for (``--cpr`` or the default) is not the one to use; the one
    used goes to ``chosen["sign_cpr"]`` (the summary's)."""
    from ..controllers import make_controller
    from ..design import DEFAULT_ENCODER_CPR

    cpr = chosen["sign_cpr"] = _cpr(args.cpr, pong)
    if cpr == (args.cpr or DEFAULT_ENCODER_CPR):
        return controller
    return make_controller(args.controller, params, encoder_cpr=cpr)


def _cmd_run(args) -> int:
    from ..controllers import make_controller
    from ..link import codec
    from ..link.session import LinkSession
    from ..link.supervisor import Supervisor
    from ..link.transport import SerialTransport
    from ..params import load_params

    params = load_params(args.params)
    settle = args.settle
    if args.controller is None:  # onboard: the robot's own, which it does not name
        args.controller = ONBOARD_NAME if args.onboard else DEFAULT_CONTROLLER
    if args.onboard and args.plan:
        raise ParameterError("--onboard", "--plan", "a plan plays voltages: run it without "
                             "--onboard")
    if args.plan:  # identification: play the plan's voltages, log what the robot does
        from ..identify.plan import PlanGuidance, PlanPlayer, read_plan

        plan = read_plan(args.plan)
        controller = PlanPlayer(plan)
        # done when every row was played (periods a loaded PC skips do not cut the plan
        # short), then two periods of zeros; the duration is only a bound
        guidance, settle = PlanGuidance(controller), 2 * params.T_s
        default_duration = 2 * float(plan.t[-1]) + 10.0
    elif args.onboard:  # the robot runs the controller; the name is only the log's
        from ..link.supervisor import OnboardReference

        controller = OnboardReference(args.controller)
        guidance, default_duration = _guidance(args, params)
    else:
        # built now to refuse a bad name or parameters before connecting; again for the
        # robot's encoder once its PONG is in, if that is not the one assumed here
        controller = make_controller(args.controller, params, encoder_cpr=args.cpr)
        guidance, default_duration = _guidance(args, params)
    output_file(args.log, "--log")
    output_file(args.summary, "--summary")
    viz = viz_session(args, "run", params=params, guidance=guidance)
    key = _key(args, "run")
    chosen = {}  # what was taken from the robot (_for_robot)
    transport = SerialTransport(args.port, args.baud)
    stop = StopFlag()
    live = _LiveLine(args.quiet)
    sup = Supervisor(LinkSession(transport, key=key), controller, guidance, params,
                     duration=args.duration or default_duration, settle_time=settle,
                     pose_source=args.pose, link_loss=args.link_loss,
                     link_timeout=args.link_timeout, window=args.window,
                     not_applied=args.not_applied,
                     log_path=viz.target(args.log), on_period=live, should_stop=stop,
                     connect_timeout=args.connect_timeout, onboard=args.onboard,
                     for_robot=None if args.plan or args.onboard else
                     lambda pong: _for_robot(controller, args, params, pong, chosen))
    try:
        result = sup.run()
    finally:
        live.end()
        transport.close()
        viz.close()
    summary = dict(result.summary, arrivals=result.arrivals,
                   controller="identify-plan" if args.plan else args.controller,
                   trajectory=args.plan or args.trajectory, **chosen)
    print(f"omnimpc run: {result.reason}; {dumps(summary)}", file=sys.stderr)
    for line in _stall_lines(result.summary, params.T_s):
        print(f"omnimpc run: {line}", file=sys.stderr)
    jump = result.summary.get("pc_clock_jump_s") or 0.0
    if abs(jump) > 1.0:  # the signing clock ran on the monotonic clock: nothing rejected
        print(f"omnimpc run: warning: this PC's wall clock jumped {jump:+.1f} s during the run "
              "(signing timestamps kept the monotonic clock)", file=sys.stderr)
    write_json(args.summary, summary)
    if result.reason == "interrupted":
        return stop.exit_code
    if result.reason == "link-error":
        error(f"the link failed: {result.summary.get('link_error')}")
        return EXIT_LINK
    if result.reason == "foreign-commands":
        error(f"another transmitter is commanding the robot: {result.summary.get('foreign')}; "
              f"stopped after {result.summary.get('foreign_detected_period')} periods"
              + ("" if args.key else " (a link key keeps it out: omnimpc keygen, --key)"))
        return EXIT_LINK
    if result.reason == "not-onboard":
        error("the robot ignores REFERENCE frames: --onboard needs a firmware built with an "
              "exported controller (README \"Onboard mode\")")
        return EXIT_FAILED
    if result.reason == "not-applied":
        error(f"the robot applied none of the last {args.not_applied} commands within "
              f"{codec.FRESH_STATUSES} periods of their STATUS (its STATUS frames report "
              "STALE: commands held back, jammed or rejected as stale on the way; "
              "docs/protocol.md sec. 6 \"Freshness\")")
        return EXIT_LINK
    if result.reason == "link-lost":
        error(f"the robot stopped answering: no STATUS for {args.link_timeout:g} s "
              f"({result.summary.get('silent_periods')} periods; motors commanded off after "
              f"{args.link_loss})")
        return EXIT_LINK
    return EXIT_OK if result.completed else EXIT_FAILED


_STALL_WHAT = {
    "pc": "this process ran {n} period(s) late (a stall on the PC): went on from the "
          "robot's newest status",
    "robot-silent": "no STATUS for {n} period(s) (the robot or the radio stalled), then "
                    "statuses again",
    "robot-behind": "the robot's statuses came {n} period(s) later than the schedule (it "
                    "lost ticks, or runs late): followed it",
}
_STALL_LINES = 10  # at most this many lines; the summary has them all


def _stall_lines(summary: dict, T_s: float) -> list[str]:
    """One line per stall the supervisor re-synchronised after (Supervisor._stall), for
    those longer than a period or that the motors felt; the rest are counted."""
    out, quiet = [], 0
    for st in summary.get("stalls", []):
        if st["periods"] < 2 and not (st.get("motors_held_off") or st["robot_watchdog"]):
            quiet += 1
            continue
        what = _STALL_WHAT[st["side"]].format(n=st["periods"])
        if st.get("motors_held_off"):
            what += ", the motors commanded off meanwhile"
        if st["robot_watchdog"]:
            what += "; the robot's watchdog had zeroed the motors, re-enabled"
        out.append(f"t = {st['period'] * T_s:.2f} s: {what}")
    more = max(0, len(out) - _STALL_LINES) + quiet
    out = out[:_STALL_LINES]
    if more > 0:
        out.append(f"and {more} more stall(s) of a period or so (summary: stalls)")
    return out


# ---- link-test -----------------------------------------------------------
def _cmd_link_test(args) -> int:
    from ..link.linktest import link_test
    from ..link.session import LinkSession
    from ..link.transport import SerialTransport

    key = _key(args, "link-test")
    transport = SerialTransport(args.port, args.baud)
    try:
        rep = link_test(LinkSession(transport, key=key), count=args.count, interval=args.interval,
                        timeout=args.timeout)
    finally:
        transport.close()
    if args.json:
        print(dumps(rep))
    else:
        r, rtt = rep["robot"], rep["rtt_s"]
        print(f"robot on {rep['port']}: protocol {r['version']}, period {r['period_ms']} ms, "
              f"watchdog {r['watchdog_ms']} ms, {r['counts_per_rev']} counts/rev")
        print(f"round trip over {rep['answered']}/{rep['pings']} pings: "
              + (f"min {rtt['min'] * 1e3:.3f}  median {rtt['median'] * 1e3:.3f}  "
                 f"p95 {rtt['p95'] * 1e3:.3f}  max {rtt['max'] * 1e3:.3f} ms" if rtt else "none")
              + f"; {rep['lost']} lost")
        pc, rb = rep["pc_decoder"], rep["robot_decoder"]
        print(f"PC side:    {pc['frames']} frames, {pc['crc_errors']} CRC errors, "
              f"{pc['framing_errors']} framing errors, {pc['seq_lost']} lost by seq")
        print(f"robot side: {rb['frames']} frames, {rb['crc_errors']} CRC errors, "
              f"{rb['framing_errors']} framing errors, {rb['seq_lost']} lost by seq")
        rj = rep.get("robot_rejects")
        if rj is not None:  # the robot's SESSION: what its decoder refused since its start
            print(f"robot rejects (SESSION): {rj['bad_signature']} bad signature, "
                  f"{rj['stale']} stale, {rj['unsigned']} unsigned")
        elif key is not None:
            print("robot rejects (SESSION): no SESSION after the handshake's")
    errors = rep["lost"] + sum(rep["pc_decoder"][k] for k in ("crc_errors", "framing_errors",
                                                             "seq_lost"))
    return EXIT_OK if errors == 0 else EXIT_FAILED


# ---- keygen --------------------------------------------------------------
def _cmd_keygen(args) -> int:
    from pathlib import Path

    from ..link.keys import KeyFileError, generate_key_file

    if not args.force and Path(args.out).exists():  # the library's words are overwrite=True
        raise KeyFileError(f"{args.out}: exists; not replacing a key (--force replaces it)")
    path = generate_key_file(args.out, overwrite=args.force)
    print(f"omnimpc keygen: wrote a new 32-byte link key to {path} (mode 0600); copy it to "
          "the robot over a trusted channel, never over the radio", file=sys.stderr)
    return EXIT_OK


_KEY_HELP = ("link key file (omnimpc keygen): sign every frame, accept only the peer's signed, "
             "fresh frames (docs/protocol.md section 8)")


# ---- parsers -------------------------------------------------------------
def _add_port(p, help_: str = "serial device of the robot's radio") -> None:
    from ..link.transport import DEFAULT_BAUD

    p.add_argument("--port", required=True, metavar="DEVICE", help=help_)
    p.add_argument("--baud", type=positive_int, default=DEFAULT_BAUD,
                   help=f"line rate [b/s] (default {DEFAULT_BAUD})")
    p.add_argument("--key", metavar="FILE", help=_KEY_HELP)
    p.add_argument("--insecure", action="store_true",
                   help="no key: run unauthenticated, as protocol version 1 (anyone on the "
                        "radio channel can command the robot); needed when --key is not given")


def add_parsers(sub) -> None:
    """Add the link's subcommands to the ``omnimpc`` parser's ``sub``."""

    p = sub.add_parser("keygen", help="make a link key file (32 random bytes, mode 0600)")
    p.add_argument("--out", required=True, metavar="FILE")
    p.add_argument("--force", action="store_true", help="replace an existing key file")
    p.set_defaults(func=_cmd_keygen)

    p = sub.add_parser("robot-sim", help="robot emulator: the simulated plant behind the link "
                                         "protocol, on its own time base")
    _add_port(p, "serial device, or 'pty' to create a pseudo-terminal (its path is printed "
                 "on stdout)")
    add_params(p, "plant parameters (default Table I)")
    add_plant(p)
    p.add_argument("--watchdog", type=positive_float, default=None, metavar="SECONDS",
                   help="zero the motors when no valid command came for this long "
                        "(default 3 periods)")
    p.add_argument("--apply", choices=["tick", "arrival"], default="tick",
                   help="a command drives the period it arrives in from its start (tick, the "
                        "zero-delay model) or from its arrival")
    p.add_argument("--drop", type=float, default=0.0, metavar="P",
                   help="drop each sent frame with probability P")
    p.add_argument("--corrupt", type=float, default=0.0, metavar="P",
                   help="flip one random bit of each sent frame with probability P")
    p.add_argument("--delay", type=nonneg_float, default=0.0, metavar="SECONDS",
                   help="hold every sent frame back this long")
    p.add_argument("--delay-jitter", type=nonneg_float, default=0.0, metavar="SECONDS",
                   help="plus a uniform random extra delay up to this")
    p.add_argument("--drop-rx", type=float, default=0.0, metavar="P",
                   help="ignore each received command with probability P")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    p.add_argument("--log", metavar="FILE.csv|.mcap",
                   help="per-period log (applied voltages, watchdog, true pose, counters)")
    p.add_argument("--fault-log", metavar="FILE.csv", help="one row per injected fault")
    p.add_argument("--summary", metavar="FILE.json", help="counters at exit")
    p.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                   help="stop after this much robot time (default: run until SIGINT/SIGTERM)")
    add_viz_options(p)
    p.set_defaults(func=_no_silent_insecure(_cmd_robot_sim))

    p = sub.add_parser("run", help="supervisor: the cascade driving a robot over the serial "
                                   "link at T_s")
    _add_port(p)
    # not choices=CONTROLLERS: importing the controllers here would slow every command;
    # make_controller() rejects an unknown name with the list of known ones
    p.add_argument("--controller", default=None, metavar="NAME",
                   help=f"a controller of omnimpc.controllers (default {DEFAULT_CONTROLLER}: "
                        "per-wheel friction compensation, robust sign, offset-free; the "
                        "paper's is MPC-COMP); with --onboard only the name the log and "
                        f"summary give the robot's controller (default {ONBOARD_NAME!r})")
    p.add_argument("--cpr", type=positive_int, default=None, metavar="COUNTS",
                   help="encoder counts per wheel revolution for the robust sign of "
                        "MPC-COMP-W/-OF (default: what the robot reports in its PONG; a "
                        "value that disagrees with it is warned about)")
    p.add_argument("--trajectory", choices=TRAJECTORIES, default="square")
    p.add_argument("--onboard", action="store_true",
                   help="the robot runs the controller (firmware with an exported one): send "
                        "body-velocity references (REFERENCE) instead of voltages")
    p.add_argument("--plan", metavar="PLAN.csv",
                   help="play an identification plan (omnimpc identify plan) instead of a "
                        "controller; the log is what omnimpc identify fit reads")
    p.add_argument("--waypoints", metavar="FILE.csv", help="t,x,y,theta rows (--trajectory "
                                                           "waypoints)")
    add_params(p, "controller's robot model (default Table I)")
    p.add_argument("--log", metavar="FILE.csv|.mcap", help="per-period log, flushed row by "
                                                          "row (MCAP by extension)")
    p.add_argument("--summary", metavar="FILE.json", help="counters and timing at the end")
    p.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                   help="longest run (default: 40 s for the square, the path's length else)")
    p.add_argument("--settle", type=nonneg_float, default=1.0, metavar="SECONDS",
                   help="keep controlling this long after the last goal (default 1)")
    p.add_argument("--pose", choices=["odometry", "robot"], default="odometry",
                   help="pose for the guidance: encoder odometry or the robot's POSE frames")
    p.add_argument("--link-loss", type=positive_int, default=5, metavar="PERIODS",
                   help="after this many periods in a row without a status, command the "
                        "motors off until statuses come again (default 5)")
    p.add_argument("--link-timeout", type=positive_float, default=2.0, metavar="SECONDS",
                   help="stop (exit 3) after this long without a status (default 2)")
    p.add_argument("--not-applied", type=positive_int, default=5, metavar="PERIODS",
                   help="stop (exit 3) after this many commands in a row the robot did not "
                        "apply within their freshness window (default 5)")
    p.add_argument("--window", type=float, default=0.5, metavar="FRACTION",
                   help="wait this fraction of a period past the deadline for the status")
    p.add_argument("--connect-timeout", type=positive_float, default=3.0, metavar="SECONDS")
    p.add_argument("--quiet", action="store_true", help="no live statistics line")
    add_viz_options(p)
    p.set_defaults(func=_no_silent_insecure(_cmd_run))

    p = sub.add_parser("link-test", help="bring-up: round-trip latency and error counts")
    _add_port(p)
    p.add_argument("--count", type=positive_int, default=50, help="pings (default 50)")
    p.add_argument("--interval", type=nonneg_float, default=0.1, metavar="SECONDS",
                   help="between PINGs (default 0.1; a robot answers at most one PING per "
                        "period)")
    p.add_argument("--timeout", type=positive_float, default=0.5, metavar="SECONDS",
                   help="wait per reply (default 0.5)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=_no_silent_insecure(_cmd_link_test))
