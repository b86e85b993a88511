"""Identification (docs/identification.md, the paper's ref. [20]): plan, simulated experiment, fit.

The experiments run on the simulated plant with stick-slip (Cs = 1.25-1.3 C),
38 912-count encoders (velocity = counts over the 50 ms sample) and Gaussian
wheel-speed noise of 0.02 rad/s (about 6 counts per sample rms), for robots
whose friction and inertia differ from Table I; the plan and the fit are
given Table I as the prior, as an engineer would start.
"""

import json
import math
import re
import warnings

import numpy as np
import pytest

from omnimpc import TABLE_I, InputError, load_params
from omnimpc.cli import main
from omnimpc.controllers import make_controller
from omnimpc.experiments import setup
from omnimpc.experiments.fig6 import square_metrics
from omnimpc.guidance import GoalGuidance
from omnimpc.identify import (
    IdentificationWarning,
    PlanPlayer,
    apply_estimates,
    axis_pattern,
    breakaway_voltage,
    design_plan,
    identify,
    read_plan,
    simulate_plan,
    write_plan,
)
from omnimpc.identify.friction import fit_friction
from omnimpc.identify.result import HEAD_CHARS
from omnimpc.identify.sampling import response
from omnimpc.identify.segments import (
    Run,
    drive_force,
    load_log,
    onset_delay,
    steady_state,
    voltage_change_fraction,
)
from omnimpc.log import COLUMNS, read_log
from omnimpc.loop import run_closed_loop
from omnimpc.model import continuous_model, drive_gains
from omnimpc.plant import Plant, PlantConfig

ROBOTS = {
    "heavy": TABLE_I.replace(M=2.4, I_n=0.04),
    "low_friction": TABLE_I.replace(B_v=1.0, B_vn=0.75, B_w=0.012, C_v=0.6, C_vn=0.4,
                                    C_w=0.00175, Cs_v=0.75, Cs_vn=0.5, Cs_w=0.0022),
    "high_friction": TABLE_I.replace(B_v=3.2, B_vn=2.4, B_w=0.038, C_v=2.1, C_vn=1.4,
                                     C_w=0.006, Cs_v=2.7, Cs_vn=1.8, Cs_w=0.0078),
}
FRICTION = ("B_v", "B_vn", "B_w", "C_v", "C_vn", "C_w")
NOISE = 0.02  # wheel-speed noise [rad/s]
CPR = 512 * 4 * 19


@pytest.fixture(scope="module")
def plan():
    return design_plan(TABLE_I)


_CACHE = {}


def _experiment(plan, name, electrical):
    """Identification of robot ``name`` from the plan played on the plant (cached)."""
    key = (name, electrical)
    if key not in _CACHE:
        cfg = PlantConfig(encoder_cpr=CPR, noise_std=NOISE, electrical=electrical, seed=7)
        log = simulate_plan(plan, Plant(ROBOTS[name], cfg))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IdentificationWarning)
            _CACHE[key] = (log, identify(log, TABLE_I, level=0.99))
    return _CACHE[key]


# -- plan -----------------------------------------------------------------

def test_patterns_are_the_papers_triples():
    np.testing.assert_allclose(axis_pattern(TABLE_I, "v"), [0, 1, -1], atol=1e-12)
    np.testing.assert_allclose(axis_pattern(TABLE_I, "vn"), [-2, 1, 1], atol=1e-12)
    np.testing.assert_allclose(axis_pattern(TABLE_I, "w"), [1, 1, 1], atol=1e-12)


def test_breakaway_voltage_matches_the_plant():
    # independent: 2 cos(delta) k_u U = Cs_v at rest (eqs. 7, 10-12)
    k_u, _ = drive_gains(TABLE_I)
    U = breakaway_voltage(TABLE_I, "v")
    assert U == pytest.approx(TABLE_I.Cs_v / (2 * math.cos(TABLE_I.delta) * k_u))
    for axis, j in (("v", 0), ("vn", 1), ("w", 2)):
        U = breakaway_voltage(TABLE_I, axis)
        for factor, moves in ((0.98, False), (1.02, True)):
            p = Plant(TABLE_I)
            for _ in range(10):
                p.step(factor * U * axis_pattern(TABLE_I, axis))
            assert (p.state[j] != 0.0) == moves  # 2 % from Cs: far from any round-off
            # exact: an axis whose drive force (round-off of the pattern's zeros) stays below
            # its static friction is held at exactly 0 by the plant's stick rule
            assert np.all(np.delete(p.state, j) == 0.0)  # one motion at a time


