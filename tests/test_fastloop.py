"""The fast closed loop (sim/src/loop.c through omnimpc.fastloop) against the Python loop.

The reference is omnimpc.loop.run_closed_loop with the same controller, guidance,
plant parameters and options.  One difference is outside the loop's code: the Python
plant turns wheel speeds into body velocities with numpy.linalg.solve (OpenBLAS, whose
kernels depend on the CPU), the C loop with its own elimination with partial pivoting.
Both are exact to rounding, but where a body velocity is exactly zero (a quantised
encoder reading of a pure rotation, say) one may give +1e-17 and the other -1e-17,
and MPC-COMP's sgn(x) of eq. (16) turns that into a different u_f.  So the tests
compare (a) bit for bit, with the Python plant's 3x3 solve replaced by the same
elimination (everything else, the loop included, is the Python code), and (b) against the
unmodified Python plant where no velocity sits at exactly zero or no sign is taken.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import omnimpc.plant as plant_module
from omnimpc import fastloop
from omnimpc.controllers import make_controller
from omnimpc.errors import ParameterError
from omnimpc.experiments import fig4, fig5
from omnimpc.experiments.setup import ROBOT
from omnimpc.guidance import (
    TABLE_II,
    CirclePath,
    FigureEightPath,
    GoalGuidance,
    PathGuidance,
    SineProfile,
    StepProfile,
    VelocityProfile,
)
from omnimpc.log import COLUMNS
from omnimpc.loop import run_closed_loop
from omnimpc.params import TABLE_I, wheel_matrix
from omnimpc.plant import Plant
from omnimpc.sweep.metrics import flatten, raw_from_log

P = TABLE_I
COMPARED = [c for c in COLUMNS if c not in ("step_time_s", "solve_time_s")]


def elimination_twist(params, omega):
    """Body twist from wheel speeds by the C loop's elimination order (sim/src/loop.c)."""
    G = wheel_matrix(params.b, params.delta)
    a = [[float(G[j][i]) for j in range(3)] + [params.r * float(omega[i])] for i in range(3)]
    for k in range(3):
        piv = k
        for i in range(k + 1, 3):
            if abs(a[i][k]) > abs(a[piv][k]):
                piv = i
        a[k], a[piv] = a[piv], a[k]
        for i in range(k + 1, 3):
            f = a[i][k] / a[k][k]
            for j in range(k, 4):
                a[i][j] -= f * a[k][j]
    x = [0.0, 0.0, 0.0]
    for i in (2, 1, 0):
        acc = a[i][3]
        for j in range(i + 1, 3):
            acc -= a[i][j] * x[j]
        x[i] = acc / a[i][i]
    return np.array(x)


def square():
    return GoalGuidance(TABLE_II), 40.0, (0.0, 0.0, 0.0), True


def steps(pair):
    refs = fig4.REFERENCES[:2] if pair == "ab" else fig4.REFERENCES[2:]
    return (VelocityProfile(StepProfile(refs[0], refs[1], fig4.STEP_S), P.T_s), 2 * fig4.STEP_S,
            (0.0, 0.0, 0.0), False)


def deadzone():
    return (VelocityProfile(SineProfile(fig5.AMPLITUDE, fig5.PERIOD), P.T_s), fig5.DURATION,
            (0.0, 0.0, 0.0), False)


def path(kind):
    p = CirclePath() if kind == "circle" else FigureEightPath()
    return PathGuidance(p, P.T_s), p.duration, tuple(float(v) for v in p.pose(0.0)), False


def both(name, make_guidance, config=ROBOT, params=P):
    """(Python RunResult, FastResult) of the same run."""
    g, duration, pose0, stop = make_guidance()
    plant = Plant(params, config)
    plant.reset(pose=pose0)
    ref = run_closed_loop(make_controller(name, P), g, plant, duration, stop_when_done=stop)
    g, duration, pose0, stop = make_guidance()
    fast = fastloop.run_batch([fastloop.FastRun(make_controller(name, P), g, params, config,
                                                duration, pose0, stop)], log=True)[0]
    return ref, fast


def worst(ref, fast) -> float:
    assert len(fast["t_s"]) == len(ref["t_s"])
    return max(float(np.max(np.abs(ref[c] - fast[c]))) for c in COMPARED)


