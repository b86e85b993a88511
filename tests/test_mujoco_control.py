"""MPC-COMP-W and MPC-COMP-OF on the MuJoCo robot, and the identification that feeds them.

Another engine as the reference: the MuJoCo robot (friction at the wheel
joints, rollers, 1216-count encoders) against the issue's requirements
(issue 12, "Must show"), with the friction the MJCF contains
(:func:`omnimpc.mujoco_robot.wheel_friction_truth`) as the truth.
"""

from __future__ import annotations

import numpy as np
import pytest

from omnimpc import TABLE_I
from omnimpc.controllers import make_controller
from omnimpc.experiments import fig5
from omnimpc.experiments.fig6 import square_metrics
from omnimpc.experiments.setup import PlantSpec
from omnimpc.guidance import TABLE_II, GoalGuidance
from omnimpc.loop import run_closed_loop

pytest.importorskip("mujoco")

from omnimpc.mujoco_robot import MuJoCoConfig, wheel_friction_truth  # noqa: E402

IDEAL = (5.0, 2.0, 5.0, 2.0)  # 1 m at 0.2 m/s and at 0.5 m/s


def _truth_params(breakaway):
    """Table I's motor and geometry with the MJCF's friction as per-wheel parameters."""
    cfg = MuJoCoConfig(wheel_breakaway_V=breakaway)
    t = wheel_friction_truth(TABLE_I, cfg)
    c, b = t.coulomb_Nm, t.viscous_Nms
    zero = {k: 0.0 for k in ("B_v", "B_vn", "B_w", "C_v", "C_vn", "C_w", "Cs_v", "Cs_vn",
                             "Cs_w")}
    return TABLE_I.replace(**zero, Cw1=c[0], Cw2=c[1], Cw3=c[2], Csw1=c[0], Csw2=c[1],
                           Csw3=c[2], Bw1=b[0], Bw2=b[1], Bw3=b[2]), cfg


@pytest.mark.parametrize("breakaway", [1.5, 0.5])
@pytest.mark.parametrize("name", ["MPC-COMP-W", "MPC-COMP-OF"])
def test_square_on_mujoco_meets_the_issue(name, breakaway):
    params, cfg = _truth_params(breakaway)
    spec = PlantSpec("mujoco", mujoco_config=cfg)
    res = run_closed_loop(make_controller(name, params, **spec.controller_options()),
                          GoalGuidance(TABLE_II), spec.make(params), 40.0)
    m = square_metrics(res)
    assert m["completed"]
    assert m["peak_position_error_m"] < 0.05
    assert m["max_orientation_error_deg"] < 10.0
    assert m["max_abs_w_after_transition_radps"] < 0.5
    for got, ideal in zip(m["time_to_goal_s"], IDEAL, strict=True):
        assert abs(got - ideal) <= 0.15 * ideal
    assert np.all(np.abs(np.column_stack([res["u1"], res["u2"], res["u3"]])) <= 6.0)


def test_deadzone_on_mujoco_half_of_nocomp_and_below_pid(tmp_path):
    params, cfg = _truth_params(1.5)
    spec = PlantSpec("mujoco", mujoco_config=cfg)
    m, report = fig5.run(tmp_path, params, controllers=["MPC-COMP-W", "MPC-NOCOMP", "PID"],
                         plant=spec)
    w = m["fig5"]["deadzone_width_mps"]
    assert m["fig5"]["deadzone_tolerance_mps"] == fig5.PHYSICS_TOLERANCE
    assert w["MPC-NOCOMP"] > 0.0
    assert w["MPC-COMP-W"] <= 0.5 * w["MPC-NOCOMP"]
    assert w["MPC-COMP-W"] < w["PID"]
    assert "1 mm/s" in report


def test_identification_workflow_finds_the_wheel_friction(tmp_path):
    """probe -> plan --probe -> fit on MuJoCo at 1.5 V (Table I's friction guess is 3-200x
    off): the per-wheel friction within 10 % of the MJCF's, per-wheel model preferred."""
    from omnimpc.identify import design_plan, identify, simulate_plan
    from omnimpc.identify.probe import analyze_probe, design_probe
    from omnimpc.mujoco_robot import MuJoCoPlant

    cfg = MuJoCoConfig(wheel_breakaway_V=1.5)
    truth = wheel_friction_truth(TABLE_I, cfg)
    plant = MuJoCoPlant(TABLE_I, cfg)
    simulate_plan(design_probe(TABLE_I), plant, tmp_path / "probe.csv")
    probe = analyze_probe(tmp_path / "probe.csv", TABLE_I)
    for t in ("wheel1", "wheel2", "wheel3"):
        assert probe.breakaway[t] == pytest.approx(1.5, rel=0.15)
    plant.reset()
    simulate_plan(design_plan(TABLE_I, probe=probe), plant, tmp_path / "log.csv")
    with pytest.warns(UserWarning):
        res = identify(tmp_path / "log.csv", TABLE_I)
    assert res.friction_model == "wheel"
    assert res.comparison["wheel"]["rms"] < 0.1 * res.comparison["axis"]["rms"]
    assert np.allclose(res.wheel.Cw, truth.coulomb_Nm, rtol=0.10)
    assert np.allclose(res.wheel.Bw, truth.viscous_Nms, rtol=0.10)
    assert any("also moved other axes" in w for w in res.warnings)
    assert res.params.C_v == 0.0 and res.params.Cw1 == pytest.approx(res.wheel.Cw[0])
    # the table shows only the friction written (issue 25 item 8): no per-axis B, C rows
    from omnimpc.identify import report_text

    table = report_text(res).split("\n\n")[1].splitlines()
    assert [ln.split()[0] for ln in table[1:-1]] == ["M", "I_n"], table
    assert table[-1].startswith("(per-axis B and C not written: the wheel model was")
    # and the probe's summary has no NaN, no note twice
    lines = probe.summary().splitlines()
    assert "nan" not in probe.summary() and len(set(lines)) == len(lines)


def test_cli_compare_on_the_mujoco_plant(tmp_path):
    import json

    from omnimpc import dump_params
    from omnimpc.cli import main

    params, _ = _truth_params(1.5)
    f = tmp_path / "robot.toml"
    f.write_text(dump_params(params))
    out = tmp_path / "sq"
    assert main(["compare", "--plant", "mujoco", "--breakaway", "1.5", "--params", str(f),
                 "--controllers", "MPC-COMP-OF", "--experiment", "square", "--out",
                 str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())["fig6"]
    assert m["completed"]["MPC-COMP-OF"]
    assert "MuJoCo robot" in (out / "report.md").read_text()
    # MuJoCo's options belong to the MuJoCo plant
    assert main(["compare", "--plant", "model", "--breakaway", "1.5", "--controllers", "PID",
                 "--out", str(tmp_path / "x")]) == 1
