"""Identification on a family of robots it did not see (issue 21, item 3).

Another engine as the reference: each robot is a MuJoCo model written by
the project's generator (tests/robot_family.py), and the truth is the
friction of its wheel joints read back from that MJCF.  The README workflow
runs unedited (probe, simulate, plan --probe, simulate, fit); the per-wheel
Coulomb friction must be within 10 % of the truth and the viscous within 30 %
(the issue's limits), and MPC-COMP-W and MPC-COMP-OF with the identified TOML
must meet the square's limits (peak < 5 cm, orientation error after the
transitions < 10 deg, leg times within 15 % of 5 / 2 / 5 / 2 s) -- or, on the
robot no controller drives within them (b: 5.7x the inertia; with the truth
6.8 / 7.1 cm), do as well as the same controllers with the truth.

Each robot takes minutes (10 min of robot time in MuJoCo): all but the two
cheapest are marked ``slow`` (``make test-slow``).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from robot_family import (  # noqa: E402
    FAMILY,
    SQUARE_IDEAL,
    run_workflow,
    square,
    truth_params,
)

CHEAP = ("c", "a")  # the shortest plans and the cheapest contacts: run by make test


def _params():
    return [k if k in CHEAP else pytest.param(k, marks=pytest.mark.slow) for k in FAMILY]


@pytest.mark.parametrize("key", _params())
def test_readme_workflow_on_the_robot_family(key, tmp_path):
    robot = FAMILY[key]
    out = run_workflow(robot, tmp_path)
    assert out["codes"][:5] == [0] * 5, out
    fit, truth = out["fit"], out["truth"]
    assert fit["friction_model"] == "wheel"
    cw = np.array(fit["wheel_friction"]["Cw_Nm"])
    bw = np.array(fit["wheel_friction"]["Bw_Nms"])
    # the limits: Coulomb within 10 %, viscous within 30 % of the MJCF's
    assert np.all(np.abs(cw / truth["coulomb_Nm"] - 1.0) <= 0.10), (cw, truth)
    assert np.all(np.abs(bw / truth["viscous_Nms"] - 1.0) <= 0.30), (bw, truth)
    ref = None if robot.square_limits else square(robot, truth_params(robot))
    for name, m in out["square"].items():
        assert m["completed"], name
        assert m["max_orientation_error_deg"] < 10.0, (name, m["max_orientation_error_deg"])
        if ref is not None:  # the robot cannot do better: as well as with the truth
            # (a period of 50 ms either way per leg; 5 mm of peak error)
            assert m["peak_position_error_m"] < ref[name]["peak_position_error_m"] + 0.005
            for got, want in zip(m["time_to_goal_s"], ref[name]["time_to_goal_s"],
                                 strict=True):
                assert abs(got - want) <= 0.05 + 1e-9, (name, m["time_to_goal_s"])
            continue
        assert m["peak_position_error_m"] < 0.05, (name, m["peak_position_error_m"])
        for got, ideal in zip(m["time_to_goal_s"], SQUARE_IDEAL, strict=True):
            assert abs(got - ideal) <= 0.15 * ideal, (name, m["time_to_goal_s"])


def test_truth_is_read_from_the_mjcf_the_generator_wrote():
    """The reference is the MJCF text, not the options: a per-wheel config shows there."""
    from omnimpc.mujoco_robot import robot_mjcf, volts_to_wheel_torque
    from robot_family import mjcf_truth

    r = FAMILY["d"]
    t = mjcf_truth(robot_mjcf(r.params, r.mujoco_config()))
    want = volts_to_wheel_torque(r.params, (1.05, 1.5, 1.95))
    # the MJCF prints 10 significant digits
    assert np.allclose(t["coulomb_Nm"], want, rtol=1e-9)
    assert np.allclose(t["viscous_Nms"], (0.7e-3, 1e-3, 1.3e-3), rtol=1e-9)
    c = FAMILY["c"]
    text = robot_mjcf(c.params, c.mujoco_config())
    assert 'name="roller1_9"' in text and 'name="roller1_10"' not in text
    assert 'damping="2e-05"' in text


def test_roller_options_are_checked_and_belong_to_the_mujoco_plant(tmp_path):
    from omnimpc import ParameterError
    from omnimpc.cli import main
    from omnimpc.mujoco_robot import MuJoCoConfig

    with pytest.raises(ParameterError, match="rollers_mass_fraction"):
        MuJoCoConfig(rollers_mass_fraction=0.5)
    with pytest.raises(ParameterError, match="roller_damping"):
        MuJoCoConfig(roller_damping=-1.0)
    assert main(["compare", "--plant", "model", "--roller-damping", "1e-5", "--controllers",
                 "PID", "--out", str(tmp_path / "out")]) == 1
    assert not (tmp_path / "out").exists()  # refused before anything is written