CASES = [
    ("MPC-COMP", square, ROBOT),
    ("MPC-NOCOMP", square, ROBOT),
    ("MPC-COMP-REF", square, ROBOT),
    ("MPC-COMP", lambda: steps("ab"), ROBOT),
    ("MPC-COMP", lambda: steps("cd"), ROBOT),
    ("MPC-COMP", deadzone, ROBOT),
    ("MPC-COMP-REF", deadzone, ROBOT),
    ("MPC-NOCOMP", deadzone, ROBOT),
    ("MPC-COMP", deadzone, replace(ROBOT, noise_std=0.05, seed=3)),
    ("MPC-COMP", square, replace(ROBOT, noise_std=0.02, seed=1, input_delay=1)),
    ("MPC-COMP", lambda: path("circle"), replace(ROBOT, encoder_cpr=1216)),
    ("MPC-COMP", lambda: path("figure8"), replace(ROBOT, electrical=False, encoder_cpr=None)),
]
# MPC-COMP-W and MPC-COMP-OF: the robust sign in wheel coordinates, the per-wheel
# compensation and (OF) the observer's state and steady-state target, all carried from
# step to step inside core's omc_controller
ROBUST = [
    (name, make_guidance, config)
    for name in ("MPC-COMP-W", "MPC-COMP-OF")
    for make_guidance, config in (
        (square, ROBOT),
        (lambda: steps("ab"), ROBOT),
        (lambda: steps("cd"), ROBOT),
        (deadzone, ROBOT),
        (deadzone, replace(ROBOT, noise_std=0.05, seed=3, input_delay=1)),
        (square, replace(ROBOT, noise_std=0.02, seed=1, input_delay=1)),
        (lambda: path("circle"), ROBOT),
        (lambda: path("figure8"), replace(ROBOT, electrical=False, encoder_cpr=None)),
    )
] + [
    # a coarse encoder.  Not MPC-COMP-OF: the C plant agrees with omnimpc.plant to about
    # 1e-14 (its per-sample affine maps, firmware/sim/omc_plant.c), and with 1216 counts the
    # quantised measurement hides those differences from the observer, so the two loops'
    # true states drift apart unseen: 1e-9 after 10 s of the circle, 2e-8 on the figure
    # eight (exact speeds or 38 912 counts: below 1e-11)
    ("MPC-COMP-W", lambda: path("circle"), replace(ROBOT, encoder_cpr=1216)),
    ("MPC-COMP-W", lambda: path("figure8"), replace(ROBOT, encoder_cpr=1216)),
]
CASES += ROBUST
# the PID baseline (omnimpc.baselines.pid): integrators and anti-windup carried in C
CASES += [
    ("PID", square, ROBOT),
    ("PID", lambda: steps("ab"), ROBOT),
    ("PID", deadzone, replace(ROBOT, noise_std=0.05, seed=3, input_delay=1)),
    ("PID", lambda: path("figure8"), replace(ROBOT, encoder_cpr=1216)),
]


@pytest.mark.parametrize(("name", "make_guidance", "config"), CASES)
def test_same_log_as_python_loop(monkeypatch, name, make_guidance, config):
    monkeypatch.setattr(plant_module, "body_twist", elimination_twist)
    ref, fast = both(name, make_guidance, config)
    assert worst(ref, fast) <= 1e-9
    assert fast.arrivals == pytest.approx(ref.arrivals, abs=1e-12)
    assert fast.completed == ref.completed


@pytest.mark.parametrize(("name", "make_guidance", "config"), [
    ("MPC-NOCOMP", square, ROBOT),                                    # no sign taken
    ("MPC-COMP", square, replace(ROBOT, encoder_cpr=None)),           # exact velocities
    ("MPC-COMP", deadzone, replace(ROBOT, encoder_cpr=None, noise_std=0.05, seed=7)),
    ("MPC-COMP", lambda: steps("cd"), replace(ROBOT, encoder_cpr=None, input_delay=1)),
    # the robust sign takes no sign of a speed inside its thresholds: +-1e-17 is rest
    ("MPC-COMP-W", square, ROBOT),
    ("MPC-COMP-OF", square, ROBOT),
    ("MPC-COMP-OF", deadzone, replace(ROBOT, noise_std=0.05, seed=7, input_delay=1)),
])
def test_same_log_as_unmodified_python_plant(name, make_guidance, config):
    ref, fast = both(name, make_guidance, config)
    assert worst(ref, fast) <= 1e-9


