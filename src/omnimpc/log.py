"""Logs: every CSV the project writes, its columns declared once with their units.

A log is a table of :class:`Column` (name, unit, meaning).  :data:`RUN_SCHEMA`
is the row of one control period of the cascade (written by
:mod:`omnimpc.cascade` for the simulator, the supervisor and the plan
player); the supervisor, the robot emulator and the fault injector declare
their own tables here too (:data:`TABLES`).  :class:`CsvLog` is the one writer: a
header, then one row per call, flushed at once so nothing is lost on a crash
(PlotJuggler reads the files as they are).  The same writer records MCAP and
serves a Foxglove live view (:mod:`omnimpc.viz`, the ``omnimpc[viz]`` extra): a
path ending in ``.mcap``, or a :class:`LogTarget`, chooses where rows go.
"""

from __future__ import annotations

import csv
import math
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

__all__ = [
    "Column", "RUN_SCHEMA", "COLUMNS", "SUPERVISOR_SCHEMA", "SUPERVISOR_COLUMNS",
    "EMULATOR_SCHEMA", "EMULATOR_COLUMNS", "FAULT_SCHEMA", "FAULT_COLUMNS",
    "TABLES", "CsvLog", "LogTarget", "log_target", "log_defaults", "format_cell", "read_log",
    "names", "resolve_columns",
]


@dataclass(frozen=True)
class Column:
    """One column of a log: its CSV name, SI unit ("" if none) and meaning."""

    name: str
    unit: str
    doc: str


def names(schema) -> tuple[str, ...]:
    """The column names of a schema (a tuple of :class:`Column` or of names)."""
    return tuple(c.name if isinstance(c, Column) else str(c) for c in schema)


def _cols(unit: str, doc: str, *names_: str) -> tuple[Column, ...]:
    return tuple(Column(n, unit, doc) for n in names_)


#: One control period of the cascade; the row of period k describes t_k = k T_s.
RUN_SCHEMA = (
    Column("t_s", "s", "time of the period's start, k T_s"),
    *_cols("m", "position: the truth in simulation, the guidance's pose over the link",
           "x_m", "y_m"),
    Column("theta_rad", "rad", "heading: as x_m"),
    *_cols("m/s", "measured body velocity (what the controller got)", "v", "vn"),
    Column("w", "rad/s", "measured angular velocity"),
    *_cols("m/s", "true body velocity (simulation; NaN on a robot)", "v_true", "vn_true"),
    Column("w_true", "rad/s", "true angular velocity (simulation; NaN on a robot)"),
    *_cols("m/s", "reference xbar(k+1)", "vbar", "vnbar"),
    Column("wbar", "rad/s", "reference xbar(k+1)"),
    *_cols("V", "optimised input u_c", "uc1", "uc2", "uc3"),
    *_cols("V", "friction compensation u_f (eq. 16)", "uf1", "uf2", "uf3"),
    *_cols("V", "voltages commanded (finite, clipped to u_max)", "u1", "u2", "u3"),
    Column("status", "", "omnimpc.contracts.Status code of the step"),
    Column("iterations", "", "solver iterations"),
    Column("fallback", "", "1: u is not this step's solution"),
    Column("step_time_s", "s", "wall time of the controller call"),
    Column("solve_time_s", "s", "solve time the controller reports"),
)
COLUMNS = names(RUN_SCHEMA)

#: Columns the supervisor adds after :data:`RUN_SCHEMA`.  There, x_m.. are the pose the
#: guidance used (odometry by default) and v_true.. the robot's POSE frames (the emulator's
#: truth; NaN when none came), in the run's frame.
SUPERVISOR_SCHEMA = (
    *_cols("V", "voltages the robot reports it applied in the period its STATUS ended (the "
           "previous row's command, when it arrived)", "u1_applied", "u2_applied",
           "u3_applied"),
    *_cols("m", "robot's reported position (POSE frames, run frame)", "x_true_m", "y_true_m"),
    Column("theta_true_rad", "rad", "robot's reported heading (POSE frames, run frame)"),
    Column("robot_t_s", "s", "robot time of the STATUS used"),
    Column("status_seq", "", "sequence number of the STATUS used"),
    Column("fresh", "", "0: no STATUS this period (timeout; measurement held)"),
    Column("period_s", "s", "time between this wake-up and the last"),
    Column("jitter_s", "s", "wake-up minus deadline"),
    Column("compute_s", "s", "STATUS available -> COMMAND written"),
    *_cols("", "count since the start of the run", "deadline_misses", "timeouts",
           "rx_frames", "lost_frames", "crc_errors", "framing_errors", "robot_stale",
           "robot_watchdog"),
)
SUPERVISOR_COLUMNS = names(SUPERVISOR_SCHEMA)

