"""Software in the loop: the exported C, compiled, against the MuJoCo robot (omnimpc.sil).

The code that goes on the robot (``omnimpc export``) is stepped from Python against
physics it does not share (MuJoCo: friction at the wheel joints, rollers, 1216-count
encoders) through ``omnimpc compare --controllers exported:DIR``, beside the
in-process MPCComp of the same controller: the same square, step by step.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from omnimpc import TABLE_I, dump_params
from omnimpc.cli import main
from omnimpc.experiments.output import file_label
from omnimpc.log import read_log

pytest.importorskip("mujoco")
pytestmark = pytest.mark.skipif(not (shutil.which("cc") or shutil.which("gcc")),
                                reason="no C compiler")

from omnimpc.mujoco_robot import MuJoCoConfig, wheel_friction_truth  # noqa: E402


def _truth_params():
    """Table I's motor and geometry with the MJCF's friction (1.5 V break-away) per wheel:
    what ``identify fit`` writes for this robot."""
    t = wheel_friction_truth(TABLE_I, MuJoCoConfig(wheel_breakaway_V=1.5))
    c, b = t.coulomb_Nm, t.viscous_Nms
    zero = {k: 0.0 for k in ("B_v", "B_vn", "B_w", "C_v", "C_vn", "C_w", "Cs_v", "Cs_vn",
                             "Cs_w")}
    return TABLE_I.replace(**zero, Cw1=c[0], Cw2=c[1], Cw3=c[2], Csw1=c[0], Csw2=c[1],
                           Csw3=c[2], Bw1=b[0], Bw2=b[1], Bw3=b[2])


def test_exported_mpc_comp_of_drives_the_mujoco_square_as_in_process(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text(dump_params(_truth_params()))
    cfg = MuJoCoConfig()
    exp = tmp_path / "fw"
    # the export with the MuJoCo robot's encoder and noise, the solver the in-process
    # controller runs by default: the same design, the same arithmetic
    assert main(["export", "--params", str(f), "--controller", "MPC-COMP-OF", "--cpr",
                 str(cfg.encoder_cpr), "--noise", repr(float(cfg.noise_std)), "--out",
                 str(exp)]) == 0
    spec = f"exported:{exp}"
    out = tmp_path / "sq"
    assert main(["compare", "--plant", "mujoco", "--breakaway", "1.5", "--params", str(f),
                 "--controllers", f"MPC-COMP-OF,{spec}", "--experiment", "square",
                 "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())["fig6"]
    assert m["completed"]["MPC-COMP-OF"] and m["completed"][spec]
    a = read_log(out / "fig6_MPC-COMP-OF.csv")
    b = read_log(out / f"fig6_{file_label(spec)}.csv")
    assert len(a["t_s"]) == len(b["t_s"]) > 200
    ua = np.column_stack([a["u1"], a["u2"], a["u3"]])
    ub = np.column_stack([b["u1"], b["u2"], b["u3"]])
    # step by step: the exported step equals MPCComp.step to 1e-12 V (test_export.py);
    # MuJoCo is deterministic, so the two runs see the same states to that rounding
    # (the log's 9 significant digits: 1e-8 V on 6 V)
    assert np.max(np.abs(ua - ub)) <= 1e-7
    for key in ("x_m", "y_m", "theta_rad"):
        assert np.max(np.abs(a[key] - b[key])) <= 1e-7
    np.testing.assert_allclose(m["time_to_goal_s"][spec], m["time_to_goal_s"]["MPC-COMP-OF"],
                               atol=1e-9)


def test_exported_names_that_are_not_exports(tmp_path, capsys):
    capsys.readouterr()
    assert main(["compare", "--controllers", f"exported:{tmp_path / 'none'}", "--out",
                 str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a directory" in err[0]
