"""MCAP logs and the Foxglove live server (omnimpc.viz): the MCAP read back with the ``mcap``
reader equals the CSV written beside it, row by row; conversions lose nothing; a real
WebSocket client receives every period of ``run --live`` against ``robot-sim``.

Robot time only: periods are counted by the logs' t_s (k T_s), never on a wall clock.
"""

import base64
import csv
import json
import math
import re
import select
import subprocess
import sys
import threading
import time

import pytest
from mcap.reader import make_reader

from foxglove_client import collect, protobuf_class
from linkkit import stop_process
from omnimpc import TABLE_I
from omnimpc.cli import main
from omnimpc.controllers import make_controller
from omnimpc.experiments.setup import robot
from omnimpc.guidance import TABLE_II, GoalGuidance
from omnimpc.log import FAULT_SCHEMA, RUN_SCHEMA, CsvLog, LogTarget, format_cell
from omnimpc.loop import run_closed_loop
from omnimpc.viz.convert import read_table, same_rows, write_table
from omnimpc.viz.scene import scene_of

T = TABLE_I.T_s
PY = [sys.executable, "-m", "omnimpc.cli"]


def csv_text(path):
    """Header and rows of a CSV as the text cells written."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def mcap_messages(path, topic):
    """(schema, channel, [(log_time, publish_time, data)]) of one topic."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        out, schema, channel = [], None, None
        for s, c, m in reader.iter_messages(topics=[topic], log_time_order=False):
            schema, channel = s, c
            out.append((m.log_time, m.publish_time, m.data))
        return schema, channel, out, list(reader.iter_metadata())


def as_written(v):
    """A JSON value as the CSV writer writes the run's value (null: NaN)."""
    return str(format_cell(math.nan if v is None else v))


def assert_rows_equal_csv(header, rows, messages, t_col):
    """Each message is the CSV row of the same index, every value printed as the CSV prints
    it (text equality: pinned arithmetic, no tolerance), stamped with the row's time."""
    assert len(messages) == len(rows)
    for (log_time, publish_time, data), row in zip(messages, rows, strict=True):
        d = json.loads(data)
        assert list(d) == header
        assert [as_written(d[k]) for k in header] == row
        # the run's own time: t [s] -> ns, as log and publish time
        assert log_time == publish_time == round(float(row[header.index(t_col)]) * 1e9)


@pytest.fixture(scope="module")
def square(tmp_path_factory):
    """4 s of the square in simulation, logged to CSV and MCAP at once."""
    d = tmp_path_factory.mktemp("square")
    g = GoalGuidance(TABLE_II)
    meta = {"params": {"T_s": T}, "controller": "MPC-COMP"}
    target = LogTarget(csv=d / "sq.csv", mcap=d / "sq.mcap", meta=meta,
                       scene=scene_of(g, TABLE_I))
    run_closed_loop(make_controller("MPC-COMP", TABLE_I), g, robot(TABLE_I), 4.0,
                    log_path=target, stop_when_done=False)
    return d


def test_mcap_of_the_square_reads_back_equal_to_its_csv(square):
    header, rows = csv_text(square / "sq.csv")
    schema, channel, msgs, metadata = mcap_messages(square / "sq.mcap", "/run")
    assert len(rows) == round(4.0 / T)
    assert_rows_equal_csv(header, rows, msgs, "t_s")
    # the schema is the declared table: every column with its unit and meaning
    props = json.loads(schema.data)["properties"]
    assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
    for c in RUN_SCHEMA:
        assert props[c.name]["description"] == (f"[{c.unit}] " if c.unit else "") + c.doc
    (meta,) = [m for m in metadata if m.name == "omnimpc"]
    assert json.loads(meta.metadata["params"]) == {"T_s": T}
    assert meta.metadata["controller"] == "MPC-COMP"


