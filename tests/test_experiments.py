"""The cascade end to end: the square, the dead zone, determinism, the reproduce command."""

import json

import numpy as np
import pytest

from omnimpc import TABLE_I
from omnimpc.cli import main
from omnimpc.controllers import make_controller
from omnimpc.experiments import fig2, fig5, fig6
from omnimpc.experiments.setup import robot
from omnimpc.guidance import GoalGuidance
from omnimpc.loop import run_closed_loop
from omnimpc.plant import PlantConfig


@pytest.fixture(scope="module")
def square():
    res = run_closed_loop(make_controller("MPC-COMP", TABLE_I), GoalGuidance(), robot(TABLE_I),
                          40.0)
    return res, fig6.square_metrics(res)


def test_square_completed_within_paper_bounds(square):
    res, m = square
    assert m["completed"]
    assert m["peak_position_error_m"] < 0.05  # paper: under 5 cm
    assert m["max_abs_u_V"] <= 6.0
    # ideal legs: 1 m at 0.2 m/s = 5 s, at 0.5 m/s = 2 s (arrival 2 cm early)
    np.testing.assert_allclose(m["time_to_goal_s"], [5.0, 2.0, 5.0, 2.0], atol=0.3)
    assert m["max_orientation_error_deg"] < 10.0  # paper: under 10 deg
    assert np.all(res["status"] == 0)


def test_fig2_model_keeps_the_undriven_axes_at_rest():
    # u = [0, 3, -3] drives v alone: v_n, w of eq. (15) are exactly 0 on every CPU (FMA
    # kernels gave B_d u = +-1e-17 there, and its sgn 1.3 cm/s of Coulomb-driven v_n)
    _, x_model, _ = fig2._open_loop(TABLE_I, 2.0)
    assert np.all(x_model[:, 1:] == 0.0)
    assert x_model[-1, 0] == pytest.approx(0.78, abs=0.01)  # eq. (13)'s steady state


def test_segment_distance():
    p = np.array([[0.5, 0.1], [-1.0, 0.0], [2.0, 1.0]])
    np.testing.assert_allclose(fig6.segment_distance(p, (0, 0), (1, 0)),
                               [0.1, 1.0, np.hypot(1, 1)])


def test_deadzone_metrics_hand_made():
    vbar = np.array([0.2, 0.1, 0.05, 0.0, -0.05, -0.1, -0.2])
    v = np.array([0.2, 0.1, 0.0, 0.0, 0.0, -0.1, -0.2])
    width, span = fig5.deadzone_metrics(v, vbar)
    assert width == pytest.approx(0.05) and span == pytest.approx(0.1)


def test_compensation_shrinks_the_dead_zone(tmp_path):
    metrics, _ = fig5.run(tmp_path)
    width = metrics["fig5"]["deadzone_width_mps"]
    span = metrics["fig5"]["deadzone_span_mps"]
    # paper's sgn(0) = 0: same break-away, smaller span; with the reference sign: smaller width
    assert span["MPC-COMP"] < span["MPC-NOCOMP"]
    assert all(width["MPC-COMP-REF"] < width[n] for n in ("MPC-NOCOMP", "MPC-LMI", "PID"))
    # equal widths, robustly: at rest both see x = 0 exactly (stick-slip, body_twist), so
    # sgn(0) = 0, u_f = 0 and the same QP: the same voltages, the same break-away sample
    # (the drive along v is 13 mV below, then 49 mV above break-away: solver tol is 1e-10)
    assert width["MPC-COMP"] <= width["MPC-NOCOMP"]
    assert width["MPC-NOCOMP"] > 0  # stick-slip really is in the plant


def test_runner_is_deterministic(tmp_path):
    cfg = PlantConfig(electrical=True, encoder_cpr=38912, noise_std=0.05, seed=11)
    runs = []
    for i in range(2):
        res = run_closed_loop(make_controller("MPC-COMP", TABLE_I), GoalGuidance(),
                              robot(TABLE_I, cfg), 6.0, log_path=tmp_path / f"{i}.csv")
        runs.append(res)
    # exact is right: the same code on the same inputs in one process (same kernels) must
    # repeat bit for bit; across CPUs the last bits differ, which no test compares exactly
    for key in ("x_m", "y_m", "theta_rad", "u1", "u2", "u3", "iterations"):
        np.testing.assert_array_equal(runs[0][key], runs[1][key])
    a = (tmp_path / "0.csv").read_text().splitlines()
    assert a[0].startswith("t_s,x_m,y_m,theta_rad,v,vn,w")
    assert len(a) == len(runs[0]["t_s"]) + 1


def test_reproduce_all(tmp_path):
    assert main(["reproduce", "all", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    names = {"MPC-COMP", "MPC-NOCOMP", "MPC-LMI", "PID"}
    for key in ("time_to_goal_s", "peak_position_error_m", "max_orientation_error_deg",
                "max_abs_u_V"):
        assert set(m["fig6"][key]) >= names
    assert len(m["fig6"]["time_to_goal_s"]["MPC-COMP"]) == 4
    assert set(m["fig5"]["deadzone_width_mps"]) >= names
    assert set(m["fig5"]["step_time_ms"]["MPC-COMP"]) == {"median", "max"}
    # (the step times are reported, with their ratio, not asserted: no timed tests)
    assert len(m["fig4"]["steady_state_error"]) == 4
    for e in m["fig4"]["steady_state_error"].values():
        assert max(e) < 0.01
    pngs = {p.name for p in tmp_path.glob("*.png")}
    assert {"fig6a_trajectory.png", "fig6b_pose.png", "fig6c_velocities.png",
            "fig6d_voltages.png", "fig5a_velocity.png", "fig5b_step_time.png",
            "fig5c_voltages.png", "fig4a_velocities.png", "fig4b_voltages.png"} <= pngs
    report = (tmp_path / "report.md").read_text()
    assert "6.45" in report and "Fig. 5" in report
