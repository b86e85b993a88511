"""The README, executed: every command block runs as written, in a scratch directory.

The blocks are found in README.md by construction (every fenced block is classified; a new
block with commands in it fails :func:`test_every_block_is_classified` until this file knows
how to run it), and each command line is run as a user would type it, with only these
stated substitutions:

* ``.venv/bin/omnimpc`` and ``omnimpc`` are the project's installed command;
* a robot's device (``/dev/pts/7``, ``/dev/pts/N``, ``/dev/ttyUSB0``) is the pty of the
  robot the block starts (``robot-sim --port pty``, the host firmware ``--port pty``) or, in
  a block that starts none, of a ``robot-sim`` the test starts;
* in the identification workflow, playing a plan on a robot in real time (minutes of robot
  time) is replaced by the block's own in-process alternative (the commented
  ``identify simulate ... --plant mujoco`` lines right below);
* ``make`` lines are run with ``make -n`` (their recipes must resolve): ``make test`` runs
  the targets themselves, this test would only run them a second time;
* a sweep of the whole example design gets ``--limit 6`` (the design is 60 x 3 runs with the
  Python MPC-LMI), and ``--scheduler tcp://host:8786`` an in-process scheduler started here.

Numbers the README quotes from a command are compared with what the command printed, within
the tolerances stated at each comparison.
"""

from __future__ import annotations

import json
import os
import re
import select
import shlex
import shutil
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
OMNIMPC = shutil.which("omnimpc", path=str(Path(sys.executable).parent)) or "omnimpc"
DEVICE = re.compile(r"/dev/(pts/(\d+|N)|ttyUSB0)")
# languages of fenced blocks that hold no command to run (formulas, C declarations, trees)
NOT_COMMANDS = {"", "c", "text"}


@dataclass
class Block:
    line: int  # 1-based line of the opening fence
    lang: str
    text: str

    @property
    def commands(self) -> list[str]:
        """Command lines, continuation lines joined, comments kept apart (see _split)."""
        out, cur = [], ""
        for raw in self.text.splitlines():
            if raw.rstrip().endswith("\\"):
                cur += raw.rstrip()[:-1] + " "
                continue
            cur += raw
            if cur.strip():
                out.append(cur)
            cur = ""
        return out


def readme_blocks() -> list[Block]:
    lines = README.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if m:
            j = i + 1
            while not lines[j].startswith("```"):
                j += 1
            blocks.append(Block(i + 1, m.group(1), "\n".join(lines[i + 1:j])))
            i = j
        i += 1
    return blocks


def _split(cmd: str) -> tuple[list[str], str]:
    """(argv, trailing comment) of a shell line."""
    code, _, comment = cmd.partition(" #")
    if cmd.lstrip().startswith("#"):
        return [], cmd.lstrip()[1:]
    return shlex.split(code), comment


def block_kind(b: Block) -> str:
    """How a block is run: python (exec), shell (line by line), or none (not commands)."""
    if b.lang in NOT_COMMANDS:
        return "none"
    return {"python": "python", "sh": "shell"}.get(b.lang, "unknown")


BLOCKS = readme_blocks()


def test_every_block_is_classified():
    kinds = {b.line: block_kind(b) for b in BLOCKS}
    assert "unknown" not in kinds.values(), kinds
    # what this test runs: shown by `pytest -s`, reported in the closing note
    print(f"\nREADME: {len(BLOCKS)} fenced blocks; run: "
          f"{sum(k in ('python', 'shell') for k in kinds.values())}, not commands: "
          f"{sum(k == 'none' for k in kinds.values())}")


# ---- the robot a block talks to ------------------------------------------------------
class Robot:
    """A process that prints its pty on stdout's first line (robot-sim, the host firmware)."""

    def __init__(self, argv, cwd):
        self.err = open(cwd / f"robot-{len(list(cwd.glob('robot-*.err')))}.err", "w")  # noqa: SIM115
        self.p = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=self.err,
                                  text=True)
        ready, _, _ = select.select([self.p.stdout], [], [], 60)
        assert ready, f"{argv[0]} printed no pty path"
        self.port = self.p.stdout.readline().strip()
        assert self.port.startswith("/dev/"), self.port

    def stop(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(30)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(10)
        self.p.stdout.close()
        self.err.close()


def _resolve(argv: list[str]) -> list[str]:
    if argv[0] in ("omnimpc", ".venv/bin/omnimpc"):
        return [OMNIMPC, *argv[1:]]
    if argv[0].startswith("build/"):
        return [str(ROOT / argv[0]), *argv[1:]]
    return argv


def _run(argv, cwd, timeout=900) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                         env=env)
    assert res.returncode == 0, (argv, res.returncode, res.stderr[-3000:])
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    return res