def test_pose_is_a_frame_transform_and_a_pose_in_world(square):
    _, _, table, _ = mcap_messages(square / "sq.mcap", "/run")
    rows = [json.loads(d) for _, _, d in table]
    for topic, name in (("/tf", "foxglove.FrameTransform"), ("/pose", "foxglove.PoseInFrame")):
        schema, _, msgs, _ = mcap_messages(square / "sq.mcap", topic)
        assert schema.name == name and schema.encoding == "protobuf"
        cls = protobuf_class({"schema": base64.b64encode(schema.data), "schemaName": name})
        assert len(msgs) == len(rows)
        for (log_time, _, data), row in zip(msgs, rows, strict=True):
            m = cls.FromString(data)
            assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == log_time
            if topic == "/tf":
                assert (m.parent_frame_id, m.child_frame_id) == ("world", "base_link")
                p, q = m.translation, m.rotation
            else:
                assert m.frame_id == "world"
                p, q = m.pose.position, m.pose.orientation
            assert (p.x, p.y, p.z) == (row["x_m"], row["y_m"], 0.0)  # doubles passed through
            # yaw only; 2 atan2(z, w) is theta to a few ulps (one sin, cos and atan2 each
            # within an ulp or two; 1e-12 rad is far above that, far below any pose error)
            assert q.x == q.y == 0.0
            assert abs(2 * math.atan2(q.z, q.w) - math.remainder(row["theta_rad"], 2 * math.pi)
                       ) < 1e-12


def test_scene_has_the_goals_and_comes_every_second(square):
    schema, _, msgs, _ = mcap_messages(square / "sq.mcap", "/scene")
    assert schema.name == "foxglove.SceneUpdate"
    cls = protobuf_class({"schema": base64.b64encode(schema.data), "schemaName": schema.name})
    assert [t for t, _, _ in msgs] == [k * 10**9 for k in range(4)]
    ents = {e.id: e for e in cls.FromString(msgs[0][2]).entities}
    goals = [(s.pose.position.x, s.pose.position.y) for s in ents["goals"].spheres]
    assert goals == [(g.x, g.y) for g in TABLE_II]
    assert ents["robot"].frame_id == "base_link" and ents["robot"].frame_locked


def test_round_trips_between_csv_mcap_and_parquet_lose_nothing(square, tmp_path):
    for start in ("sq.csv", "sq.mcap"):
        src = read_table(square / start)
        for a, b in (("mcap", "csv"), ("parquet", "csv"), ("csv", "parquet"), ("parquet", "mcap"),
                     ("mcap", "parquet")):
            t1 = read_table(write_table(src, tmp_path / f"1.{a}"))
            t2 = read_table(write_table(t1, tmp_path / f"2.{b}"))
            assert same_rows(src, t1) and same_rows(src, t2), (start, a, b)
            if start == "sq.mcap" and "csv" not in (a, b):
                assert t2.meta == src.meta  # the metadata record survives MCAP <-> Parquet
    # a CSV made from the CSV through MCAP reads back to the same floats (omnimpc's reader)
    from omnimpc.log import read_log

    write_table(read_table(write_table(read_table(square / "sq.csv"), tmp_path / "3.mcap")),
                tmp_path / "3.csv")
    a, b = read_log(square / "sq.csv"), read_log(tmp_path / "3.csv")
    assert list(a) == list(b)
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k


def test_text_nan_inf_and_signed_zero_survive_every_format(tmp_path):
    rows = [(0.5, 3, "COMMAND", "drop", ""), (1.25, 4, "STATUS", "corrupt", 17),
            (math.inf, -1, "STATUS", "delay", -0.0), (math.nan, 2**40, "POSE", "drop_rx", 1e-300)]
    with CsvLog(LogTarget(csv=tmp_path / "f.csv", mcap=tmp_path / "f.mcap"),
                columns=FAULT_SCHEMA, keep=False) as log:
        for r in rows:
            log.write(r)
    for fmt in ("csv", "mcap"):
        src = read_table(tmp_path / f"f.{fmt}")
        assert src.name == "faults"
        for to in ("csv", "mcap", "parquet"):
            assert same_rows(src, read_table(write_table(src, tmp_path / f"g_{fmt}.{to}")))
    m = read_table(tmp_path / "f.mcap")
    assert [r[2] for r in m.rows] == ["COMMAND", "STATUS", "STATUS", "POSE"]
    assert m.rows[2][0] == math.inf and math.isnan(m.rows[3][0])
    assert m.rows[2][4] == 0.0 and math.copysign(1, m.rows[2][4]) == -1


