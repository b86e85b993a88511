"""A log's rows as Foxglove channels: the table itself (JSON), the pose (well-known schemas),
the scene; recorded to MCAP and/or served live through one SDK context.

A row is one message on the table's channel, its log (and publish) time the row's own
time column: a replay of the MCAP is the run as it happened in robot time.  The JSON of a
row is exact: floats as Python writes them (shortest repr that reads back to the same
double), NaN as ``null``, +-inf as ``1e999`` / ``-1e999`` (valid JSON numbers that every
JSON reader reads as infinite), so a CSV -> MCAP -> CSV round trip loses nothing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import foxglove
from foxglove.channels import FrameTransformChannel, PoseInFrameChannel, SceneUpdateChannel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from foxglove.messages import FrameTransform, Pose, PoseInFrame, Quaternion, Timestamp, Vector3

from ..errors import InputError

__all__ = ["VizSink", "WORLD", "BASE", "row_json", "table_schema", "META_TABLE",
           "META_COLUMNS", "META_TIME", "SCENE_EVERY_S"]

WORLD = "world"  # the run's fixed frame (REP-105 "map"/"odom" would imply a localisation)
BASE = "base_link"  # the robot's body frame, REP-103: x forward, y left, z up
#: channel metadata keys: what omnimpc log convert reads back
META_TABLE, META_COLUMNS, META_TIME = "omnimpc.table", "omnimpc.columns", "omnimpc.time_column"
#: MCAP chunk size: a run killed (SIGKILL) loses at most its last chunk, about 45 periods
#: (~2 s) of messages (the CSV beside it is flushed row by row); SIGINT/SIGTERM lose nothing
CHUNK_BYTES = 64 * 1024
SCENE_EVERY_S = 1.0  # the scene again this often [s of run time], for a viewer joining late
_POSES = {"/pose": ("x_m", "y_m", "theta_rad"), "/pose_true": ("x_true_m", "y_true_m",
                                                               "theta_true_rad")}


def table_schema(table: str, columns) -> dict:
    """The JSON schema of a table's messages: one property per column, unit and meaning in
    its description."""
    return {
        "title": f"omnimpc.{table}",
        "description": f"one row of omnimpc's {table} log (omnimpc.log)",
        "type": "object",
        "properties": {c.name: {"description": (f"[{c.unit}] " if c.unit else "") + c.doc}
                       for c in columns},
    }


def _value(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isfinite(v):
            return repr(float(v))
        return "null" if v != v else ("1e999" if v > 0 else "-1e999")
    if isinstance(v, str):
        return json.dumps(v)
    if hasattr(v, "item"):  # a numpy scalar
        return _value(v.item())
    return json.dumps(str(v))


def row_json(keys, row) -> bytes:
    """A row as a JSON object, exactly (module docstring); ``keys`` are the quoted names."""
    return ("{" + ",".join(f"{k}:{_value(v)}" for k, v in zip(keys, row, strict=True))
            + "}").encode()


def _stamp(ns: int) -> Timestamp:
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def yaw(theta: float) -> Quaternion:
    """The rotation by ``theta`` [rad] about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