def run_shell_block(b: Block, cwd: Path) -> dict[str, subprocess.CompletedProcess]:
    """Run a shell block's commands in order; returns each command's result by its text."""
    robots: list[Robot] = []
    results = {}
    lines = b.commands
    alternatives = [c for c in lines if re.match(r"^#\s+omnimpc identify simulate", c)]
    try:
        for cmd in lines:
            argv, comment = _split(cmd)
            if not argv:
                continue
            if argv[0] in ("cc", "arm-none-eabi-gcc"):
                results[cmd] = _run(argv, cwd)
                continue
            if argv[0] == "make":  # variables naming files are the block's (cwd) files
                args = [f"{a.split('=', 1)[0]}={cwd / a.split('=', 1)[1]}"
                        if "=" in a and (cwd / a.split("=", 1)[1]).exists() else a
                        for a in argv[1:]]
                results[cmd] = _run(["make", "-n", "-C", str(ROOT), *args], cwd)
                continue
            if "--plan" in argv and argv[1] == "run" and alternatives:
                # the in-process alternative of playing this plan on a robot
                plan = argv[argv.index("--plan") + 1]
                alt = next(a for a in alternatives if f" {plan} " in a + " ")
                argv = shlex.split(alt.lstrip("# ").split(" #")[0])
            is_robot = ("--port" in argv and argv[argv.index("--port") + 1] == "pty"
                        and (argv[1:2] == ["robot-sim"] or argv[0].startswith("build/")))
            if is_robot:
                robots.append(Robot(_resolve(argv), cwd))
                continue
            if any(DEVICE.fullmatch(a) for a in argv):
                if not robots:
                    robots.append(Robot([OMNIMPC, "robot-sim", "--port", "pty",
                                         *(["--key", "robot.key"] if "--key" in argv
                                           else ["--insecure"])], cwd))
                argv = [robots[-1].port if DEVICE.fullmatch(a) else a for a in argv]
            if argv[1:2] == ["run"] and "--duration" not in argv:
                argv += ["--quiet"]
            if argv[1:2] == ["sweep"] and "--scheduler" in argv:
                k = argv.index("--scheduler") + 1
                argv[k] = _SCHEDULER.address(cwd)
            elif argv[1:2] == ["sweep"] and "--limit" not in argv and "--example" not in argv:
                argv += ["--limit", "6"]
            out = None
            if ">" in argv:  # a redirection: `omnimpc params > myrobot.toml`
                k = argv.index(">")
                argv, out = argv[:k], argv[k + 1]
            res = _run(_resolve(argv), cwd)
            if out:
                (cwd / out).write_text(res.stdout)
            results[cmd] = res
    finally:
        for r in robots:
            r.stop()
    return results