def test_plan_levels_holds_and_csv(plan, tmp_path):
    tau = -1.0 / np.diag(continuous_model(TABLE_I).A)
    for j, axis in enumerate(("v", "vn", "w")):
        holds = [s for s in plan.segments if s.axis == axis and s.kind == "hold"]
        U = np.array([s.U for s in holds])
        assert (U > 0).sum() == (U < 0).sum() == 6
        assert np.abs(U).min() == pytest.approx(1.3 * breakaway_voltage(TABLE_I, axis))
        assert np.abs(np.array([s.u for s in holds])).max() == pytest.approx(0.9 * 6.0)
        assert all(s.duration_s >= 10 * tau[j] for s in holds)
    # every hold is followed by a run-down at u = 0
    for a, b in zip(plan.segments, plan.segments[1:], strict=False):
        if a.kind == "hold":
            assert b.kind == "rundown" and b.u == (0.0, 0.0, 0.0)
    f = tmp_path / "plan.csv"
    write_plan(plan, f)
    assert f.read_text().splitlines()[0] == "t_s,u1,u2,u3,segment,axis"
    back = read_plan(f)
    np.testing.assert_allclose(back.u, plan.u, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(back.t, plan.t, atol=1e-6)
    assert back.axis == plan.axis and back.T_s == pytest.approx(0.05)


def test_simulated_log_has_the_runners_format(tmp_path):
    small = design_plan(TABLE_I, levels=2, hold=0.5, axes=("v",))
    f = tmp_path / "log.csv"
    simulate_plan(small, Plant(TABLE_I, PlantConfig(encoder_cpr=CPR)), f)
    log = read_log(f)
    assert tuple(log) == COLUMNS
    np.testing.assert_allclose(log["t_s"], small.t, atol=1e-9)
    np.testing.assert_allclose(np.column_stack([log["u1"], log["u2"], log["u3"]]), small.u)
    np.testing.assert_allclose(log["uc1"], log["u1"])
    assert np.all(log["uf1"] == 0.0) and np.all(np.isnan(log["vbar"]))
    # row k's velocity is the one measured after the voltages of row k - 1
    p = Plant(TABLE_I, PlantConfig(encoder_cpr=CPR))
    for k in range(12):
        m = p.step(small.u[k])
    assert log["v"][12] == pytest.approx(m.x[0], abs=1e-9)


class _NoGuidance:
    done = False

    def references(self, t, pose, H_p):
        return np.zeros((H_p, 3))


def test_plan_player_through_the_runner_logs_the_same():
    # the runner's own log of the plan is what simulate_plan writes (same alignment)
    small = design_plan(TABLE_I, levels=2, hold=0.5, axes=("vn", "w"))
    cfg = PlantConfig(encoder_cpr=CPR, noise_std=NOISE, seed=4)
    ours = simulate_plan(small, Plant(TABLE_I, cfg))
    player = PlanPlayer(small)
    run = run_closed_loop(player, _NoGuidance(), Plant(TABLE_I, cfg), small.duration)
    assert player.done
    for key in ("t_s", "x_m", "v", "vn", "w", "u1", "u2", "u3", "uc1"):
        np.testing.assert_allclose(run[key], ours[key], atol=1e-12, err_msg=key)


# -- building blocks against independent references -----------------------

def test_sample_averages_match_quadrature():
    T, tau = 0.05, 0.13
    for x0, x_inf in ((0.0, 0.8), (1.2, -0.1), (0.5, 0.9)):
        got = response(x0, x_inf, tau, 12, T)
        t = np.linspace(0.0, 12 * T, 12 * 4000 + 1)
        x = x_inf + (x0 - x_inf) * np.exp(-t / tau)
        if x0 * x_inf < 0:
            x[np.argmax(np.sign(x) != np.sign(x0)):] = 0.0  # sticks at zero
        mid = 0.5 * (x[1:] + x[:-1])
        ref = mid.reshape(12, 4000).mean(axis=1)
        np.testing.assert_allclose(got, ref, atol=2e-4 * max(abs(x0), abs(x_inf)))


def test_drive_force_is_eqs_7_to_12():
    k_u, k_d = drive_gains(TABLE_I)
    c = math.cos(TABLE_I.delta)
    F = drive_force(TABLE_I, np.array([0.0, 2.0, -2.0]), np.array([0.5, 0.0, 0.0]))
    # F_v = 2 cos(delta) k_u U - k_d (2 cos^2 delta) v; G G' = diag(3/2, 3/2, 3 b^2)
    np.testing.assert_allclose(F, [2 * c * k_u * 2.0 - k_d * 1.5 * 0.5, 0.0, 0.0], atol=1e-12)


def test_friction_fit_is_least_squares_and_robust():
    rng = np.random.default_rng(3)
    v = np.array([0.1, 0.3, 0.6, 1.0, 1.5, -0.1, -0.3, -0.6, -1.0, -1.5])
    F = 2.0 * v + 1.2 * np.sign(v) + rng.normal(0, 0.01, v.size)
    fit = fit_friction(v, F)
    A = np.column_stack([v, np.sign(v)])
    ref, res, *_ = np.linalg.lstsq(A, F, rcond=None)
    # no residual is an outlier: the robust fit is ordinary least squares, and so its covariance
    np.testing.assert_allclose([fit.B, fit.C], ref, rtol=2e-3)
    s2 = res[0] / (v.size - 2)
    np.testing.assert_allclose(np.diag(fit.fit.cov), np.diag(s2 * np.linalg.inv(A.T @ A)),
                               rtol=0.2)
    F[3] += 0.5  # one bad segment
    fit = fit_friction(v, F)
    assert fit.B == pytest.approx(2.0, rel=0.01) and fit.C == pytest.approx(1.2, rel=0.01)
    assert fit.fit.weights[3] < 0.3 and np.all(np.delete(fit.fit.weights, 3) > 0.9)


def test_friction_fit_of_four_segments_is_least_squares():
    # 2 levels x 2 signs: 2 of the 4 points are always fitted exactly, so a robust scale
    # (MAD) would collapse and call the other 2 outliers: the interval was +-0.002 %
    rng = np.random.default_rng(11)
    v = np.array([0.0667, -0.0665, 1.4949, -1.4949])
    F = 2.0 * v + 1.2 * np.sign(v) + rng.normal(0, 2e-3, v.size)
    fit = fit_friction(v, F)
    A = np.column_stack([v, np.sign(v)])
    ref, res, *_ = np.linalg.lstsq(A, F, rcond=None)
    np.testing.assert_allclose([fit.B, fit.C], ref, rtol=1e-6)
    assert np.all(fit.fit.weights == 1.0)  # exact: 4 < 2 p + 1 points, ordinary least squares
    np.testing.assert_allclose(np.diag(fit.fit.cov), np.diag(res[0] / 2 * np.linalg.inv(A.T @ A)),
                               rtol=1e-6)


def test_static_friction_rule_keeps_cs_above_c():
    p = apply_estimates(TABLE_I, {"C_v": 2.0, "C_w": 0.001})
    assert p.Cs_v == pytest.approx(2.0 * 1.5 / 1.2) and p.Cs_w == pytest.approx(0.00125)
    assert p.Cs_vn == TABLE_I.Cs_vn
    zero = TABLE_I.replace(C_vn=0.0)
    assert apply_estimates(zero, {"C_vn": 1.3}).Cs_vn == pytest.approx(1.3)


# -- the experiments -------------------------------------------------------

@pytest.mark.parametrize("name", ROBOTS)
def test_estimates_within_tolerance(plan, name):
    """Electrical plant: B, C within 5 %, M and I_n within 10 %; B, C intervals cover."""
    truth = ROBOTS[name]
    _, res = _experiment(plan, name, electrical=True)
    for key in FRICTION:
        e = res.estimates[key]
        assert abs(e.value / getattr(truth, key) - 1) < 0.05, (key, e.value)
        assert e.covers(getattr(truth, key)), (key, e.value, e.ci)
        assert e.ci[1] - e.value < 0.10 * e.value  # informative, not just wide
    for key in ("M", "I_n"):
        assert abs(res.estimates[key].value / getattr(truth, key) - 1) < 0.10
    # the TOML is complete and loads
    assert res.params.B_w == res.estimates["B_w"].value
    assert res.params.Cs_v >= res.params.C_v


@pytest.mark.parametrize("name", ROBOTS)
def test_intervals_cover_the_truth(plan, name):
    """All eight 99 % intervals cover the truth, on the plant whose truth is exact.

    The electrical plant integrates the back-emf at first order in its step
    (current from the velocity at the start of each 1 ms step), which makes its
    effective inertia 0.2-0.4 % lower than M, I_n -- ten times the interval
    width of M, I_n here; without the armature model the plant is second order.
    Over 10 seeds per robot the 95 % intervals covered the truth in 90-100 %
    of the cases (z-scores with standard deviation 0.6-1.4).
    """
    truth = ROBOTS[name]
    _, res = _experiment(plan, name, electrical=False)
    for key in (*FRICTION, "M", "I_n"):
        e = res.estimates[key]
        assert e.covers(getattr(truth, key)), (key, e.value, e.ci, getattr(truth, key))
        assert e.level == 0.99
    for key in ("M", "I_n"):
        assert abs(res.estimates[key].value / getattr(truth, key) - 1) < 0.01


def _square(params, truth):
    res = run_closed_loop(make_controller("MPC-COMP", params), GoalGuidance(),
                          setup.robot(truth), 40.0)
    return square_metrics(res)


# The square's peak position error is not continuous in the parameters: MPC-COMP's
# sgn(measured speed) (eq. 16) decides in which period the compensation switches near a stop,
# and a 0.1 % change of B_v alone moves the high-friction robot's peak from 17.8 to 20.6 mm
# (measured; C_w -0.4 %: 21.3 mm).  So the peak is compared at the size of that jump, 5 mm,
# and against the paper's 5 cm limit; arrivals and orientation stay at their tight margins.
PEAK_JUMP_M = 0.005


def _close(a, b):
    """The stated margin: same arrivals within one sample, peak position error within
    PEAK_JUMP_M and below 5 cm, orientation error within 0.2 deg."""
    return (a["completed"] and b["completed"]
            and np.allclose(a["time_to_goal_s"], b["time_to_goal_s"], atol=0.05 + 1e-9)
            and abs(a["peak_position_error_m"] - b["peak_position_error_m"]) <= PEAK_JUMP_M
            and max(a["peak_position_error_m"], b["peak_position_error_m"]) < 0.05
            and abs(a["max_orientation_error_deg"] - b["max_orientation_error_deg"]) <= 0.2)


@pytest.mark.parametrize("name", ROBOTS)
def test_identified_parameters_track_the_square_as_the_true_ones(plan, name):
    truth = ROBOTS[name]
    _, res = _experiment(plan, name, electrical=True)
    true_m, ident_m = _square(truth, truth), _square(res.params, truth)
    assert _close(ident_m, true_m), (ident_m, true_m)
    if name != "heavy":
        # the margin is tight enough to see a wrong model: Table I on this floor
        # (high friction: legs 0.8 s slower, peak error 3.8 cm instead of 1.8 cm)
        assert not _close(_square(TABLE_I, truth), true_m)


# -- bad logs --------------------------------------------------------------

@pytest.fixture(scope="module")
def heavy_log(plan):
    return _experiment(plan, "heavy", electrical=False)[0]


def _warned(log, match, **kw):
    """identify(log) and check one of its warnings matches ``match``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = identify(log, TABLE_I, **kw)
    messages = [str(w.message) for w in caught if w.category is IdentificationWarning]
    assert any(re.search(match, m) for m in messages), messages
    assert messages == res.warnings
    return res


def test_gaps_and_nans_warn_and_stay_accurate(heavy_log):
    log = {k: v.copy() for k, v in heavy_log.items()}
    log["v"][900:905] = np.nan
    res = _warned(log, r"5 row\(s\) with NaN velocity")
    keep = np.ones(log["t_s"].size, dtype=bool)
    keep[2000:2010] = False  # a radio drop-out of 0.5 s
    gapped = {k: v[keep] for k, v in log.items()}
    res = _warned(gapped, r"1 gap\(s\) in t_s \(longest 0.55 s")
    truth = ROBOTS["heavy"]
    for key in (*FRICTION, "M", "I_n"):
        assert abs(res.estimates[key].value / getattr(truth, key) - 1) < 0.05


def test_single_sign_warns(plan):
    holds = [s.index for s in plan.segments if s.kind == "hold" and s.U < 0]
    keep = ~np.isin(plan.segment, holds)
    one_sided = type(plan)(t=plan.t[: keep.sum()], u=plan.u[keep], segment=plan.segment[keep],
                           axis=tuple(a for a, k in zip(plan.axis, keep, strict=True) if k),
                           T_s=plan.T_s)
    log = simulate_plan(one_sided, Plant(ROBOTS["heavy"], PlantConfig(encoder_cpr=CPR)))
    res = _warned(log, r"axis v: excitation of one sign only \(v > 0\)")
    assert abs(res.estimates["C_v"].value / ROBOTS["heavy"].C_v - 1) < 0.05


def test_input_delay_is_detected():
    # a one-sample radio link: the log has the commands, the wheels get them a sample later
    small = design_plan(TABLE_I, levels=3)
    truth = ROBOTS["heavy"]
    cfg = PlantConfig(encoder_cpr=CPR, noise_std=NOISE, input_delay=1, seed=2)
    log = simulate_plan(small, Plant(truth, cfg))
    res = identify(log, TABLE_I)
    # the steps from rest move one sample late; assuming 2, every window would end a
    # sample into the next segment, which the flatness test rejects: no score
    assert res.input_delay == 1 and set(res.delay_scores) == {0, 1}
    assert min(res.delay_scores, key=res.delay_scores.get) == 1
    for key in ("M", "I_n"):
        assert abs(res.estimates[key].value / getattr(truth, key) - 1) < 0.01
    # assuming no delay would make the robot look 10-20 % heavier
    wrong = _warned(log, r"input_delay = 0 given, but .* first move 1 sample", input_delay=0)
    assert wrong.estimates["M"].value > 1.1 * truth.M


def test_too_few_steady_segments_is_an_error():
    short = design_plan(TABLE_I, hold=0.4, levels=3)
    log = simulate_plan(short, Plant(ROBOTS["heavy"], PlantConfig(encoder_cpr=CPR)))
    with pytest.raises(InputError, match=r"axis v: 0 of 6 holds usable, need 4: 6 too short") \
            as exc:
        identify(log, TABLE_I)
    head = str(exc.value)[:HEAD_CHARS]  # the axis, what failed and the one fix, first
    assert "fix: omnimpc identify plan --hold" in head, head


def _short_plan_log(hold, delay=0, seed=0):
    """The v-only plan with 2 levels and short holds, played as ``omnimpc identify simulate``."""
    short = design_plan(TABLE_I, levels=2, hold=hold, axes=("v",))
    cfg = PlantConfig(electrical=True, encoder_cpr=CPR, noise_std=NOISE, input_delay=delay,
                      seed=seed)
    return short, simulate_plan(short, Plant(TABLE_I, cfg))


@pytest.mark.parametrize(("hold", "delay"), [(1.0, 0), (1.0, 1), (0.6, 0), (0.8, 1)])
def test_short_holds_are_an_error_that_says_how_long(hold, delay):
    # regression: holds of 1 s gave B_v = 2.237 (95 % CI 2.234..2.240) for B_v = 2: the
    # right delay (0) had no steady window, so delay 1 was taken, with a settling time
    # fitted on the misaligned steps (0.076 s) and the run-down's first sample in the window
    short, log = _short_plan_log(hold, delay)
    assert any(re.search(rf"hold {hold:.2f} s along v is too short.*>= 1\.10 s", n)
               for n in short.notes)
    assert "warning: hold" in short.summary()
    for inertia in (False, True):
        with pytest.raises(InputError, match=r"axis v: 0 of 4 holds usable, need 4: 4 too short "
                           rf"\(held {hold:.2f} s, need 1\.10 s: 5 tau_v = 0\.6\d s \+ 8 "
                           r"samples\); fix: omnimpc identify plan --hold 2\.0"):
            identify(log, TABLE_I, axes=("v",), inertia=inertia)


@pytest.mark.parametrize("delay", [0, 1])
def test_holds_just_long_enough_cover_the_truth(delay):
    short, log = _short_plan_log(1.2, delay)
    assert short.notes == ()
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentificationWarning)  # nothing dropped, no doubt
        res = identify(log, TABLE_I, axes=("v",), inertia=False)
    assert res.input_delay == delay
    for key in ("B_v", "C_v"):
        assert res.estimates[key].covers(getattr(TABLE_I, key)), res.estimates[key]


def test_onset_delay_reads_the_first_moving_sample():
    for delay in (0, 1):
        _, log = _short_plan_log(1.0, delay, seed=5)
        d, onsets = onset_delay(load_log(log), TABLE_I)
        assert d == delay and onsets == [delay] * len(onsets) and len(onsets) >= 2


def test_window_with_a_transient_or_a_foreign_sample_is_not_steady():
    """The flatness test against noise-free first-order samples plus noise (sampling.response).

    The old trend test (3 standard errors of the slope from the residual scatter, or
    1 % of the mean) accepted the window of the bug, mean 1.4605 for a plateau of 1.4937:
    its last sample, of the next segment, cancels the rise in the slope and inflates the
    scatter the standard error came from.
    """
    T, tau, x_ss, n = 0.05, 0.133, 1.4937, 40
    rng = np.random.default_rng(1)
    y = response(0.0, x_ss, tau, n, T) + rng.normal(0.0, 7e-4, n)

    def window(v):
        ys = np.zeros((v.size, 3))
        ys[:, 0] = v
        return Run(index=1, t0=0.0, u=np.array([0.0, 5.4, -5.4]), y=ys, axis=0, zero=False,
                   after_break=False)

    good = steady_state(window(y), 0, tau, T, x0=0.0)
    assert good.steady and good.skip == 14 and good.mean[0] == pytest.approx(x_ss, abs=3e-4)
    # a window starting 9 samples in (tau 0.076 s) and ending in the next segment
    bad = np.concatenate([y[1:20], [1.2288]])
    assert not steady_state(window(bad), 0, 0.076, T, x0=0.0).steady
    assert not steady_state(window(bad[:-1]), 0, 0.076, T, x0=0.0).steady  # still rising
    assert not steady_state(window(y[:20]), 0, 0.076, T).steady  # no transient model
    short = steady_state(window(y[:20]), 0, tau, T, x0=0.0)
    assert not short.steady and short.need_s == pytest.approx(1.1) and "hold >= 1.10 s" in \
        short.reason


def test_robot_that_never_breaks_away_is_an_error():
    # a floor with far more friction than the plan assumed: the low levels stay stuck
    sticky = ROBOTS["heavy"].replace(C_w=0.12, Cs_w=0.15)
    plan = design_plan(TABLE_I, levels=3, axes=("w",))
    log = simulate_plan(plan, Plant(sticky, PlantConfig(encoder_cpr=CPR)))
    with pytest.raises(InputError, match=r"axis w: 2 of 6 holds usable.*stayed at rest.*"
                       r"fix: raise the lowest level"):
        identify(log, TABLE_I, axes=("w",))


def test_missing_axis_and_closed_loop_logs_are_errors(heavy_log):
    # exact velocities at the sample instants: sampling="instant" (with the default
    # "average" the transient model is wrong and the flatness test rejects the holds)
    v_only = simulate_plan(design_plan(TABLE_I, levels=3, axes=("v",)), Plant(ROBOTS["heavy"]))
    with pytest.raises(InputError, match=r"axis vn: no hold .* fix: play the plan"):
        identify(v_only, TABLE_I, sampling="instant")
    res = identify(v_only, TABLE_I, axes=("v",), sampling="instant")
    assert set(res.estimates) == {"B_v", "C_v", "M"} and res.params.B_w == TABLE_I.B_w
    loop = run_closed_loop(make_controller("MPC-COMP", TABLE_I), GoalGuidance(),
                           setup.robot(TABLE_I), 40.0)
    # recognised by its voltages changing in (nearly) every driven period, which does not
    # depend on round-off; a plan changes in a few % (its holds are >= 1 s).  It goes to
    # the closed-loop estimator: the square turns the robot with its legs, so in the body
    # frame every leg drives the wheels the same way -- not both directions
    with pytest.raises(InputError, match=r"^wheel \d: not excited in both directions"):
        identify(loop.log, TABLE_I)
    frac, n = voltage_change_fraction(load_log(loop.log, TABLE_I.T_s))
    assert frac > 0.9 and n > 100
    frac, n = voltage_change_fraction(load_log(v_only, TABLE_I.T_s))
    assert frac < 0.1 and n > 100
    with pytest.raises(InputError, match=r"missing column\(s\) u1"):
        identify({k: v for k, v in heavy_log.items() if k != "u1"}, TABLE_I)
    nan = {k: (np.full_like(v, np.nan) if k in ("v", "vn", "w") else v)
           for k, v in heavy_log.items()}
    with pytest.raises(InputError, match="no finite velocity"):
        identify(nan, TABLE_I)


# -- command line ----------------------------------------------------------

def test_cli_plan_simulate_fit(tmp_path, capsys):
    truth = tmp_path / "truth.toml"
    from omnimpc import dump_params

    truth.write_text(dump_params(ROBOTS["high_friction"]))
    plan_csv, log_csv, out = tmp_path / "plan.csv", tmp_path / "log.csv", tmp_path / "robot.toml"
    assert main(["identify", "plan", "--levels", "4", "--out", str(plan_csv)]) == 0
    assert "identification plan" in capsys.readouterr().err
    assert main(["identify", "simulate", str(plan_csv), "--params", str(truth),
                 "--out", str(log_csv)]) == 0
    assert main(["identify", "fit", str(log_csv), "--out", str(out), "--plot",
                 str(tmp_path / "plots"), "--json", str(tmp_path / "fit.json")]) == 0
    report = capsys.readouterr().out
    assert "B_v" in report and "CI low" in report and "rms" in report
    got = load_params(out)
    for key in FRICTION:
        assert abs(getattr(got, key) / getattr(ROBOTS["high_friction"], key) - 1) < 0.05
    assert main(["model", "--json", "--params", str(out)]) == 0  # other commands accept it
    data = json.loads((tmp_path / "fit.json").read_text())
    assert set(data["estimates"]) == {*FRICTION, "M", "I_n"}
    for axis in ("v", "vn", "w"):
        assert (tmp_path / "plots" / f"identify_friction_{axis}.png").stat().st_size > 0
    assert (tmp_path / "plots" / "identify_transients_M.png").stat().st_size > 0
    # the short-hold plan: an error that says how long to hold, not a biased fit
    short_csv, short_log = tmp_path / "short.csv", tmp_path / "short_log.csv"
    assert main(["identify", "plan", "--levels", "2", "--hold", "1.0", "--axes", "v",
                 "--out", str(short_csv)]) == 0
    assert re.search(r"warning: hold 1\.00 s along v is too short", capsys.readouterr().err)
    assert main(["identify", "simulate", str(short_csv), "--out", str(short_log)]) == 0
    assert main(["identify", "fit", str(short_log), "--axes", "v", "--no-inertia", "--json",
                 str(tmp_path / "short.json")]) == 1
    err = capsys.readouterr().err
    assert "too short (held 1.00 s, need 1.10 s" in err, err
    # the first 200 characters of the message, after the CLI's "omnimpc: error: "
    line = next(x for x in err.splitlines() if x.startswith("omnimpc: error: "))
    assert "fix: omnimpc identify plan --hold 2.0" in line[:HEAD_CHARS + 16], err
    # the error's evidence goes to --json: every rejected hold with its samples
    data = json.loads((tmp_path / "short.json").read_text())
    assert data["error"] in err and data["axis"] == "v" and len(data["rejected"]) == 4
    assert all(len(h["y"]) == 20 for h in data["rejected"])
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,v\n0,0\n")
    assert main(["identify", "fit", str(bad)]) == 1
    assert "missing column" in capsys.readouterr().err


def test_probe_finds_a_robot_four_times_the_friction_and_twice_the_time_constant():
    """Issue 12 item 6: friction 4x and time constants 2x the prior (Table I), no hand
    edits: probe -> plan --probe -> fit recovers the truth (B, C within 5 %, M, I_n 10 %)."""
    from omnimpc.identify.probe import analyze_probe, design_probe

    truth = TABLE_I.replace(C_v=4 * 1.2, C_vn=4 * 0.8, C_w=4 * 0.0035, Cs_v=4 * 1.5,
                            Cs_vn=4 * 1.0, Cs_w=4 * 0.004375, M=3.0, I_n=0.05)
    cfg = PlantConfig(electrical=True, encoder_cpr=CPR, noise_std=NOISE, seed=5)
    probe = analyze_probe(simulate_plan(design_probe(TABLE_I), Plant(truth, cfg)), TABLE_I)
    plan = design_plan(TABLE_I, probe=probe)
    res = identify(simulate_plan(plan, Plant(truth, cfg)), TABLE_I)
    assert res.friction_model == "axis"  # the plant's friction is per body axis
    for key in FRICTION:
        assert abs(res.estimates[key].value / getattr(truth, key) - 1) < 0.05, key
    for key in ("M", "I_n"):
        assert abs(res.estimates[key].value / getattr(truth, key) - 1) < 0.10, key


# -- issue 21: steady states of real robots, messages, closed-loop logs ---------

def _hold(y_axis, axis=0, others=None):
    n = y_axis.size
    y = np.zeros((n, 3)) if others is None else np.array(others, dtype=float)
    y[:, axis] = y_axis
    u = np.array([0.0, 3.0, -3.0]) if axis == 0 else np.array([3.0, 3.0, 3.0])
    return Run(index=1, t0=0.0, u=u, y=y, axis=axis, zero=False, after_break=False)


def test_rippling_hold_is_steady_and_a_drifting_one_is_not():
    """Flat holds with coloured ripple (rollers: a few % at a period of ~3 samples, plus
    AR(1) slip noise) pass; a first-order remainder of 3 % of the level, decaying over the
    window, does not.  The reference is the construction: flat by design or not."""
    T, n, level = 0.05, 40, 0.475
    rng = np.random.default_rng(4)
    k = np.arange(n)
    flat_ok = 0
    for _ in range(50):
        ar = np.zeros(n)
        for i in range(1, n):  # AR(1), rho 0.8, sd 0.4 % of the level
            ar[i] = 0.8 * ar[i - 1] + rng.normal(0.0, 0.004 * level * 0.6)
        ripple = 0.02 * level * np.sin(2 * np.pi * k / 3.3 + rng.uniform(0, 6.3))
        # quantised like 1216-count encoders seen on v (3.6 mm/s)
        y = np.round((level + ripple + ar) / 0.0036) * 0.0036
        flat_ok += steady_state(_hold(y), 0, 0.05, T, n_tau=0.0, quantum=0.0036).steady
    assert flat_ok == 50
    drifting = level * (1.0 - 0.03 * np.exp(-k / 15.0)) + rng.normal(0.0, 5e-4, n)
    s = steady_state(_hold(drifting), 0, 0.05, T, n_tau=0.0, quantum=0.0036)
    assert not s.steady and s.reason.startswith("v still drifting")


def test_off_axis_jitter_does_not_reject_a_flat_hold():
    """The issue's robot: v flat at 0.475 m/s while w jitters by a few hundredths of a
    rad/s about zero (roller passing, slip): the v hold is steady."""
    rng = np.random.default_rng(5)
    n = 40
    others = np.zeros((n, 3))
    others[:, 2] = np.round(rng.normal(0.0, 0.03, n) / 0.01) * 0.01
    v = np.round((0.475 + rng.normal(0.0, 0.001, n)) / 0.0036) * 0.0036
    s = steady_state(_hold(v, 0, others), 0, 0.05, 0.05, n_tau=0.0, quantum=0.0036)
    assert s.steady and s.moving


def test_probe_settling_time_sees_the_slow_mode_the_rise_time_misses():
    """A step 0.9 (1 - e^{-t/0.1}) + 0.1 (1 - e^{-t/1.0}): t95 comes with the fast mode
    (~1.5 s); settled means every 8-sample mean within 1 % of the end, i.e. the slow
    mode's 0.1 e^{-t} averaged over 8 samples below 0.01: from t_k = ln(10 S), S the mean
    of e^{-j T} over j = 0..7 (the fast mode is e^{-20} by then)."""
    from omnimpc.identify.segments import settle_time

    T = 0.05
    t = (np.arange(200) + 1) * T
    y = 0.9 * (1 - np.exp(-t / 0.1)) + 0.1 * (1 - np.exp(-t / 1.0))
    t95 = t[np.argmax(y >= 0.95 * y[-1])]
    ts = settle_time(y, T)
    t_k = math.log(10.0 * np.mean(np.exp(-np.arange(8) * T)))
    # settle_time counts from the start of the first settled sample (t_k - T); the final
    # level is the last quarter's mean (e^{-7.5} off the end): one sample either way
    assert t95 < 1.6 < 2.0 < ts and ts == pytest.approx(t_k - T, abs=T + 1e-9)


def test_error_messages_say_axis_failure_and_fix_first():
    """Three deliberately bad logs: the first 200 characters name the axis or wheel,
    what failed and the fix (tests the contract of docs/identification.md sec. 6)."""
    from omnimpc.identify.result import IdentificationError

    short = simulate_plan(design_plan(TABLE_I, hold=0.4, levels=3),
                          Plant(ROBOTS["heavy"], PlantConfig(encoder_cpr=CPR)))
    sticky = simulate_plan(design_plan(TABLE_I, levels=3, axes=("w",)),
                           Plant(ROBOTS["heavy"].replace(C_w=0.12, Cs_w=0.15),
                                 PlantConfig(encoder_cpr=CPR)))
    for log, kw, want in ((short, {}, r"^axis v: 0 of 6 holds usable.*too short.*fix: "),
                          (sticky, {"axes": ("w",)}, r"^axis w: 2 of 6 holds usable.*stayed at "
                           r"rest.*fix: raise the lowest level")):
        with pytest.raises(IdentificationError) as exc:
            identify(log, TABLE_I, **kw)
        msg = str(exc.value)
        assert re.search(want, msg[:HEAD_CHARS]), msg
        assert len(msg) <= 400 and not msg.endswith("...")  # never cut by the CLI
        assert exc.value.details["rejected"] or exc.value.details["stuck"]


def _closed_loop_log(goals, seconds):
    from test_wheel_friction import WHEEL

    plant = Plant(WHEEL, PlantConfig(encoder_cpr=1216))
    ctrl = make_controller("MPC-COMP-OF", TABLE_I, encoder_cpr=1216)
    return run_closed_loop(ctrl, GoalGuidance(goals), plant, seconds).log, WHEEL


def test_closed_loop_log_gives_the_wheel_friction_with_intervals():
    """MPC-COMP-OF out and back along x and y (Table I's friction as the guess) on a plant
    with per-wheel friction: the friction the plant was given lies in the 95 % intervals
    and within 2 % (Coulomb) and 20 % (viscous)."""
    from omnimpc.guidance import Goal

    goals = (Goal(1.0, 0.0, 0.0, 0.2), Goal(0.0, 0.0, 0.0, 0.5), Goal(0.0, 1.0, 0.0, 0.2),
             Goal(0.0, 0.0, 0.0, 0.5), Goal(1.0, 1.0, 0.0, 0.5), Goal(0.0, 0.0, 0.0, 0.2))
    log, truth = _closed_loop_log(goals, 60.0)
    with pytest.warns(IdentificationWarning, match="a closed-loop run"):
        res = identify(log, TABLE_I)
    w = res.wheel
    for i in range(3):
        cw, bw = truth.C_wheel[i], truth.B_wheel[i]
        assert w.Cw_ci[i, 0] <= cw <= w.Cw_ci[i, 1] and abs(w.Cw[i] / cw - 1) < 0.02
        assert w.Bw_ci[i, 0] <= bw <= w.Bw_ci[i, 1] and abs(w.Bw[i] / bw - 1) < 0.20
    assert res.friction_model == "wheel" and res.params.C_v == 0.0
    assert res.params.Cw2 == pytest.approx(w.Cw[1])
