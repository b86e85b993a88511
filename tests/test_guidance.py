"""Outer loop (eqs. 30-32) against hand-computed references."""

import math

import numpy as np
import pytest

from omnimpc import InputError
from omnimpc.guidance import (
    TABLE_II,
    CirclePath,
    FigureEightPath,
    Goal,
    GoalGuidance,
    PathGuidance,
    WaypointPath,
)


def test_start_of_the_square():
    # at (0, 0, 0), G1 = (1, 0, pi/2, 0.2): phi = 0, e = [0.2, 0, pi/2], R_o(0) = I
    ref = GoalGuidance().references(0.0, [0.0, 0.0, 0.0], 3)
    np.testing.assert_allclose(ref, [[0.2, 0.0, math.pi / 2]] * 3, atol=1e-15)


def test_rotated_robot_hand_computed():
    # robot at (0.5, 0, pi/2) heading to G1 (1, 0): phi = 0, world velocity (0.2, 0);
    # in the body frame (x_b along world +y): v = cos(pi/2)*0.2 = 0, v_n = -sin(pi/2)*0.2 = -0.2
    ref = GoalGuidance().references(0.0, [0.5, 0.0, math.pi / 2], 2)
    np.testing.assert_allclose(ref, [[0.0, -0.2, 0.0]] * 2, atol=1e-15)
    # robot at (1, 0.5, pi/4) heading to G2 (1, 1, pi, 0.5): phi = pi/2 -> world (0, 0.5)
    g = GoalGuidance([TABLE_II[1]], start=(1.0, 0.0))
    ref = g.references(0.0, [1.0, 0.5, math.pi / 4], 1)
    c = math.cos(math.pi / 4)
    np.testing.assert_allclose(ref, [[0.5 * c, 0.5 * c, math.pi - math.pi / 4]], atol=1e-15)


def test_arrival_rule_and_switch():
    g = GoalGuidance(tolerance=0.02)
    g.references(0.0, [0.97, 0.0, 1.5], 3)
    assert g.index == 0
    ref = g.references(1.0, [0.985, 0.0, 1.5], 3)  # within 2 cm of G1: switch to G2
    assert g.index == 1 and g.arrivals == [1.0]
    # G2 = (1, 1): phi = atan2(1, 0.015); heading reference pi
    phi = math.atan2(1.0, 1.0 - 0.985)
    world = np.array([0.5 * math.cos(phi), 0.5 * math.sin(phi)])
    c, s = math.cos(1.5), math.sin(1.5)
    np.testing.assert_allclose(ref[0, :2], [c * world[0] + s * world[1],
                                            -s * world[0] + c * world[1]], atol=1e-12)
    assert ref[0, 2] == pytest.approx(math.pi - 1.5)


def test_passing_a_goal_counts_as_arrival():
    g = GoalGuidance(tolerance=0.02)
    g.references(0.0, [1.03, 0.05, 0.0], 1)  # 5.8 cm away but beyond G1 along the leg
    assert g.index == 1


def test_heading_continuity_full_turn():
    # G4 heading 2 pi: from theta = 1.5 pi the reference asks for +pi/2, not -1.5 pi
    g = GoalGuidance([TABLE_II[3]], start=(0.0, 1.0))
    ref = g.references(0.0, [0.0, 0.5, 1.5 * math.pi], 1)
    assert ref[0, 2] == pytest.approx(0.5 * math.pi)
    # and a robot that has turned 2 pi is at its goal heading
    ref = g.references(0.0, [0.0, 0.5, 2.0 * math.pi], 1)
    assert ref[0, 2] == pytest.approx(0.0)


def test_after_last_goal_hold():
    g = GoalGuidance([Goal(0.0, 0.0, 1.0, 0.3)])
    ref = g.references(2.0, [0.005, 0.0, 0.8], 3)
    assert g.done and g.arrivals == [2.0]
    np.testing.assert_allclose(ref, [[0.0, 0.0, 0.2]] * 3, atol=1e-12)


def test_bad_goals():
    with pytest.raises(ValueError, match="v_nav"):
        Goal(0, 0, 0, -1.0)
    with pytest.raises(ValueError, match="tolerance"):
        GoalGuidance(tolerance=0.0)


def test_path_guidance_on_path_gives_path_velocity():
    path = CirclePath(radius=0.5, speed=0.3)
    g = PathGuidance(path, T_s=0.05, k_p=2.0)
    t = 1.0
    pose = path.pose(t)
    ref = g.references(t, pose, 3)
    for j in range(3):
        tj = t + (j + 1) * 0.05
        world = path.rate(tj) + 2.0 * (path.pose(tj) - pose)
        np.testing.assert_allclose(ref[j, :2], world[:2], atol=1e-12)  # theta = 0
    assert np.linalg.norm(path.rate(0.3)[:2]) == pytest.approx(0.3)
    f8 = FigureEightPath(size=0.6, period=16.0)
    np.testing.assert_allclose(f8.pose(0.0), [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(f8.pose(4.0), [0.6, 0.0, 0.0], atol=1e-12)


def test_waypoints_csv(tmp_path):
    f = tmp_path / "wp.csv"
    f.write_text("t,x,y,theta\n0,0,0,0\n2,1,0,0\n4,1,1,3.14\n")
    p = WaypointPath.from_csv(f)
    np.testing.assert_allclose(p.pose(1.0), [0.5, 0, 0])
    np.testing.assert_allclose(p.rate(3.0), [0, 0.5, 1.57])
    np.testing.assert_allclose(p.pose(9.0), [1, 1, 3.14])
    f.write_text("t,x,y\n0,0,0\n")
    with pytest.raises(InputError, match="theta"):
        WaypointPath.from_csv(f)
    f.write_text("t,x,y,theta\n0,0,0,0\n0,1,0,0\n")
    with pytest.raises(InputError, match="increase"):
        WaypointPath.from_csv(f)
    f.write_text("t,x,y,theta\n0,0,0,0\n1,abc,0,0\n")
    with pytest.raises(InputError, match="wp.csv:3"):
        WaypointPath.from_csv(f)