#: The robot emulator's per-period log: what the robot applied and why.
EMULATOR_SCHEMA = (
    Column("tick", "", "robot period k"),
    Column("t_start_s", "s", "robot time of the period's start"),
    Column("wall_s", "s", "monotonic clock at logging"),
    *_cols("V", "voltages applied (clipped)", "u1", "u2", "u3"),
    Column("fresh", "", "a COMMAND arrived in the period"),
    Column("cmd_seq", "", "its sequence number (-1: none)"),
    Column("cmd_status_seq", "", "the STATUS it answers (-1: none)"),
    Column("status_seq", "", "the last STATUS sent"),
    Column("on_time", "", "the COMMAND answers the last STATUS"),
    Column("last_cmd_s", "s", "robot time of the last valid COMMAND"),
    Column("zero_from_s", "s", "watchdog zeroed the motors from here (NaN: not)"),
    Column("watchdog", "", "1: motors zeroed by the watchdog"),
    Column("enabled", "", "1: motors driven"),
    Column("saturated", "", "1: a voltage was clipped"),
    *_cols("m", "true position", "x_m", "y_m"),
    Column("theta_rad", "rad", "true heading"),
    *_cols("m/s", "true body velocity", "v", "vn"),
    Column("w", "rad/s", "true angular velocity"),
    *_cols("", "count since start", "tx_frames", "tx_dropped", "tx_corrupted", "tx_delayed",
           "rx_frames", "rx_crc_errors", "rx_framing_errors", "rx_lost", "rx_dropped"),
)
EMULATOR_COLUMNS = names(EMULATOR_SCHEMA)

#: One row per fault the injector applied.
FAULT_SCHEMA = (
    Column("wall_s", "s", "monotonic clock"),
    Column("seq", "", "sequence number of the frame"),
    Column("type", "", "message type"),
    Column("fault", "", "drop | corrupt | delay | drop_rx"),
    Column("detail", "", "bit flipped, delay [s], ..."),
)
FAULT_COLUMNS = names(FAULT_SCHEMA)

#: The tables by name: (schema, the column that is the run's own time [s]).  The name is
#: the table's MCAP topic (``/run``, ``/robot``, ``/faults``); a log's time column gives its
#: messages' log and publish times.
TABLES = {
    "run": (RUN_SCHEMA, "t_s"),
    "robot": (EMULATOR_SCHEMA, "t_start_s"),
    "faults": (FAULT_SCHEMA, "wall_s"),
}


def resolve_columns(schema) -> tuple[Column, ...]:
    """The :class:`Column` of each entry of ``schema`` (Columns, or names of declared ones).

    A name is looked up in the declared tables (the supervisor's extra columns first after
    the entries that are Columns); an undeclared name gets no unit and no meaning."""
    given = [c for c in schema if isinstance(c, Column)]
    known: dict[str, Column] = {}
    for table in (given, SUPERVISOR_SCHEMA, RUN_SCHEMA, EMULATOR_SCHEMA, FAULT_SCHEMA):
        for c in table:
            known.setdefault(c.name, c)
    return tuple(c if isinstance(c, Column) else known.get(str(c), Column(str(c), "", ""))
                 for c in schema)


def table_of(columns) -> str:
    """The name in :data:`TABLES` of a schema (``"log"`` for one declared elsewhere)."""
    return next((name for name, (schema, _) in TABLES.items() if columns is schema), "log")


def format_cell(v):
    """A value as the CSV log writes it: a float to 10 significant digits, else as it is."""
    return f"{v:.10g}" if isinstance(v, float) else v


@dataclass(frozen=True)
class LogTarget:
    """Where one log's rows go besides memory.

    Parameters
    ----------
    csv, mcap : path or None
        The CSV file; the MCAP file (needs ``omnimpc[viz]``).
    live : omnimpc.viz.live.LiveServer or None
        A Foxglove WebSocket server that serves the rows as they are written.
    meta : dict
        The run's parameters and tuning: the MCAP's metadata record.
    scene : omnimpc.viz.scene.Scene or None
        Goals and reference path, drawn in the 3D view.
    compress : bool
        Compress the MCAP's chunks (zstd).
    """

    csv: Path | None = None
    mcap: Path | None = None
    live: object | None = None
    meta: dict = field(default_factory=dict)
    scene: object | None = None
    compress: bool = True


#: What :func:`log_defaults` adds to every log opened meanwhile.
_DEFAULTS: dict = {}


@contextmanager
def log_defaults(*, mcap_beside: bool = False, live=None, meta=None):
    """Within the block, every log written to a CSV also gets an MCAP beside it
    (``mcap_beside``; ``NAME.csv`` -> ``NAME.mcap``) and is served on ``live``: how a verb
    that writes many logs deep in its experiments records them all."""
    old = dict(_DEFAULTS)
    _DEFAULTS.update(mcap_beside=mcap_beside, live=live, meta=dict(meta or {}))
    try:
        yield
    finally:
        _DEFAULTS.clear()
        _DEFAULTS.update(old)