def test_an_mcap_cut_short_reads_back_up_to_the_cut(tmp_path):
    """A writer killed mid-run leaves no index: the rows of every complete chunk before the
    cut are read, in order, each equal to its CSV row; a warning says it was cut."""
    g = GoalGuidance(TABLE_II)
    run_closed_loop(make_controller("MPC-COMP", TABLE_I), g, robot(TABLE_I), 8.0,
                    log_path=LogTarget(csv=tmp_path / "a.csv", mcap=tmp_path / "a.mcap"),
                    stop_when_done=False)
    data = (tmp_path / "a.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:len(data) * 2 // 3])
    with pytest.warns(UserWarning, match="cut short"):
        cut = read_table(tmp_path / "cut.mcap")
    full = read_table(tmp_path / "a.mcap")
    assert 0 < len(cut.rows) < len(full.rows)
    assert same_rows(cut, type(full)(full.name, full.columns, full.rows[:len(cut.rows)]))


def test_compare_writes_an_mcap_beside_each_csv(tmp_path):
    assert main(["compare", "--controllers", "PID", "--experiment", "circle", "--mcap",
                 "--out", str(tmp_path)]) == 0
    header, rows = csv_text(tmp_path / "circle_PID.csv")
    _, _, msgs, metadata = mcap_messages(tmp_path / "circle_PID.mcap", "/run")
    assert_rows_equal_csv(header, rows, msgs, "t_s")
    (meta,) = [m for m in metadata if m.name == "omnimpc"]
    assert meta.metadata["verb"] == "compare"
    assert json.loads(meta.metadata["params"])["T_s"] == T


def test_identify_simulate_writes_its_log_as_mcap_by_extension(tmp_path):
    plan = tmp_path / "plan.csv"
    plan.write_text("t_s,u1,u2,u3,segment,axis\n" + "".join(
        f"{k * T:.6f},{2.0 if k < 20 else 0.0},-1,0.5,0,v\n" for k in range(40)))
    assert main(["identify", "simulate", str(plan), "--out", str(tmp_path / "log.mcap"),
                 "--mcap", str(tmp_path / "also.mcap")]) == 1  # --out .mcap and --mcap: no
    assert main(["identify", "simulate", str(plan), "--out", str(tmp_path / "log.csv"),
                 "--mcap", str(tmp_path / "log.mcap")]) == 0
    header, rows = csv_text(tmp_path / "log.csv")
    _, _, msgs, _ = mcap_messages(tmp_path / "log.mcap", "/run")
    assert len(rows) == 40
    assert_rows_equal_csv(header, rows, msgs, "t_s")


def test_log_convert_cli(square, tmp_path, capsys):
    out = tmp_path / "sq.parquet"
    assert main(["log", "convert", str(square / "sq.csv"), "--to", "parquet", "--out",
                 str(out)]) == 0
    assert same_rows(read_table(out), read_table(square / "sq.csv"))
    assert main(["log", "convert", str(out), "--to", "mcap", "--out", str(tmp_path / "x.csv")
                 ]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == f"omnimpc: error: --out {tmp_path / 'x.csv'}: the extension must be .mcap " \
                  "for --to mcap"
    assert main(["log", "convert", str(tmp_path / "none.csv"), "--to", "mcap"]) == 1
    assert "none.csv: no such file" in capsys.readouterr().err


# ---- live: a real client against run --live, robot-sim behind it -----------------------
def _port_of(err_path, proc, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        m = re.search(r"live on ws://127\.0\.0\.1:(\d+)", err_path.read_text())
        if m:
            return int(m.group(1))
        time.sleep(0.05)
    raise AssertionError(f"no live line: {err_path.read_text()[-2000:]}")


def test_live_client_gets_every_period_with_the_csv_values(tmp_path):
    emu_err, run_err = open(tmp_path / "emu.err", "w"), open(tmp_path / "run.err", "w")  # noqa: SIM115
    emu = subprocess.Popen([*PY, "robot-sim", "--port", "pty", "--duration", "120", "--log",
                            str(tmp_path / "emu.csv"), "--mcap", str(tmp_path / "emu.mcap")],
                           stdout=subprocess.PIPE, stderr=emu_err, text=True)
    run = None
    try:
        ready, _, _ = select.select([emu.stdout], [], [], 60)
        assert ready, "robot-sim printed no pty path"
        port = emu.stdout.readline().strip()
        run = subprocess.Popen([*PY, "run", "--port", port, "--controller", "MPC-COMP",
                                "--duration", "20", "--log", str(tmp_path / "run.csv"),
                                "--quiet", "--link-loss", "100", "--live", "127.0.0.1:0"],
                               stdout=subprocess.DEVNULL, stderr=run_err)
        live = _port_of(tmp_path / "run.err", run)
        topics = ("/run", "/tf", "/pose", "/pose_true", "/scene")
        got = collect(f"ws://127.0.0.1:{live}", topics, timeout=180)
        # 1: the square is not done in 20 s; 3: robot-sim starved of the CPU for 5 s on a
        # loaded machine (link lost) -- what the viewer got up to then is checked all the same
        assert run.wait(60) in (0, 1, 3), (tmp_path / "run.err").read_text()[-2000:]
    finally:
        stop_process(emu, emu_err)
        if run is not None:
            stop_process(run, run_err)
    header, rows = csv_text(tmp_path / "run.csv")
    by_t = {row[0]: row for row in rows}
    msgs = got["/run"]
    assert len(msgs) >= 20, (f"only {len(msgs)} periods received",
                             (tmp_path / "run.err").read_text()[-1500:])
    # every period the supervisor logged (a period it skipped under load has no row), in
    # order, none lost: the received rows are the CSV's rows from the first received on
    times = [r[0] for r in rows]
    first = times.index(format_cell(msgs[0][1]["t_s"]))
    assert [format_cell(m["t_s"]) for _, m in msgs] == times[first:first + len(msgs)]
    ks = [round(m["t_s"] / T) for _, m in msgs]
    for log_time, m in msgs:
        row = by_t[format_cell(m["t_s"])]
        assert [as_written(m[k]) for k in header] == row  # pose, voltages, status: all of it
        assert log_time == round(m["t_s"] * 1e9)
    # the pose channels carry the same periods
    for topic in ("/tf", "/pose"):
        times = [t for t, _ in got[topic]]
        assert set(round(t / (T * 1e9)) for t in times) >= set(ks[1:-1]), topic
    tf = {t: m for t, m in got["/tf"]}
    for log_time, m in msgs:
        if log_time in tf:
            row = by_t[format_cell(m["t_s"])]
            assert format_cell(tf[log_time].translation.x) == row[header.index("x_m")]
    assert got["/scene"], "no scene"
    # the emulator's MCAP beside its CSV: the same rows
    eh, erows = csv_text(tmp_path / "emu.csv")
    _, _, emsgs, _ = mcap_messages(tmp_path / "emu.mcap", "/robot")
    assert_rows_equal_csv(eh, erows, emsgs, "t_start_s")


def test_live_address_errors_are_one_line(capsys):
    from omnimpc.errors import InputError
    from omnimpc.viz.live import LiveServer, parse_address

    assert parse_address(None) == ("127.0.0.1", 8765)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address(":0") == ("127.0.0.1", 0)
    with pytest.raises(InputError, match="port 'x' is not a number"):
        parse_address("host:x")
    with LiveServer("127.0.0.1", 0) as a, pytest.raises(InputError, match="cannot listen"):
        LiveServer("127.0.0.1", a.port)


def test_a_live_server_without_clients_costs_no_waiting():
    """Logging rows to a live server nobody reads returns at once: 20 000 rows (1000 s of
    the run) go through even though no client takes any (the SDK drops, never blocks)."""
    from omnimpc.viz.live import LiveServer

    done = threading.Event()
    with LiveServer("127.0.0.1", 0) as srv:
        def write():
            with CsvLog(LogTarget(live=srv), keep=False) as log:
                row = [0.0] * len(RUN_SCHEMA)
                for k in range(20_000):
                    row[0] = k * T
                    log.write(row)
            done.set()
        threading.Thread(target=write, daemon=True).start()
        assert done.wait(600)


def test_layout_panels_read_only_channels_and_columns_the_logs_have():
    """docs/foxglove-layout.json: every panel of the tree is configured and every configured
    panel is placed; every message path is a topic the writer makes and a column of its
    table (omnimpc.log: the run's table with the supervisor's columns)."""
    from pathlib import Path

    from omnimpc.log import SUPERVISOR_COLUMNS, names

    layout = json.loads((Path(__file__).parent.parent / "docs" / "foxglove-layout.json")
                        .read_text())
    cfg = layout["configById"]

    def placed(node):
        if isinstance(node, str):
            yield node
            for tab in cfg[node].get("tabs", ()):
                yield from placed(tab["layout"])
        else:
            yield from placed(node["first"])
            yield from placed(node["second"])

    panels = list(placed(layout["layout"]))
    assert sorted(panels) == sorted(cfg)
    columns = set(names(RUN_SCHEMA)) | set(SUPERVISOR_COLUMNS)
    paths = [p["value"] for c in cfg.values() for p in c.get("paths", ())]
    paths += [c["topicPath"] for c in cfg.values() if "topicPath" in c]
    assert len(paths) > 30
    for p in paths:
        topic, _, field = p.partition(".")
        assert topic == "/run" and (field == "" or field in columns), p
    assert set(cfg["3D!world"]["topics"]) == {"/scene", "/pose", "/pose_true", "/tf"}
