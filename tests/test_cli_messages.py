"""What the CLI and the Makefile tell a user (issue 25 items 4 and 7): defaults stated as
they are, flags named as they are spelt, the counters bring-up asks to check."""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from pathlib import Path

from linkkit import stop_process
from omnimpc.cli import main
from omnimpc.link import codec
from omnimpc.link.transport import SerialTransport

PY = [sys.executable, "-m", "omnimpc.cli"]
ROOT = Path(__file__).resolve().parents[1]


def test_identify_simulate_help_states_the_noise_it_uses(tmp_path, capsys, monkeypatch):
    assert main(["identify", "simulate", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert "(default: model plant 0.02, MuJoCo 0)" in help_text
    # ... and the model plant gets 0.02 rad/s when --noise is left out
    import omnimpc.identify as ident

    seen = {}

    def fake_simulate(plan, plant, target):
        seen["noise"] = plant.config.noise_std

    monkeypatch.setattr(ident, "simulate_plan", fake_simulate)
    plan = tmp_path / "plan.csv"
    assert main(["identify", "plan", "--levels", "2", "--out", str(plan)]) == 0
    assert main(["identify", "simulate", str(plan), "--out", str(tmp_path / "log.csv")]) == 0
    assert seen["noise"] == 0.02


def test_keygen_names_the_flag_that_replaces_a_key(tmp_path, capsys):
    key = tmp_path / "robot.key"
    assert main(["keygen", "--out", str(key)]) == 0
    first = key.read_bytes()
    assert main(["keygen", "--out", str(key)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == f"omnimpc: error: {key}: exists; not replacing a key (--force replaces it)"
    assert "overwrite=True" not in err and key.read_bytes() == first
    assert main(["keygen", "--out", str(key), "--force"]) == 0 and key.read_bytes() != first


def test_link_test_with_a_key_shows_the_robots_session_reject_counters(tmp_path):
    key = tmp_path / "robot.key"
    assert main(["keygen", "--out", str(key)]) == 0
    err = open(tmp_path / "emu.err", "w")  # noqa: SIM115
    emu = subprocess.Popen([*PY, "robot-sim", "--port", "pty", "--duration", "60", "--key",
                            str(key), "--summary", str(tmp_path / "emu.json")],
                           stdout=subprocess.PIPE, stderr=err, text=True)
    try:
        ready, _, _ = select.select([emu.stdout], [], [], 30)
        assert ready, "robot-sim printed no pty path"
        port = emu.stdout.readline().strip()
        # three unsigned PINGs: a keyed robot rejects (and counts) each
        t = SerialTransport(port)
        try:
            for k in range(3):
                t.write(codec.encode_ping(k, 7 + k))
            time.sleep(0.3)
        finally:
            t.close()
        lt = subprocess.run([*PY, "link-test", "--port", port, "--count", "4", "--key",
                             str(key)], capture_output=True, text=True, timeout=120)
        assert lt.returncode == 0, lt.stderr
        lines = [ln for ln in lt.stdout.splitlines() if ln.startswith("robot rejects")]
        assert lines == ["robot rejects (SESSION): 0 bad signature, 0 stale, 3 unsigned"]
        js = subprocess.run([*PY, "link-test", "--port", port, "--count", "2", "--key",
                             str(key), "--json"], capture_output=True, text=True, timeout=120)
        assert json.loads(js.stdout)["robot_rejects"] == {"bad_signature": 0, "stale": 0,
                                                          "unsigned": 3}
    finally:
        stop_process(emu, err)


def _make(*args):
    return subprocess.run(["make", "--no-print-directory", "-s", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_qemu_run_with_a_key_starts_the_keyed_image_or_says_why_not(tmp_path):
    missing = tmp_path / "none.key"
    out = _make("firmware-qemu-run", "BOARD=mps2-an386", f"KEY={missing}")
    assert out.returncode != 0
    assert f"KEY={missing}: no such file (omnimpc keygen --out FILE makes one)" in out.stderr
    key = tmp_path / "robot.key"
    assert main(["keygen", "--out", str(key)]) == 0
    out = _make("firmware-qemu-run", "BOARD=mps2-an386", f"KEY={key}", "ONBOARD=1")
    assert out.returncode != 0 and "no keyed onboard QEMU image" in out.stderr
    # the image each variant starts (make -n: what would run)
    for extra, elf in (((), "build/firmware/mps2-an386/omnimpc-robot-mps2-an386.elf"),
                       ((f"KEY={key}",),
                        "build/firmware/mps2-an386-key/omnimpc-robot-mps2-an386.elf"),
                       (("ONBOARD=1",),
                        "build/firmware/mps2-an386/omnimpc-robot-mps2-an386-onboard.elf")):
        out = _make("-n", "firmware-qemu-run", "BOARD=mps2-an386", *extra)
        assert f"qemu_run.py --board mps2-an386 --kernel {elf}" in out.stdout, out.stdout


def test_probe_summary_says_why_there_is_no_breakaway_and_each_note_once():
    """Issue 25 item 8: a target whose ramps never moved has no number (not "nan V"): the
    line says why, and the two ramps' identical notes are not repeated."""
    import math

    from omnimpc.identify.probe import TARGETS, Probe

    never = "vn: the ramp to 3.6 V never moved"
    probe = Probe(breakaway={t: (math.nan if t == "vn" else 1.5) for t in TARGETS},
                  t95={"v": 0.4}, threshold=0.01, notes=[never, never, "w: a note"])
    lines = probe.summary().splitlines()
    assert "nan" not in probe.summary()
    assert "      vn: no break-away measured: the ramp to 3.6 V never moved" in lines
    assert sum("never moved" in ln for ln in lines) == 1
    assert "  note: w: a note" in lines and "       v: break-away U = 1.5 V, 95 % rise 0.40 s" \
        in lines
