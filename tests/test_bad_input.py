"""Bad input everywhere, generated (hypothesis): every verb and entry point answers it with
its documented exit status and one ``omnimpc: error:`` line, never a traceback, never NaN
in its output, and still answers the valid input around it; nothing is left half-written.
"""

import contextlib
import io
import json
import math
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from omnimpc import TABLE_I
from omnimpc.cli import main
from omnimpc.discretize import discretize
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp
from omnimpc.params import RANGES, dump_params

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
EXIT_STATUSES = {0, 1, 2, 3}


def cli(argv, stdin_bytes=None):
    """(exit status, stdout, stderr) of ``omnimpc argv`` run in-process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def strict_json(text):
    """json.loads that refuses NaN and Infinity (they are not JSON)."""
    def no(c):
        raise ValueError(f"non-JSON constant {c}")
    return json.loads(text, parse_constant=no)


def check_error_output(code, err):
    assert code in EXIT_STATUSES, code
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("omnimpc: error:")]
    if code not in (0,):
        assert len(errors) == 1, err
    assert all(len(ln) < 700 for ln in errors)  # long values are shortened


NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10**30, max_value=10**30).map(str),
    st.text(max_size=12),
    st.sampled_from(["-1", "0", "1e400", "nan", "-inf", "1" * 500, "", "0x10", "1e-300"]),
)
OPTIONS = [
    (["run", "--port", "/nonexistent/tty", "--duration"], None),
    (["run", "--port", "/nonexistent/tty", "--settle"], None),
    (["run", "--port", "/nonexistent/tty", "--connect-timeout"], None),
    (["run", "--port", "/nonexistent/tty", "--link-loss"], None),
    (["link-test", "--port", "/nonexistent/tty", "--timeout"], None),
    (["link-test", "--port", "/nonexistent/tty", "--count"], None),
    (["robot-sim", "--port", "/nonexistent/tty", "--watchdog"], None),
    (["model", "--json", "--ts"], "json"),
    (["solve", "--input", "/nonexistent.jsonl", "--hp"], None),
    (["identify", "plan", "--levels"], None),
]


@SETTINGS
@given(which=st.sampled_from(range(len(OPTIONS))), value=NUMBERS)
def test_every_option_value(which, value):
    argv, kind = OPTIONS[which]
    code, out, err = cli([*argv, value])
    check_error_output(code, err)
    if code == 0 and kind == "json":
        obj = strict_json(out)  # valid JSON, finite numbers only
        assert all(math.isfinite(v) for row in obj["Ad"] for v in row)


FIELDS = list(RANGES)


@SETTINGS
@given(field=st.sampled_from(FIELDS),
       value=st.one_of(st.floats(allow_nan=False), st.integers(-10**400, 10**400),
                       st.text(max_size=8).map(lambda s: json.dumps(s)),
                       st.just("[1, 2]"), st.just("{}")),
       garbage=st.binary(max_size=8))
def test_parameter_files(tmp_path_factory, field, value, garbage):
    text = dump_params(TABLE_I)
    lines = [f"{field} = {value}" if ln.split("=")[0].strip() == field else ln
             for ln in text.splitlines()]
    f = tmp_path_factory.mktemp("p") / "robot.toml"
    f.write_bytes(("\n".join(lines) + "\n").encode() + garbage)
    code, out, err = cli(["model", "--json", "--params", str(f)])
    check_error_output(code, err)
    if code == 0:
        obj = strict_json(out)
        for key in ("A", "Ad", "Bd", "Kd"):
            assert np.all(np.isfinite(obj[key])), key
    else:
        assert code == 1


def valid_request(rng):
    return json.dumps({"x": rng.uniform(-1, 1, 3).tolist(),
                       "ref": rng.uniform(-1, 1, (3, 3)).tolist()}).encode()


BAD_LINES = st.one_of(
    st.binary(min_size=1, max_size=60).filter(lambda b: b"\n" not in b and b"\r" not in b),
    st.sampled_from([
        b'{"x": [1' + b"0" * 450 + b', 0, 0], "ref": [[0,0,0],[0,0,0],[0,0,0]]}',  # overflow
        b'{"x": [' + b"1" * 5000 + b', 0, 0]}',                                      # 5000 digits
        b"[" * 2000 + b"]" * 2000,                                                   # deep
        b'{"x": [0, 0, 0], "ref": [[0,0,0],[0,0,0],[0,0,0]], "\xff": 1}',            # bad UTF-8
        b'{"x": [NaN, 0, 0], "ref": [[0,0,0],[0,0,0],[0,0,0]]}',
        b'{"x": ' + json.dumps(list(range(200000))).encode() + b', "ref": 1}',       # huge value
        b'{"x": [0, 0], "ref": []}', b"null", b'"x"', b"{}",
    ]),
)


@SETTINGS
@given(lines=st.lists(st.tuples(st.booleans(), BAD_LINES), min_size=1, max_size=6),
       seed=st.integers(0, 1000))
def test_solve_answers_every_line(tmp_path_factory, lines, seed):
    rng = np.random.default_rng(seed)
    raw = [valid_request(rng) if good else bad for good, bad in lines]
    f = tmp_path_factory.mktemp("s") / "req.jsonl"
    f.write_bytes(b"\n".join(raw) + b"\n")
    code, out, err = cli(["solve", "--input", str(f)])
    assert "Traceback" not in err and code in (0, 1)
    answered = [strict_json(ln) for ln in out.splitlines()]
    expected = [r for r in raw if r.strip()]
    assert len(answered) == len(expected)
    for answer in answered:
        if "error" in answer:
            assert len(answer["error"]) < 700
        else:
            assert all(math.isfinite(v) and abs(v) <= 6.0 for v in answer["u"])
    goods = sum(good for good, _ in lines)
    assert sum("u" in a for a in answered) >= goods  # every valid line is answered
    assert (code == 1) == any("error" in a for a in answered)


def test_a_line_too_long_is_skipped_with_bounded_memory(tmp_path):
    f = tmp_path / "long.jsonl"
    good = valid_request(np.random.default_rng(1))
    with open(f, "wb") as fh:
        fh.write(good + b"\n" + b'{"x": [' + b"1, " * 1_500_000 + b"1]}\n" + good + b"\n")
    code, out, err = cli(["solve", "--input", str(f)])
    answers = [strict_json(ln) for ln in out.splitlines()]
    assert code == 1 and len(answers) == 3
    assert "u" in answers[0] and "u" in answers[2] and "longer than" in answers[1]["error"]
    assert answers[0]["u"] == answers[2]["u"]  # lines are independent: same line, same answer


def test_solve_sequence_carries_the_plan_only_when_asked(tmp_path):
    # a line whose solve is refused (x out of range) falls back: on a zero plan alone, on
    # the previous line's plan with --sequence
    good = json.dumps({"x": [0.0, 0.0, 0.0], "ref": [[0.5, 0.0, 0.0]] * 3})
    bad = json.dumps({"x": [1e9, 0.0, 0.0], "ref": [[0.5, 0.0, 0.0]] * 3})
    f = tmp_path / "seq.jsonl"
    f.write_text(good + "\n" + bad + "\n")
    alone = [strict_json(ln) for ln in cli(["solve", "--input", str(f)])[1].splitlines()]
    seq = [strict_json(ln) for ln in
           cli(["solve", "--input", str(f), "--sequence"])[1].splitlines()]
    assert alone[1]["fallback"] and seq[1]["fallback"]
    assert alone[1]["u"] == [0.0, 0.0, 0.0]
    ctrl = MPCComp(discretize(continuous_model(TABLE_I)))
    ctrl.step([0.0, 0.0, 0.0], [[0.5, 0.0, 0.0]] * 3)
    assert seq[1]["u"] == pytest.approx(ctrl.plan()[1].tolist(), abs=1e-12)  # shifted plan


CTRL = MPCComp(discretize(continuous_model(TABLE_I)))
REAL_DTYPES = st.sampled_from(["<f8", ">f8", "<f4", ">f4", "<f2", "<i8", ">i4", "<i2", "u1",
                               "<u4", "?"])


@SETTINGS
@given(dt=REAL_DTYPES, order=st.sampled_from(["C", "F", "strided"]),
       x=hnp.arrays(np.float64, 3, elements=st.floats(-2, 2)),
       xbar=hnp.arrays(np.float64, (3, 3), elements=st.floats(-2, 2)))
def test_step_takes_any_real_array(dt, order, x, xbar):
    want = CTRL.step(np.asarray(x, dtype=dt).astype(float), np.asarray(xbar, dtype=dt)
                     .astype(float))
    xs = np.asarray(x, dtype=dt)
    xb = np.asarray(xbar, dtype=dt)
    if order == "F":
        xb = np.asfortranarray(xb)
    elif order == "strided":
        big = np.zeros((3, 6), dtype=dt)
        big[:, ::2] = xb
        xb = big[:, ::2]
        xs = np.repeat(xs, 2)[::2]
    CTRL.reset()
    got = CTRL.step(xs, xb)
    CTRL.reset()
    assert got.u == want.u and got.status == want.status
    out = np.empty(3)
    assert CTRL.step_into(out, xs, xb) == want.status
    CTRL.reset()


@pytest.mark.parametrize("bad", [["a", "b", "c"], np.array([1j, 0, 0]), [object()] * 3,
                                 np.array(["1", "2", "3"])])
def test_step_refuses_what_is_not_a_number_naming_the_argument(bad):
    with pytest.raises(TypeError, match="^x"):
        CTRL.step(bad, np.zeros((3, 3)))
    with pytest.raises(TypeError, match="^xbar"):
        CTRL.step(np.zeros(3), [bad] * 3)


class Yielding(float):
    """A number whose conversion lets other threads run (as any Python __float__ may)."""

    def __float__(self):
        time.sleep(0)
        return float.__float__(self)


def test_threads_sharing_a_controller_get_their_own_answers():
    ctrl = MPCComp(discretize(continuous_model(TABLE_I)))
    rng = np.random.default_rng(3)
    cases = [(rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, (3, 3))) for _ in range(40)]
    ref = MPCComp(discretize(continuous_model(TABLE_I)))
    want = []
    for x, xbar in cases:
        ref.reset()
        want.append(ref.step(x, xbar).u)
    wrong = []

    def worker(i):
        x, xbar = cases[i]
        for _ in range(25):
            got = ctrl.step([Yielding(v) for v in x],
                            [[Yielding(v) for v in row] for row in xbar])
            # the fallback plan is shared; a solved step depends on its own inputs only
            if got.status == 0 and got.u != pytest.approx(want[i], abs=1e-12):
                wrong.append(i)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(len(cases))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wrong == []


def test_outputs_are_checked_before_the_work(tmp_path):
    afile = tmp_path / "a-file"
    afile.write_text("keep me")
    code, _, err = cli(["reproduce", "fig2", "--out", str(afile)])
    check_error_output(code, err)
    assert code == 1 and "not a directory" in err and afile.read_text() == "keep me"
    # identify fit: an impossible --plot is refused before the TOML is written
    plan = tmp_path / "plan.csv"
    assert cli(["identify", "plan", "--out", str(plan), "--levels", "2", "--axes", "v"])[0] == 0
    out = tmp_path / "robot.toml"
    code, _, err = cli(["identify", "fit", str(plan), "--out", str(out), "--plot",
                        str(afile / "plots")])
    check_error_output(code, err)
    assert code == 1 and not out.exists()
    code, _, err = cli(["run", "--port", "/nonexistent", "--log", str(tmp_path)])
    assert code == 1 and "is a directory" in err


def test_logs_with_short_rows_name_the_line(tmp_path):
    from omnimpc.log import COLUMNS

    row = ",".join(["0"] * len(COLUMNS))
    f = tmp_path / "log.csv"
    f.write_text(",".join(COLUMNS) + "\n" + row + "\n" + "0,1\n" + row + "\n")
    code, _, err = cli(["identify", "fit", str(f)])
    check_error_output(code, err)
    assert code == 1 and ":3:" in err and "2 values" in err


# ---- step_into's output buffer: its dtype (kind, byte order) is checked, not its item size
def _writable(dtype, n=3):
    return np.zeros(n, dtype=dtype)


@pytest.mark.parametrize("out", [
    _writable(object), _writable(np.int64), _writable(np.uint64), _writable(">f8"),
    _writable(np.complex64), _writable("M8[s]"), _writable("m8[ms]"), _writable(np.float32),
    np.zeros(6)[::2], np.zeros(4), np.zeros((3, 1)).T.copy()[:, :2], bytearray(24),
    memoryview(np.zeros(3)).toreadonly(), "abc", None, [0.0, 0.0, 0.0],
], ids=lambda o: type(o).__name__ + str(getattr(o, "dtype", "")))
def test_step_into_refuses_every_output_that_is_not_native_float64(out):
    before = out.copy() if isinstance(out, np.ndarray) else None
    with pytest.raises((TypeError, ValueError), match="^out: "):
        CTRL.step_into(out, np.zeros(3), np.zeros((3, 3)))
    if before is not None:  # nothing written (the raw bits of a double are not volts)
        assert (out == before).all()


def test_step_into_refuses_a_read_only_array():
    out = np.zeros(3)
    out.flags.writeable = False
    with pytest.raises(TypeError, match="^out: .*read-only"):
        CTRL.step_into(out, np.zeros(3), np.zeros((3, 3)))
    assert (out == 0).all()


def test_step_into_writes_a_native_float64_buffer_of_any_kind():
    import array

    want = CTRL.step(np.array([0.1, 0.0, 0.0]), np.full((3, 3), 0.3)).u
    for out in (np.empty(3), array.array("d", [0.0] * 3), np.empty((1, 3)), np.empty(3, "=f8")):
        CTRL.reset()
        assert CTRL.step_into(out, np.array([0.1, 0.0, 0.0]), np.full((3, 3), 0.3)) == 0
        assert tuple(np.asarray(out, dtype=float).ravel()) == want


@pytest.mark.parametrize("bad", [{0: 0.1, 1: 0.0, 2: 0.0}, (v for v in (0.1, 0.0, 0.0)),
                                 iter([0.1, 0.0, 0.0]), {0.1, 0.0, 0.2}, "0.1 0 0", b"abc",
                                 None, [10**400, 0, 0], np.array(["0.1", "0", "0"]),
                                 np.zeros(3, "M8[s]"), np.zeros(3, object)],
                         ids=lambda o: type(o).__name__)
def test_step_refuses_mappings_iterators_and_text_as_vectors(bad):
    with pytest.raises(TypeError, match="^x: "):
        CTRL.step(bad, np.zeros((3, 3)))
    with pytest.raises(TypeError, match="^out: |^x: "):
        CTRL.step_into(np.empty(3), bad, np.zeros((3, 3)))