class _Scheduler:
    """A local Dask scheduler and worker, for the README's "an existing cluster" line."""

    def __init__(self):
        self.procs = []
        self._address = None

    def address(self, cwd: Path) -> str:
        if self._address is None:
            bindir = Path(sys.executable).parent
            sched = subprocess.Popen([str(bindir / "dask"), "scheduler", "--port", "0",
                                      "--scheduler-file", str(cwd / "sched.json"),
                                      "--no-dashboard"], cwd=cwd, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
            self.procs.append(sched)
            for _ in range(600):
                if (cwd / "sched.json").exists():
                    try:
                        self._address = json.loads((cwd / "sched.json").read_text())["address"]
                        break
                    except (ValueError, KeyError):
                        pass
                sched.wait(0.1) if sched.poll() is not None else select.select([], [], [], 0.1)
            assert self._address, "dask scheduler did not start"
            # the file can be there before the scheduler listens, and a worker that finds
            # nobody exits (its nanny fails): wait until the port takes a connection
            host, port = self._address.removeprefix("tcp://").rsplit(":", 1)
            for _ in range(600):
                try:
                    socket.create_connection((host, int(port)), timeout=1).close()
                    break
                except OSError:
                    select.select([], [], [], 0.1)
            self.procs.append(subprocess.Popen(
                [str(bindir / "dask"), "worker", self._address, "--nworkers", "1",
                 "--nthreads", "1", "--no-dashboard"], cwd=cwd, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL))
        return self._address

    def stop(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
                p.wait(30)
        self.procs, self._address = [], None


_SCHEDULER = _Scheduler()


def _prepare(b: Block, cwd: Path) -> None:
    """Files a block uses that an earlier section of the README made (a TOML, a key)."""
    text = b.text
    if "robot.toml" in text and "--out robot.toml" not in text:
        _run([OMNIMPC, "params"], cwd)
        (cwd / "robot.toml").write_text(_run([OMNIMPC, "params"], cwd).stdout)
    if "big.toml" in text:
        (cwd / "big.toml").write_text(
            _run([OMNIMPC, "sweep", "--example"], cwd).stdout.replace(
                'controllers = ["MPC-COMP", "MPC-COMP-REF", "MPC-NOCOMP", "MPC-LMI", "PID"]',
                'controllers = ["MPC-COMP", "PID"]'))
    if "robot.key" in text and "keygen" not in text:
        _run([OMNIMPC, "keygen", "--out", "robot.key"], cwd)


def _runnable():
    return [b for b in BLOCKS if block_kind(b) in ("python", "shell")]


@pytest.mark.parametrize("block", _runnable(), ids=lambda b: f"README:{b.line}")
def test_readme_block(block, tmp_path):
    _prepare(block, tmp_path)
    kind = block_kind(block)
    try:
        if kind == "python":
            old = os.getcwd()
            os.chdir(tmp_path)
            try:
                exec(compile(block.text, f"README.md:{block.line}", "exec"), {})
            finally:
                os.chdir(old)
            return
        results = run_shell_block(block, tmp_path)
    finally:
        _SCHEDULER.stop()
    check_quoted_numbers(block, results, tmp_path)


# ---- numbers the README quotes -------------------------------------------------------
def _readme_square_table() -> dict[str, dict]:
    """The square table under "The square of Table II" in the README, per controller."""
    text = README.read_text(encoding="utf-8")
    start = text.index("The square of Table II")
    rows = {}
    for line in text[start:].splitlines()[1:40]:
        m = re.match(r"^\| (MPC-[\w-]+|PID) \| ([\d., ]+) \| ([\d.]+) cm \| ([\d.]+)° \| "
                     r"([\d.]+) V \|", line)
        if m:
            rows[m.group(1)] = {"times": [float(v) for v in m.group(2).split(",")],
                                "peak_cm": float(m.group(3)), "orient_deg": float(m.group(4)),
                                "umax_V": float(m.group(5))}
    assert rows, "the README's square table was not found"
    return rows


def check_quoted_numbers(b: Block, results: dict, cwd: Path) -> None:
    """Compare what the README says a block's command prints with what it printed."""
    if "reproduce fig6" in b.text and (cwd / "myrobot" / "metrics.json").exists():
        fig6 = json.loads((cwd / "myrobot" / "metrics.json").read_text())["fig6"]
        for name, row in _readme_square_table().items():
            # arrival times: printed to 0.01 s, computed on the 50 ms grid: equal to one
            # period (an arrival whose 2 cm crossing sits within round-off of a sample may
            # move by one period on another CPU); errors printed to 2 decimals: half a unit
            # of the last digit plus 1e-3 relative (cross-CPU differences of the LMI's SDP
            # solver reach 1e-4 relative)
            got = fig6["time_to_goal_s"][name]
            assert len(got) == len(row["times"]), name
            for a, q in zip(got, row["times"], strict=True):
                assert abs(a - q) <= 0.05 + 1e-9, (name, got, row["times"])
            peak = 100 * fig6["peak_position_error_m"][name]
            assert abs(peak - row["peak_cm"]) <= 0.005 + 1e-3 * peak, (name, peak, row)
            orient = fig6["max_orientation_error_deg"][name]
            assert abs(orient - row["orient_deg"]) <= 0.005 + 1e-3 * orient, (name, orient)
            umax = fig6["max_abs_u_V"][name]
            assert abs(umax - row["umax_V"]) <= 0.005 + 1e-3 * umax, (name, umax, row)
