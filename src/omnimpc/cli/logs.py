"""``omnimpc log convert`` and the options every logging verb shares: ``--mcap``, ``--live``.

A verb calls :func:`viz_session` once; the session turns each of its log paths into the
one log writer's :class:`omnimpc.log.LogTarget` (CSV, MCAP, live server) and stops the
live server at the end.  Nothing is imported from ``omnimpc[viz]`` unless asked for.
"""

from __future__ import annotations

import argparse
import sys
from contextlib import nullcontext
from dataclasses import asdict
from pathlib import Path

from ..errors import InputError
from ._common import EXIT_OK, info, output_file

__all__ = ["add_parsers", "add_viz_options", "viz_session", "VizSession"]


def add_viz_options(p, *, mcap_file: bool = True, live: bool = True) -> None:
    """``--mcap FILE`` (or, for verbs writing many logs, ``--mcap``: one beside each CSV) and
    ``--live [HOST:PORT]``."""
    g = p.add_argument_group("Foxglove", "MCAP logs and a live view (omnimpc[viz], "
                                         "docs/foxglove.md)")
    if mcap_file:
        g.add_argument("--mcap", metavar="FILE.mcap",
                       help="also write the log as MCAP (or give --log FILE.mcap)")
    else:
        g.add_argument("--mcap", action="store_true",
                       help="write an MCAP file beside each CSV log (NAME.mcap)")
    g.add_argument("--no-compress", action="store_true",
                   help="MCAP chunks uncompressed (default: zstd)")
    if live:
        g.add_argument("--live", nargs="?", const="", default=None, metavar="HOST:PORT",
                       help="serve the logs to Foxglove while running (default "
                            "127.0.0.1:8765; port 0: any free port)")


def _meta(args, verb: str, params) -> dict:
    from .. import __version__

    opts = {k: v for k, v in vars(args).items()
            if k != "func" and isinstance(v, (str, int, float, bool, type(None), tuple))}
    meta = {"verb": verb, "omnimpc_version": __version__, "argv": sys.argv[1:],
            "options": opts}
    if params is not None:
        meta["params"] = asdict(params)
    return meta


class VizSession:
    """The Foxglove side of one verb: its live server, its logs' targets."""

    def __init__(self, args, verb: str, *, params=None, guidance=None) -> None:
        self.args, self.live = args, None
        self.compress = not getattr(args, "no_compress", False)
        mcap = getattr(args, "mcap", None)
        wanted = getattr(args, "live", None) is not None or bool(mcap) or any(
            str(getattr(args, k, None) or "").lower().endswith(".mcap") for k in ("log", "out"))
        self.meta, self.scene = {}, None
        if not wanted:
            return
        try:
            from ..viz.live import LiveServer, parse_address
            from ..viz.scene import scene_of
        except ImportError as exc:
            raise InputError(f"--mcap, --live and .mcap logs need omnimpc[viz] (pip install "
                             f"'omnimpc[viz]'): {exc}") from None
        if isinstance(mcap, str):
            for k in ("log", "out"):
                if str(getattr(args, k, None) or "").lower().endswith(".mcap"):
                    raise InputError(f"--mcap {mcap}: --{k} {getattr(args, k)} is an MCAP "
                                     "log already; give one of them")
            output_file(mcap, "--mcap")
        self.meta = _meta(args, verb, params)
        if guidance is not None and params is not None:
            self.scene = scene_of(guidance, params)
        if getattr(args, "live", None) is not None:
            host, port = parse_address(args.live)
            self.live = LiveServer(host, port, name=f"omnimpc {verb}")
            # the one line that says where to point the viewer (tests read the port here)
            info(f"{verb}: live on {self.live.url} (Foxglove: Open connection -> Foxglove "
                 "WebSocket; layout docs/foxglove-layout.json)")

    def target(self, path):
        """The log target of the verb's log ``path`` (None: no file): with ``--mcap FILE``,
        the live server, the scene and the metadata."""
        from ..log import LogTarget, log_target

        mcap = getattr(self.args, "mcap", None)
        mcap = mcap if isinstance(mcap, str) and mcap else None
        if self.live is None and mcap is None and not self.meta:
            return path  # no Foxglove output asked for: the plain path
        base = log_target(path)
        if base is None and self.live is None and mcap is None:
            return None
        base = base or LogTarget()
        return LogTarget(csv=base.csv, mcap=Path(mcap) if mcap else base.mcap, live=self.live,
                         meta=self.meta, scene=self.scene, compress=self.compress)

    def defaults(self):
        """A block in which every log the verb writes gets ``--mcap`` and ``--live``."""
        if self.live is None and not getattr(self.args, "mcap", False):
            return nullcontext()
        from ..log import log_defaults

        return log_defaults(mcap_beside=bool(getattr(self.args, "mcap", False)),
                            live=self.live, meta=self.meta)

    def close(self) -> None:
        if self.live is not None:
            self.live.close()
            self.live = None


def viz_session(args, verb: str, *, params=None, guidance=None) -> VizSession:
    """The :class:`VizSession` of a verb's parsed ``args``."""
    return VizSession(args, verb, params=params, guidance=guidance)


# ---- omnimpc log convert ---------------------------------------------------
def _cmd_convert(args) -> int:
    from ..viz.convert import convert

    if args.out is not None:
        output_file(args.out)
    out = convert(args.input, args.to, args.out, compress=not args.no_compress)
    info(f"wrote {out} ({out.stat().st_size} bytes)")
    return EXIT_OK


def add_parsers(sub) -> None:
    p = sub.add_parser("log", help="logs: convert between CSV, MCAP and Parquet")
    lsub = p.add_subparsers(dest="log_command", required=True)
    q = lsub.add_parser("convert", help="a log to another format, nothing lost",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    q.add_argument("input", metavar="IN", help="a log: .csv, .mcap or .parquet")
    q.add_argument("--to", required=True, choices=["csv", "mcap", "parquet"])
    q.add_argument("--out", metavar="FILE", help="default: IN with the new extension")
    q.add_argument("--no-compress", action="store_true",
                   help="MCAP chunks / Parquet pages uncompressed")
    q.set_defaults(func=_cmd_convert)