class VizSink:
    """The Foxglove side of one log (:class:`omnimpc.log.CsvLog` calls it).

    Parameters
    ----------
    table : str
        The table's name: its topic is ``/table``.
    columns : tuple of omnimpc.log.Column
    target : omnimpc.log.LogTarget
        Its ``mcap`` file, ``live`` server, ``meta`` record and ``scene``.
    time_column : str or None
        The column that is the run's time [s] (None: the first).
    """

    def __init__(self, table: str, columns, target, *, time_column: str | None = None) -> None:
        self.names = [c.name for c in columns]
        self._keys = [json.dumps(n) for n in self.names]
        self._t = self.names.index(time_column) if time_column in self.names else 0
        live = target.live
        self.context = live.context if live is not None else foxglove.Context()
        self.topic = f"/{table}"
        ctx = self.context
        schema = foxglove.Schema(name=f"omnimpc.{table}", encoding="jsonschema",
                                 data=json.dumps(table_schema(table, columns)).encode())
        self.table = foxglove.Channel(self.topic, schema=schema, message_encoding="json",
                                      context=ctx, metadata={
                                          META_TABLE: table, META_TIME: self.names[self._t],
                                          META_COLUMNS: json.dumps(
                                              [[c.name, c.unit, c.doc] for c in columns])})
        self._channels = [self.table]
        self._poses = []
        for topic, cols in _POSES.items():
            if all(c in self.names for c in cols):
                self._poses.append((topic, [self.names.index(c) for c in cols],
                                    PoseInFrameChannel(topic, context=ctx)))
        self._tf = None
        if self._poses and self._poses[0][0] == "/pose":
            self._tf = FrameTransformChannel("/tf", context=ctx)
        self._channels += [ch for _, _, ch in self._poses] + [self._tf]
        self.scene = target.scene
        self._scene_ch = SceneUpdateChannel("/scene", context=ctx) if self.scene else None
        self._channels.append(self._scene_ch)
        self._channels = [c for c in self._channels if c is not None]
        self._next_scene = None
        self._last_ns = 0
        self.writer = None
        if target.mcap is not None:
            path = Path(target.mcap)
            path.parent.mkdir(parents=True, exist_ok=True)
            ids = {c.id() for c in self._channels}
            options = MCAPWriteOptions(
                compression=MCAPCompression.Zstd if target.compress else None,
                chunk_size=CHUNK_BYTES, profile="", compression_threads=0)
            try:
                self.writer = foxglove.open_mcap(
                    path, allow_overwrite=True, context=ctx, writer_options=options,
                    channel_filter=(lambda d: d.id in ids) if live is not None else None)
            except Exception as exc:  # the SDK's own error type for an unwritable file
                self.close()
                raise InputError(f"{path}: cannot write the MCAP log: {exc}") from None
            meta = dict(target.meta)
            if self.scene is not None:
                meta["scene"] = self.scene.as_meta()
            if meta:
                self.writer.write_metadata("omnimpc", {
                    str(k): v if isinstance(v, str) else json.dumps(v, default=str)
                    for k, v in meta.items()})

    def _time_ns(self, row) -> int:
        t = row[self._t]
        try:
            ns = round(float(t) * 1e9)
        except (TypeError, ValueError, OverflowError):
            ns = self._last_ns
        self._last_ns = ns = ns if ns >= 0 else self._last_ns
        return ns

    def write(self, row) -> None:
        """One row: the table's message, then the pose and, now and then, the scene."""
        ns = self._time_ns(row)
        self.table.log(row_json(self._keys, row), log_time=ns)
        stamp = None
        for topic, idx, ch in self._poses:
            x, y, th = (float(row[i]) for i in idx)
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                continue
            stamp = stamp or _stamp(ns)
            q = yaw(th)
            ch.log(PoseInFrame(timestamp=stamp, frame_id=WORLD, pose=Pose(
                position=Vector3(x=x, y=y, z=0.0), orientation=q)), log_time=ns)
            if topic == "/pose" and self._tf is not None:
                self._tf.log(FrameTransform(timestamp=stamp, parent_frame_id=WORLD,
                                            child_frame_id=BASE,
                                            translation=Vector3(x=x, y=y, z=0.0), rotation=q),
                             log_time=ns)
        if self._scene_ch is not None and (self._next_scene is None or ns >= self._next_scene):
            self._scene_ch.log(self.scene.update(_stamp(ns)), log_time=ns)
            self._next_scene = ns + round(SCENE_EVERY_S * 1e9)

    def close(self) -> None:
        """Finish the MCAP file (index, summary) and take the channels off the live view."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        for ch in self._channels:
            ch.close()
        self._channels = []
