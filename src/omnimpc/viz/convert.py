"""``omnimpc log convert``: a log between CSV, MCAP and Parquet, nothing lost.

A log is one table (:class:`LogTable`): its columns (name, unit, meaning), its rows, and
the run's metadata (MCAP metadata record ``omnimpc``, Parquet schema metadata; CSV has no
place for it).  Values keep their exact value through every format: floats are written in
full (the shortest text that reads back to the same double), NaN as an empty CSV cell's
``nan`` / JSON ``null`` / Parquet null, and text (the fault log's fault names) as text.
The MCAP's pose channels are derived from the table, and its scene from the metadata, so
an MCAP made from a CSV is the one the run would have written.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from ..log import TABLES, Column, CsvLog, LogTarget, names, resolve_columns
from .sink import META_COLUMNS, META_TABLE

__all__ = ["LogTable", "FORMATS", "read_table", "write_table", "convert", "same_rows",
           "exact_cell"]

FORMATS = ("csv", "mcap", "parquet")
_PARQUET_META = b"omnimpc"  # schema metadata key: {"table", "columns", "meta"} as JSON


@dataclass
class LogTable:
    """One log: ``columns`` (:class:`omnimpc.log.Column`), ``rows`` (lists of float, int or
    str), the table's ``name`` (its topic), and ``meta`` (the run's metadata record)."""

    name: str
    columns: tuple[Column, ...]
    rows: list[list] = field(default_factory=list)
    meta: dict[str, str] = field(default_factory=dict)


def format_of(path) -> str:
    """The format a file's extension names (``.csv``, ``.mcap``, ``.parquet``)."""
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise InputError(f"{path}: unknown log format {ext!r} (the extension must be one of "
                         f"{', '.join('.' + f for f in FORMATS)})")
    return ext


def _cell(text: str):
    """A CSV cell's value: a number if it reads as one (``nan``: NaN, as the log writer
    writes NaN), else the text (an empty cell: the empty text, as it writes "")."""
    try:
        return float(text)
    except ValueError:
        return text


def exact_cell(v) -> str:
    """A value as text that reads back to exactly it (floats in full, no trailing ``.0``)."""
    if isinstance(v, float):
        r = repr(v)
        return r[:-2] if r.endswith(".0") else r
    return str(v)


def _name_columns(header) -> tuple[str, tuple[Column, ...]]:
    """The table a CSV header is (a declared one, or a new ``log``), with its columns."""
    for name, (schema, _) in TABLES.items():
        n = len(schema)
        if tuple(header[:n]) == names(schema):
            return name, (*schema, *resolve_columns(header[n:]))
    return "log", resolve_columns(header)


def _read_csv(path: Path) -> LogTable:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise InputError(f"{path}: empty file (a log starts with a header line)")
    header = rows[0]
    name, columns = _name_columns(header)
    out = []
    for lineno, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        if len(r) != len(header):
            raise InputError(f"{path}:{lineno}: {len(r)} values, expected {len(header)} "
                             f"(the header's columns)")
        out.append([_cell(v) for v in r])
    return LogTable(name, columns, out)


def _json_value(v):
    return math.nan if v is None else v


def _records(path: Path):
    """(channels, messages, metadata) of an MCAP: through its index, or -- a file cut short,
    its writer killed -- record by record up to the cut (with a warning)."""
    import struct
    import warnings

    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    errors = (McapError, ValueError, KeyError, TypeError, EOFError, struct.error)
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None:
                raise McapError("no summary section")
            channels = list(summary.channels.values())
            messages = [m for _, _, m in reader.iter_messages(log_time_order=False)]
            return channels, messages, list(reader.iter_metadata())
    except errors as exc:
        first = exc
    channels, messages, metadata = [], [], []
    with open(path, "rb") as fh:
        try:
            for r in StreamReader(fh).records:
                if isinstance(r, Channel):
                    channels.append(r)
                elif isinstance(r, Message):
                    messages.append(r)
                elif isinstance(r, Metadata):
                    metadata.append(r)
        except errors:
            pass
    if not channels:
        raise InputError(f"{path}: not a readable omnimpc MCAP ({first})")
    warnings.warn(f"{path}: cut short ({first}); read {len(messages)} messages up to the "
                  f"cut", stacklevel=3)
    return channels, messages, metadata


def _read_mcap(path: Path) -> LogTable:
    channels, messages, metadata = _records(path)
    table = next((c for c in channels if META_TABLE in c.metadata), None)
    if table is None:
        raise InputError(f"{path}: no omnimpc table channel (an MCAP written by omnimpc has "
                         f"a channel with metadata {META_TABLE!r})")
    try:
        columns = tuple(Column(*c) for c in json.loads(table.metadata[META_COLUMNS]))
        keys = [c.name for c in columns]
        rows = []
        for m in messages:
            if m.channel_id == table.id:
                d = json.loads(m.data)
                rows.append([_json_value(d.get(k)) for k in keys])
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a readable omnimpc MCAP ({exc})") from None
    meta = {}
    for m in metadata:
        if m.name == "omnimpc":
            meta.update(m.metadata)
    return LogTable(table.metadata[META_TABLE], columns, rows, meta)