def log_target(path) -> LogTarget | None:
    """The :class:`LogTarget` of a ``log_path`` argument: None, a path (``.mcap``: an MCAP
    file, else CSV) or a LogTarget; with :func:`log_defaults` applied."""
    if path is None:
        target = None
    elif isinstance(path, LogTarget):
        target = path
    else:
        p = Path(path)
        target = LogTarget(mcap=p) if p.suffix.lower() == ".mcap" else LogTarget(csv=p)
    if not _DEFAULTS:
        return target
    if target is None:
        target = LogTarget()
    if _DEFAULTS["mcap_beside"] and target.csv is not None and target.mcap is None:
        target = replace(target, mcap=target.csv.with_suffix(".mcap"))
    if _DEFAULTS["live"] is not None and target.live is None:
        target = replace(target, live=_DEFAULTS["live"])
    if _DEFAULTS["meta"]:
        target = replace(target, meta={**_DEFAULTS["meta"], **target.meta})
    return target


class CsvLog:
    """Append rows to a CSV file, flushing each one (nothing is lost on a crash); and to an
    MCAP file and a live Foxglove view, when asked (:mod:`omnimpc.viz`).

    Use as a context manager; ``path=None`` keeps rows in memory only.

    Parameters
    ----------
    path : path, LogTarget or None
        File to write (its directory is created): CSV, or MCAP if it ends in ``.mcap``; a
        :class:`LogTarget` for several destinations.
    extra : schema
        Columns appended after ``columns``.
    columns : schema
        The table (default :data:`RUN_SCHEMA`).
    keep : bool
        Keep the rows in memory for :meth:`array` (default True).
    table : str or None
        The table's name (its MCAP topic); default: the name of ``columns`` in
        :data:`TABLES`.
    """

    def __init__(self, path, extra=(), *, columns=RUN_SCHEMA, keep: bool = True,
                 table: str | None = None) -> None:
        self.columns = names(columns) + names(extra)
        self.rows: list[tuple] = []
        self.keep = keep
        self._fh = None
        self._viz = None
        target = log_target(path)
        if target is not None and (target.mcap is not None or target.live is not None):
            try:
                from .viz.sink import VizSink
            except ImportError as exc:
                from .errors import InputError

                raise InputError(f"an MCAP log or --live needs omnimpc[viz] (pip install "
                                 f"'omnimpc[viz]'): {exc}") from None
            name = table or table_of(columns)
            self._viz = VizSink(name, resolve_columns((*columns, *extra)), target,
                                time_column=TABLES.get(name, (None, None))[1])
        path = target.csv if target is not None else None
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = path.open("w", newline="", encoding="utf-8")
            self._writer = csv.writer(self._fh)
            self._writer.writerow(self.columns)
            self._fh.flush()

    def write(self, row) -> None:
        """One row, in column order."""
        if len(row) != len(self.columns):
            raise ValueError(f"log row has {len(row)} values, expected {len(self.columns)}")
        if self.keep:
            self.rows.append(tuple(row))
        if self._fh is not None:
            self._writer.writerow([format_cell(v) for v in row])
            self._fh.flush()
        if self._viz is not None:
            self._viz.write(row)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if self._viz is not None:
            self._viz.close()
            self._viz = None

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def array(self) -> dict[str, np.ndarray]:
        """Columns as arrays (float; status/iterations/fallback as int)."""
        a = np.array(self.rows, dtype=float) if self.rows else np.zeros((0, len(self.columns)))
        return {name: a[:, i] for i, name in enumerate(self.columns)}


def read_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV log back as column name -> float array (empty cells -> NaN).

    A row with the wrong number of values, or a value that is not a number, is an
    :class:`~omnimpc.errors.InputError` naming the file, the line and the column -- except
    a last line cut short without its newline (a log whose writer was stopped mid-row),
    which is left out with a warning: every row before it is good."""
    import warnings

    from .errors import InputError

    path = Path(path)
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}:{line}: not UTF-8 text (byte 0x{raw[exc.start]:02x})") from None
    lines = text.splitlines()
    cut_short = bool(text) and not text.endswith(("\n", "\r"))
    rows_text = list(csv.reader(lines))
    if not rows_text:
        raise InputError(f"{path}: empty file (a log starts with a header line)")
    header = rows_text[0]
    rows = []
    for lineno, r in enumerate(rows_text[1:], start=2):
        if not r:
            continue
        if len(r) != len(header):
            if lineno == len(rows_text) and cut_short:
                warnings.warn(f"{path}:{lineno}: last line cut short ({len(r)} of "
                              f"{len(header)} values), left out", stacklevel=2)
                continue
            raise InputError(f"{path}:{lineno}: {len(r)} values, expected {len(header)} "
                             f"(the header's columns)")
        try:
            rows.append([float(v) if v not in ("", "nan") else math.nan for v in r])
        except ValueError:
            col = next(i for i, v in enumerate(r) if not _is_number(v))
            raise InputError(f"{path}:{lineno}: {header[col]} = {r[col][:40]!r}: not a number"
                             ) from None
    a = np.array(rows, dtype=float) if rows else np.zeros((0, len(header)))
    return {name: a[:, i] for i, name in enumerate(header)}


def _is_number(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return v == ""
    return True
