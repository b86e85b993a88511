"""Identification on a family of robots it did not see (issue 21, item 3).

Another engine as the reference: each robot is a MuJoCo model written by
the project's generator (tests/robot_family.py), and the truth is the
friction of its wheel joints read back from that MJCF.  The README workflow
runs unedited (probe, simulate, plan --probe, simulate, fit); the per-wheel
Coulomb friction must be within 10 % of the truth and the viscous within 30 %
(the issue's limits), and MPC-COMP-W and MPC-COMP-OF with the identified TOML
must meet the square's limits (peak < 5 cm, orientation error after the
transitions < 10 deg, leg times within 15 % of 5 / 2 / 5 / 2 s).

Each robot takes minutes (10 min of robot time in MuJoCo): all but the two
cheapest are marked ``slow`` (``make test-slow``).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from robot_family import FAMILY, SQUARE_IDEAL, run_workflow  # noqa: E402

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
    for name, m in out["square"].items():
        assert m["completed"], name
        assert m["peak_position_error_m"] < 0.05, (name, m["peak_position_error_m"])
        assert m["max_orientation_error_deg"] < 10.0, (name, m["max_orientation_error_deg"])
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