def _read_parquet(path: Path) -> LogTable:
    import pyarrow.parquet as pq

    try:
        t = pq.read_table(path)
    except Exception as exc:  # pyarrow's own error types
        raise InputError(f"{path}: not a readable Parquet file ({exc})") from None
    info = json.loads((t.schema.metadata or {}).get(_PARQUET_META, b"{}"))
    header = t.column_names
    if "columns" in info:
        name, columns = info["table"], tuple(Column(*c) for c in info["columns"])
    else:
        name, columns = _name_columns(header)
    cols = []
    for i in range(t.num_columns):
        values = t.column(i).to_pylist()
        if t.schema.field(i).type == "string":
            values = [_cell(v) if v is not None else math.nan for v in values]
        else:
            values = [math.nan if v is None else v for v in values]
        cols.append(values)
    rows = [list(r) for r in zip(*cols, strict=True)] if cols else []
    return LogTable(name, columns, rows, dict(info.get("meta", {})))


def read_table(path) -> LogTable:
    """Read a log (CSV, MCAP or Parquet, by extension)."""
    path = Path(path)
    fmt = format_of(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    return {"csv": _read_csv, "mcap": _read_mcap, "parquet": _read_parquet}[fmt](path)


@contextmanager
def _atomic(path: Path):
    """A temporary path beside ``path``, renamed onto it when the block succeeds."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_csv(table: LogTable, path: Path, **_) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([c.name for c in table.columns])
        for r in table.rows:
            w.writerow([exact_cell(v) for v in r])


def _write_mcap(table: LogTable, path: Path, *, compress: bool = True) -> None:
    from .scene import Scene

    scene = Scene.from_meta(table.meta.get("scene"))
    meta = {k: v for k, v in table.meta.items() if k != "scene"}
    target = LogTarget(mcap=path, meta=meta, scene=scene, compress=compress)
    with CsvLog(target, columns=table.columns, keep=False, table=table.name) as log:
        for r in table.rows:
            log.write(r)


def _column_type(values):
    import pyarrow as pa

    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64(), values
    if all(isinstance(v, (int, float)) for v in values):
        return pa.float64(), [float(v) for v in values]
    return pa.string(), [v if isinstance(v, str) else exact_cell(v) for v in values]


def _write_parquet(table: LogTable, path: Path, *, compress: bool = True) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays, fields = [], []
    for i, c in enumerate(table.columns):
        kind, values = _column_type([r[i] for r in table.rows])
        arrays.append(pa.array(values, type=kind))
        fields.append(pa.field(c.name, kind, metadata={"unit": c.unit, "doc": c.doc}))
    info = {"table": table.name, "columns": [[c.name, c.unit, c.doc] for c in table.columns],
            "meta": table.meta}
    schema = pa.schema(fields, metadata={_PARQUET_META: json.dumps(info)})
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), path,
                   compression="zstd" if compress else "none")


def write_table(table: LogTable, path, *, compress: bool = True) -> Path:
    """Write ``table`` to ``path`` (format by extension), atomically."""
    path = Path(path)
    fmt = format_of(path)
    writer = {"csv": _write_csv, "mcap": _write_mcap, "parquet": _write_parquet}[fmt]
    with _atomic(path) as tmp:
        writer(table, tmp, compress=compress)
    return path


def convert(src, to: str, out=None, *, compress: bool = True) -> Path:
    """Convert the log ``src`` to the format ``to``; written to ``out`` (default: ``src``
    with the format's extension)."""
    if to not in FORMATS:
        raise InputError(f"--to {to!r}: must be one of {', '.join(FORMATS)}")
    src = Path(src)
    out = Path(out) if out is not None else src.with_suffix(f".{to}")
    if format_of(out) != to:
        raise InputError(f"--out {out}: the extension must be .{to} for --to {to}")
    if out.resolve() == src.resolve():
        raise InputError(f"--out {out}: is the input file; choose another name")
    return write_table(read_table(src), out, compress=compress)


def _same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    if a != a and b != b:  # both NaN
        return True
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def same_rows(a: LogTable, b: LogTable) -> bool:
    """True if ``a`` and ``b`` have the same column names and, cell by cell, the same values
    (NaN equal to NaN, -0.0 unlike 0.0)."""
    return (names(a.columns) == names(b.columns) and len(a.rows) == len(b.rows)
            and all(_same(x, y) for ra, rb in zip(a.rows, b.rows, strict=True)
                    for x, y in zip(ra, rb, strict=True)))

