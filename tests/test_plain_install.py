"""A plain ``pip install .`` (no extras): every verb succeeds or says, in one line, which extra.

The package is installed for real into a fresh venv (the versions of constraints.txt, the C
extension built into a scratch directory), so an import of an extra at module level, a
traceback for a missing one or a figure that stops at the first controller it cannot build
is caught as a user would meet it.  The extras' modules must then be absent from that venv:
checked first, so the test cannot pass by accident on a machine where they leak in.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from omnimpc.errors import EXTRAS

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / "constraints.txt"


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """(omnimpc executable, python) of a venv with ``pip install .`` and nothing else."""
    where = tmp_path_factory.mktemp("plain")
    venv.create(where / "venv", with_pip=True)
    py = where / "venv" / "bin" / "python"
    env = dict(os.environ, PIP_CONSTRAINT=str(CONSTRAINTS))
    env.pop("PYTHONPATH", None)
    out = subprocess.run(
        [str(py), "-m", "pip", "install", "-q", f"--config-settings=build-dir={where / 'build'}",
         str(ROOT)], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return where / "venv" / "bin" / "omnimpc", py


def _run(exe, *args, cwd, timeout=300):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def _one_line_extra(res, extra):
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1, (res.returncode, res.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert lines[0].startswith("omnimpc: error: ")
    assert f"pip install 'omnimpc[{extra}]'" in lines[0], lines[0]


def test_no_extra_is_installed(plain):
    _, py = plain
    mods = [m for ms in EXTRAS.values() for m in ms]
    code = ("import importlib.util, json, sys; print(json.dumps([m for m in sys.argv[1:] "
            "if importlib.util.find_spec(m)]))")
    out = subprocess.run([str(py), "-c", code, *mods], capture_output=True, text=True,
                         timeout=120)
    assert json.loads(out.stdout) == []


def test_model_verbs(plain, tmp_path):
    exe, _ = plain
    for args in (["params"], ["model", "--json"], ["identify", "plan", "--out", "plan.csv"],
                 ["identify", "simulate", "plan.csv", "--out", "log.csv"],
                 ["identify", "fit", "log.csv", "--out", "robot.toml"],
                 ["identify", "probe", "--out", "probe.csv"],
                 ["keygen", "--out", "robot.key"], ["export", "--out", "export"],
                 ["sweep", "--example"]):
        res = _run(exe, *args, cwd=tmp_path)
        assert res.returncode == 0, (args, res.stderr[-2000:])
        assert "Traceback" not in res.stderr
    (tmp_path / "in.jsonl").write_text(json.dumps({"x": [0.1, 0, 0],
                                                   "ref": [[0.3, 0, 0]] * 3}) + "\n")
    res = _run(exe, "solve", "--input", "in.jsonl", cwd=tmp_path)
    assert res.returncode == 0 and json.loads(res.stdout)["status"] == "solved", res.stderr


def test_figures_run_what_they_can_and_say_what_they_skipped(plain, tmp_path):
    exe, _ = plain
    res = _run(exe, "reproduce", "fig6", "--out", "f6", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    report = (tmp_path / "f6" / "report.md").read_text()
    assert "MPC-LMI needs the optional extra [lmi]: pip install 'omnimpc[lmi]'; skipped" in report
    assert (tmp_path / "f6" / "fig6a_trajectory.png").stat().st_size > 0
    assert (tmp_path / "f6" / "fig6_MPC-COMP.csv").exists()
    assert not (tmp_path / "f6" / "fig6_MPC-LMI.csv").exists()


@pytest.mark.parametrize(("args", "extra"), [
    (["compare", "--controllers", "MPC-COMP,MPC-LMI", "--experiment", "square", "--out", "c"],
     "lmi"),
    (["compare", "--controllers", "MPC-COMP", "--experiment", "square", "--plant", "mujoco",
      "--out", "m"], "mujoco"),
    (["reproduce", "fig6", "--plant", "mujoco", "--out", "r"], "mujoco"),
    (["identify", "simulate", "plan.csv", "--plant", "mujoco", "--out", "mlog.csv"], "mujoco"),
    (["robot-sim", "--port", "pty", "--plant", "mujoco", "--duration", "1"], "mujoco"),
    (["sweep", "sweep.toml", "--out", "s"], "sweep"),
])
def test_a_missing_extra_is_one_line(plain, tmp_path, args, extra):
    exe, _ = plain
    assert _run(exe, "identify", "plan", "--out", "plan.csv", cwd=tmp_path).returncode == 0
    example = _run(exe, "sweep", "--example", cwd=tmp_path)
    (tmp_path / "sweep.toml").write_text(example.stdout)
    _one_line_extra(_run(exe, *args, cwd=tmp_path), extra)


def test_the_link_verbs_on_a_plain_install(plain, tmp_path):
    exe, _ = plain
    assert _run(exe, "keygen", "--out", "robot.key", cwd=tmp_path).returncode == 0
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    sim = subprocess.Popen([str(exe), "robot-sim", "--port", "pty", "--key", "robot.key",
                            "--duration", "120"], cwd=tmp_path, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=env)
    try:
        ready, _, _ = select.select([sim.stdout], [], [], 60)
        assert ready, "robot-sim printed no pty path"
        port = sim.stdout.readline().strip()
        res = _run(exe, "link-test", "--port", port, "--key", "robot.key", "--count", "5",
                   cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-2000:]
        res = _run(exe, "run", "--port", port, "--key", "robot.key", "--trajectory", "square",
                   "--quiet", "--summary", "run.json", "--link-loss", "40", cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-2000:]
        assert json.loads((tmp_path / "run.json").read_text())["completed"] is True
    finally:
        if sim.poll() is None:
            sim.send_signal(signal.SIGTERM)
            sim.wait(30)
        sim.stdout.close()
        sim.stderr.close()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