@pytest.mark.parametrize(("kind", "make_guidance", "kw"), [
    ("goals", square, {"goals": TABLE_II}),
    ("steps", lambda: steps("ab"), "steps"),
    ("sine", deadzone, "sine"),
    ("path", lambda: path("circle"), "path"),
    ("path", lambda: path("figure8"), "path"),
])
@pytest.mark.parametrize("name", ["MPC-COMP", "MPC-NOCOMP"])
def test_metrics_in_c_match_the_experiments_metric_functions(kind, make_guidance, kw, name):
    """The C loop's running metrics against fig4/fig5/fig6/compare's functions on its log."""
    g, duration, pose0, stop = make_guidance()
    fast = fastloop.run_batch([fastloop.FastRun(make_controller(name, P), g, P,
                                                replace(ROBOT, noise_std=0.01, seed=2),
                                                duration, pose0, stop)], log=True)[0]
    if kw == "steps" or kw == "sine":
        kw = {"profile": g.profile}
    elif kw == "path":
        kw = {"path": g.path}
    expect = flatten(raw_from_log(kind, fast, P.T_s, pose0=pose0, **kw))
    got = flatten(fast.metrics)
    for key, v in expect.items():
        if key in ("nonfinite",):
            continue
        if isinstance(v, float) and math.isnan(v):
            assert math.isnan(got[key]), key
        else:
            assert got[key] == pytest.approx(v, rel=1e-12, abs=1e-12), key


def test_square_metrics_per_leg_match_fig6():
    from omnimpc.experiments.fig6 import square_metrics

    g, duration, pose0, stop = square()
    fast = fastloop.run_batch([fastloop.FastRun(make_controller("MPC-COMP", P), g, P, ROBOT,
                                                duration)], log=True)[0]
    fast.arrivals = fast.metrics["arrivals"]
    m = square_metrics(fast)
    for i, e in enumerate(m["heading_transition"]):
        for key, ckey in (("settling_time_s", "settling_time"),
                          ("error_at_arrival_deg", "error_at_arrival_deg"),
                          ("overshoot_deg", "overshoot_deg"),
                          ("heading_step_deg", "heading_step_deg")):
            if e[key] is None:
                assert fast.metrics[ckey][i] is None
            else:
                assert fast.metrics[ckey][i] == pytest.approx(e[key], abs=1e-9), (i, key)


def test_batch_runs_are_independent():
    """A batch gives each run what it gets alone (state is reset between runs)."""
    g1, d1, _, _ = square()
    g2, d2, _, _ = deadzone()
    a = fastloop.FastRun(make_controller("MPC-COMP", P), g1, P, ROBOT, d1)
    b = fastloop.FastRun(make_controller("MPC-COMP", P), g2, P, ROBOT, d2, stop_when_done=False)
    together = fastloop.run_batch([a, b, a])
    alone = fastloop.run_batch([a])
    assert repr(together[0].metrics) == repr(together[2].metrics) == repr(alone[0].metrics)
    assert together[1].metrics["deadzone_width"] > 0


def test_unsupported_parts_are_refused():
    g, d, _, _ = square()
    class Zero:  # a Python controller with no C adapter
        name, H_p = "zero", 1

    with pytest.raises(ParameterError, match="fast loop"):
        fastloop.run_batch([fastloop.FastRun(Zero(), g, P, ROBOT, d)])
    assert not fastloop.supports(Zero())
    for name in ("MPC-COMP-REF", "MPC-COMP-W", "MPC-COMP-OF", "PID"):
        assert fastloop.supports(make_controller(name, P))
    wheel = P.replace(Bw1=0.001)  # viscous friction at wheel 1
    with pytest.raises(ParameterError, match="wheels"):
        fastloop.run_batch([fastloop.FastRun(make_controller("MPC-COMP", P), g, wheel, ROBOT,
                                             d)])
    with pytest.raises(ParameterError, match="guidance"):
        fastloop.run_batch([fastloop.FastRun(make_controller("MPC-COMP", P),
                                             VelocityProfile(lambda t: [0.1, 0, 0]), P, ROBOT,
                                             1.0)])
