"""Identification of B_v, B_vn, B_w, C_v, C_vn, C_w, M and I_n from a log.

The estimation; the result types, their assembly and the advice of the messages
are in :mod:`omnimpc.identify.result`.  The method of the paper's ref. [20]
(docs/identification.md §5), in four steps:

1. segments: the log is cut into constant-voltage segments
   (segments.split_runs) and the steady-state rule of segments.py picks the
   settled windows;
2. friction: per axis, F = B vel + C sgn(vel) on the steady states of both
   signs (friction.fit_friction), F from the datasheet's motor and geometry;
3. inertia: M from the v and v_n transients, I_n from the w ones, with B, C
   of step 2 (inertia.fit_inertia, sample-averaged like the encoders);
4. the time constants tau = -1/A_jj change with the estimates, so steps 1-3
   are repeated with the identified model until the steady windows no longer
   change (at most ``max_passes``).

Unless given, the input delay (samples between a logged voltage and its
effect: a radio link) is read from the log's steps from rest: the first
sample that moves (segments.onset_delay).  Steps 1-4 are run for 0, 1, 2
(and that delay) to report how well each fits the transients, but the
result is the onset delay's -- and if its segments are not steady (holds
too short), that is the error: another delay would shift every window by a
sample, with a wrong settling time and a sample of the next segment in it,
and give a confident, biased estimate.  Only a log without a clear step from
rest falls back to the delay whose transients fit best.

Holds too short for the steady-state rule (segments.py: 5 tau + 8 samples)
are an InputError that says how long a hold must be when too few segments
remain, an IdentificationWarning when some were dropped.

Confidence intervals are linearised ones (robust.py: Jacobian and residual
variance, Student t).  B, C: one residual per steady-state segment, Huber's
M-estimator covariance floored at the least-squares one (robust.py).  M, I_n:
the variance is cluster-robust over the transients (samples of one
transient are not independent) and widened by the uncertainty of the B, C
they were computed with (delta method, sensitivities by re-fitting with B or
C moved by one standard error).

Cs (static friction; plant only, not estimated): Cs_j = C_j x (Cs_j/C_j of
the given parameters), which keeps Cs >= C; if the given C_j is 0,
Cs_j = max(Cs_j, C_j).  The break-away levels the log shows (stuck holds
and steps from rest that moved) are reported and a Cs outside them warned.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model import drive_gains
from ..params import RobotParams, wheel_matrix
from .friction import fit_friction
from .inertia import Transient, fit_inertia
from .plan import AXES
from .result import (
    Estimate,
    FitOutcome,
    Identification,
    IdentificationError,
    IdentificationWarning,
    assemble,
    compose,
    hold_advice,
    too_few_message,
)
from .sampling import check_sampling
from .segments import (
    CLOSED_LOOP_CHANGE,
    MIN_WINDOW,
    N_TAU,
    _at_rest,
    axis_quantum,
    data_settle_time,
    data_time_constant,
    drive_force,
    load_log,
    onset_delay,
    split_runs,
    steady_state,
    stop_time,
    time_constants,
    voltage_change_fraction,
    wheel_quantum,
)

__all__ = ["IdentificationWarning", "Estimate", "Identification", "identify", "apply_estimates"]

def apply_estimates(params: RobotParams, values: dict) -> RobotParams:
    """``params`` with ``values`` (name -> float) in; Cs rescaled (module docstring)."""
    changes = dict(values)
    for ax in AXES:
        c_new = changes.get(f"C_{ax}")
        if c_new is None:
            continue
        c_old, cs_old = getattr(params, f"C_{ax}"), getattr(params, f"Cs_{ax}")
        changes[f"Cs_{ax}"] = c_new * cs_old / c_old if c_old > 0 else max(cs_old, c_new)
        changes[f"Cs_{ax}"] = max(changes[f"Cs_{ax}"], c_new)
    return params.replace(**changes)


def _damping(params: RobotParams) -> np.ndarray:
    G = wheel_matrix(params.b, params.delta)
    return drive_gains(params)[1] * np.diag(G @ G.T)


def _classify(runs, tau, params, T, n_tau, min_window, sampling, settled=(0.0, 0.0, 0.0)):
    """Steady-state statistics of every run (None for mixed triples).

    ``settled`` [s] per axis: the log's steps from rest settled this long
    (segments.data_settle_time); a hold's window starts no earlier.
    """
    damping = _damping(params)
    ys = [r.y for r in runs if r.y.size]
    quantum = axis_quantum(wheel_quantum(np.vstack(ys), params) if ys else 0.0, params)
    out = []
    for i, r in enumerate(runs):
        prev = runs[i - 1] if i > 0 and not r.after_break else None
        sp = out[i - 1] if prev is not None else None
        settle = 0.0
        if r.axis is not None:
            ax = r.axis
            settle = float(settled[ax])
        elif r.zero:
            ax = prev.axis if prev is not None and prev.axis is not None else int(np.argmax(tau))
            if prev is not None:  # a run-down: wait until the model says it stopped
                last = prev.y[np.isfinite(prev.y[:, ax]), ax]
                x0 = float(sp.mean[ax]) if sp is not None and sp.steady else (
                    float(last[-1]) if last.size else 0.0)
                settle = stop_time(x0, float(tau[ax]), params.B_body[ax], params.C_body[ax],
                                   float(damping[ax]))
                settle = min(settle, r.y.shape[0] * T)  # no Coulomb friction: never steady
        else:
            out.append(None)
            continue
        x0 = None  # velocity at the voltage change, if known
        if sp is not None and sp.steady:
            x0 = 0.0 if sp.at_rest()[ax] else float(sp.mean[ax])
        elif prev is not None and prev.zero and _at_rest(prev.y):
            x0 = 0.0  # a rest too short for a window (the plan's first): still at rest
        out.append(steady_state(r, ax, float(tau[ax]), T, n_tau, min_window, settle, x0,
                                sampling, float(quantum[ax])))
    return out


def _transients(runs, st, axes, params, tau, T, n_fit_tau):
    """Transients usable for the inertia fit (see inertia.py), per axis.

    Each keeps its first ``n_fit_tau`` time constants ``tau`` [s] of samples.
    """
    k_u, _ = drive_gains(params)
    G = wheel_matrix(params.b, params.delta)
    found = {j: [] for j in axes}
    for i in range(1, len(runs)):
        r, prev, s, sp = runs[i], runs[i - 1], st[i], st[i - 1]
        if r.after_break or s is None or sp is None or not sp.steady or not s.steady:
            continue
        j = r.axis if r.axis is not None else prev.axis
        if j is None or j not in found:
            continue
        at_rest = sp.at_rest()
        if not np.delete(at_rest, j).all():
            continue  # another axis was moving: not a single-axis transient
        x0 = 0.0 if at_rest[j] else float(sp.mean[j])
        drive = float(k_u * (G @ r.u)[j])
        if x0 == 0.0:
            if r.zero or not s.moving or np.sign(s.mean[j]) != np.sign(drive):
                continue  # a step from rest must break away in the drive's direction
            x_ss = float(s.mean[j])
        elif s.moving and np.sign(s.mean[j]) == np.sign(x0):
            x_ss = float(s.mean[j])
        elif not s.moving:
            x_ss = None  # runs down to rest: the asymptote is the model's
        else:
            continue  # a reversal: not modelled
        n = min(r.y.shape[0], max(4, math.ceil(n_fit_tau * tau[j] / T)))
        found[j].append(Transient(axis=j, x0=x0, drive=drive, y=r.y[:n, j].copy(),
                                  t0=r.t0, x_ss=x_ss))
    return found


def rejected_hold(r, s, axis, T) -> dict:
    """A hold the steady-state rule rejected, as --json and --plot show it."""
    return {"t0_s": r.t0, "axis": AXES[axis], "u": r.u.tolist(), "reason": s.reason,
            "T_s": T, "skip": int(s.skip), "drift": s.drift,
            "y": [float(v) if np.isfinite(v) else None for v in r.y[:, axis]]}


def _friction_data(runs, st, axis, params, tau, T):
    pts, stuck = [], []
    counts = {"segments": 0, "unsettled": 0, "stuck": 0, "reasons": [], "short": 0,
              "outlier": 0,
              "need_s": 0.0, "hold_s": 0.0, "tau": float(tau), "rejected": [],
              "from_probe": any(int(np.sum(np.abs(r.u) > 1e-9)) == 1 for r in runs)}
    for r, s in zip(runs, st, strict=True):
        if r.axis != axis or s is None:
            continue
        counts["segments"] += 1
        counts["hold_s"] = max(counts["hold_s"], r.y.shape[0] * T)
        if not s.steady:
            counts["unsettled"] += 1
            counts["reasons"].append(f"t = {r.t0:.2f} s: {s.reason}")
            counts["rejected"].append(rejected_hold(r, s, axis, T))
            if not math.isfinite(s.drift):  # too few samples after the skip
                counts["short"] += 1
            elif s.reason.startswith("a sample"):
                counts["outlier"] += 1
            counts["need_s"] = max(counts["need_s"], s.need_s)
            continue
        F = drive_force(params, r.u, s.mean)[axis]
        if s.moving:
            pts.append((float(s.mean[axis]), float(F), r))
        else:
            counts["stuck"] += 1
            stuck.append((float(drive_force(params, r.u, np.zeros(3))[axis]), r))
    return pts, stuck, counts


def _fit_mass(trs, fits, damping, T, m0, sampling):
    friction = {j: (f.B, f.C) for j, f in fits.items()}
    base = fit_inertia(trs, friction, damping, T, m0, sampling)
    var = float(base.fit.cov[0, 0])
    # delta method: how m moves with each axis' (B, C), times their covariance
    for j in {tr.axis for tr in trs}:
        cov = fits[j].fit.cov
        g = np.zeros(2)
        for p in range(2):
            h = math.sqrt(max(cov[p, p], 0.0))
            if h == 0.0:
                continue
            moved = dict(friction)
            bc = list(friction[j])
            bc[p] += h
            moved[j] = tuple(bc)
            g[p] = (fit_inertia(trs, moved, damping, T, base.value, sampling).value
                    - base.value) / h
        var += float(g @ cov @ g)
    return base, math.sqrt(max(var, 0.0))


def identify(source, params: RobotParams, *, axes=AXES, input_delay: int | None = None,
             sampling: str = "average", n_tau: float = N_TAU, min_window: int = MIN_WINDOW,
             min_segments: int = 4, min_transients: int = 3, n_fit_tau: float = 8.0,
             level: float = 0.95, inertia: bool = True, max_passes: int = 4,
             friction: str = "auto") -> Identification:
    """Identify friction and inertia from a log of the identification plan.

    Parameters
    ----------
    source : path or dict
        A runner/supervisor CSV log (omnimpc.log.COLUMNS), or its columns.
    params : RobotParams
        Known motor and geometry (k_u, k_d, G: the datasheet's) and the prior
        friction and inertia (start values, settling times, Cs ratio).
    axes : sequence of str
        Axes to identify; the others keep the given values.
    input_delay : int or None
        Samples between a logged voltage and its application (1 for a
        one-sample radio link if the log records the commands).  None
        (default): tried 0, 1 and 2, the one whose transients fit best (lowest
        rms residual of the inertia fits) is taken -- a wrong delay biases M
        and I_n by 10-20 % and shows as a misfit of the first samples.
    sampling : {"average", "instant"}
        How the robot samples velocity (sampling.py): "average" for encoder
        counts over the sample (the paper's robot, the simulated plant with
        ``encoder_cpr``), "instant" for speeds at the sample instant.  A
        wrong choice biases M and I_n by about T_s/(2 tau), 20 %.
    n_tau, min_window : float, int
        Steady-state rule (segments.py): skip n_tau time constants, then
        need min_window samples.
    min_segments : int
        Steady-state segments with motion needed per axis.
    min_transients : int
        Transients needed for M (v and v_n together) and for I_n.
    n_fit_tau : float
        Transient samples fitted: the first n_fit_tau time constants.
    level : float
        Confidence level of the intervals.
    inertia : bool
        Estimate M and I_n (else keep the given ones).
    max_passes : int
        Most repetitions of the segment-friction-inertia steps.
    friction : {"auto", "axis", "wheel"}
        Which friction model ``params`` of the result carries: the paper's
        per body axis (B_*, C_*), at the wheels (Cw*, Bw*, Csw*; the body-axis
        friction then 0: the same friction is not counted twice), or the one
        whose steady-state residuals are lower (docs/identification.md sec. 5.7).
        Both are always fitted when the log allows and reported.

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        Unusable log, or too few steady states on a requested axis (the
        message says what is missing).

    Warns
    -----
    IdentificationWarning
        Gaps or NaN in the log, a single sign of excitation, estimates at a
        bound or poorly determined, outlying segments, inertia not estimated.
    """
    if not 0.5 <= level < 1.0:
        raise InputError(f"level = {level!r}: must be in [0.5, 1)")
    check_sampling(sampling)
    axes = tuple(axes)
    for a in axes:
        if a not in AXES:
            raise InputError(f"axis {a!r}: must be one of {', '.join(AXES)}")
    idx = [AXES.index(a) for a in axes]
    data = load_log(source, params.T_s)
    name = str(source) if isinstance(source, (str, Path)) else "log"
    frac, driven = voltage_change_fraction(data)
    if driven and frac >= CLOSED_LOOP_CHANGE:  # a feedback controller's run: no holds
        res = _identify_closed_loop(data, params, level, input_delay or 0, name, frac)
        for n in res.warnings:
            warnings.warn(n, IdentificationWarning, stacklevel=2)
        return res
    opts = dict(idx=idx, axes=axes, sampling=sampling, n_tau=n_tau, min_window=min_window,
                min_segments=min_segments, min_transients=min_transients,
                n_fit_tau=n_fit_tau, level=level, inertia=inertia, max_passes=max_passes)
    onset, onsets = onset_delay(data, params)
    if onset is not None and sum(o == onset for o in onsets) < 2 * len(onsets) / 3:
        notes = [f"the steps from rest disagree on the input delay (first moving sample "
                 f"{', '.join(map(str, onsets))}); the transient fit decides"]
        onset = None
    else:
        notes = []
    if input_delay is not None:
        delays = (input_delay,)
        if onset is not None and onset != input_delay:
            notes.append(f"input_delay = {input_delay} given, but the log's steps from rest "
                         f"first move {onset} sample(s) after the voltage change: the windows "
                         "are shifted and the estimates biased")
    else:
        delays = tuple(sorted({0, 1, 2} | ({onset} if onset is not None else set())))
    results, errors = {}, {}
    for d in delays:
        try:
            results[d] = _identify_with_delay(data, params, d, **opts)
        except InputError as exc:
            errors[d] = exc
    if input_delay is not None or onset is not None:
        chosen = input_delay if input_delay is not None else onset
        if chosen in errors:
            raise errors[chosen]  # e.g. holds too short: no other delay may hide it
        res = results[chosen]
    elif not results:
        raise next(iter(errors.values()))
    else:
        res = results[min(results)]
    scored = [r for r in results.values() if r.inertia]
    if len(delays) > 1 and scored:
        res.delay_scores = {r.input_delay: r.transient_rms for r in scored}
        best = min(scored, key=lambda r: r.transient_rms)
        if onset is None:
            best.delay_scores, res = res.delay_scores, best
        elif best.input_delay != onset:
            notes.append(f"the transients fit best with input delay {best.input_delay}, but "
                         f"the steps from rest show {onset}; {onset} used")
    elif len(delays) > 1 and onset is None:
        notes.append("input delay not chosen: no clear step from rest and no transient "
                     f"fitted; {res.input_delay} assumed")
    res.warnings = notes + res.warnings
    _wheel_stage(res, data, params, level, friction)
    for n in res.warnings:
        warnings.warn(n, IdentificationWarning, stacklevel=2)
    return res


def _identify_closed_loop(data, params: RobotParams, level: float, input_delay: int, name: str,
                          frac: float) -> Identification:
    """Per-wheel friction of a closed-loop log (closedloop.py); the rest as given."""
    from .closedloop import fit_closed_loop

    wfit = fit_closed_loop(data, params, level=level, input_delay=input_delay, name=name)
    res = Identification(params=params, estimates={}, friction={}, inertia={}, steady=[],
                         breakaway={}, warnings=list(data.notes), T=data.T,
                         input_delay=input_delay)
    res.warnings.append(
        f"{name}: a closed-loop run (the voltages change in {100 * frac:.0f} % of the "
        f"periods): friction at the wheels from {len(wfit.points)} steady stretches; M, I_n "
        "kept as given (docs/identification.md sec. 5.8)")
    res.wheel, res.params_axis = wfit, params
    _use_wheel_friction(res, params, wfit)
    res.friction_model = "wheel"
    res.params = res.params_wheel
    return res


def _use_wheel_friction(res: Identification, params: RobotParams, wfit) -> None:
    """``res.params_wheel``: ``res.params`` with the wheel friction of ``wfit`` in and the
    body-axis friction 0 (the same friction is not counted twice); Csw by the given ratio."""
    ratio = [params.Cs_wheel[i] / params.C_wheel[i] if params.C_wheel[i] > 0 else 1.0
             for i in range(3)]
    changes = {}
    for i in range(3):
        changes[f"Cw{i + 1}"] = float(wfit.Cw[i])
        changes[f"Bw{i + 1}"] = float(wfit.Bw[i])
        changes[f"Csw{i + 1}"] = float(wfit.Cw[i] * max(ratio[i], 1.0))
    for a in AXES:
        changes.update({f"B_{a}": 0.0, f"C_{a}": 0.0, f"Cs_{a}": 0.0})
    res.params_wheel = res.params.replace(**changes)


def _wheel_shortage(pts, runs, need: int = 4) -> str:
    """The error of a per-wheel fit without enough steady points: the worst wheel first."""
    counts = []
    for i in range(3):
        om = [p.omega[i] for p in pts if p.moving[i]]
        counts.append((min(sum(o > 0 for o in om), sum(o < 0 for o in om)), i, om))
    _, i, om = min(counts)
    fwd, back = sum(o > 0 for o in om), sum(o < 0 for o in om)
    alone = any(int(np.sum(np.abs(r.u) > 1e-9)) == 1 for r in runs)
    fix = ("hold each wheel longer: omnimpc identify plan --probe PROBE-LOG.csv --hold 4"
           if alone else "plan with a probe, which adds holds of each wheel alone: omnimpc "
           "identify plan --probe PROBE-LOG.csv")
    return (f"wheel {i + 1}: {len(om)} steady hold(s) with it turning ({fwd} forward, {back} "
            f"backward), need >= {need} and both directions; fix: {fix}")


def _wheel_stage(res: Identification, data, params: RobotParams, level: float,
                 friction: str) -> None:
    """Per-wheel friction, the model comparison and the cross-axis warning (sec. 5.7)."""
    from .wheels import (
        compare_models,
        cross_axis_motion,
        fit_wheel_friction,
        wheel_steady_states,
    )

    if friction not in ("auto", "axis", "wheel"):
        raise InputError(f"friction = {friction!r}: must be auto, axis or wheel")
    runs = split_runs(data, params, res.input_delay)
    pts = wheel_steady_states(runs, params, M=res.params.M)
    ys = [r.y for r in runs if r.y.size]
    moved = cross_axis_motion(pts, params,
                              quantum=wheel_quantum(np.vstack(ys), params) if ys else 0.0)
    if moved:
        res.warnings.append(
            f"{len(moved)} single-axis hold(s) also moved other axes ({moved[0]}): the "
            "friction is not per body axis (per-axis friction cannot turn a pure v, v_n or w "
            "pattern); see the per-wheel fit")
    res.params_axis = res.params
    wfit = fit_wheel_friction(pts, params, level=level)
    if wfit is None:
        if friction == "wheel":
            raise IdentificationError(_wheel_shortage(pts, runs))
        return
    axis_BC = {AXES.index(a): (f.B, f.C) for a, f in res.friction.items()}
    res.wheel = wfit
    res.comparison = compare_models(pts, params, wfit, axis_BC if len(axis_BC) == 3 else None)
    _use_wheel_friction(res, params, wfit)
    better = res.comparison["better"]
    res.friction_model = better if friction == "auto" else friction
    if res.friction_model == "wheel":
        res.params = res.params_wheel


def _identify_with_delay(data, params, input_delay, *, idx, axes, sampling, n_tau, min_window,
                         min_segments, min_transients, n_fit_tau, level, inertia,
                         max_passes) -> Identification:
    """Steps 1-4 of the module docstring for one assumed input delay."""
    notes = list(data.notes)
    runs = split_runs(data, params, input_delay)
    T = data.T
    single = [r for r in runs if r.axis is not None]
    if not single:
        raise InputError("no segment of constant voltage exciting a single axis in the log: "
                         "identification needs the plan's triples (omnimpc identify plan), "
                         "not a closed-loop run")
    mixed = sum(1 for r in runs if r.axis is None and not r.zero)
    if mixed:
        notes.append(f"{mixed} constant-voltage segment(s) drive more than one axis; not used "
                     "by the per-axis fit (the per-wheel fit uses every steady segment)")
    damping = _damping(params)
    # settling times: from the data's steps from rest first (the given inertia
    # may be far off), then from the identified model
    tau = time_constants(params)
    for j in range(3):
        tau_data = data_time_constant(runs, j, T, float(tau[j]), sampling)
        if tau_data is not None:
            tau[j] = tau_data
    ys = [r.y for r in runs if r.y.size]
    q_axis = axis_quantum(wheel_quantum(np.vstack(ys), params) if ys else 0.0, params)
    settled = [data_settle_time(runs, j, T, float(q_axis[j])) for j in range(3)]
    current, prev_key, passes = params, None, 0
    while True:
        passes += 1
        st = _classify(runs, tau, current, T, n_tau, min_window, sampling, settled)
        key = tuple(None if s is None else (s.steady, s.moving, s.skip) for s in st)
        fits, pass_notes, points, stuck_all = {}, [], {}, {}
        for j in idx:
            name = AXES[j]
            pts, stuck, counts = _friction_data(runs, st, j, params, tau[j], T)
            counts.update(n_tau=n_tau, min_window=min_window)
            if len(pts) < min_segments:
                msg = too_few_message(name, counts, len(pts), min_segments)
                gaps = [n for n in data.notes if "NaN" in n or "gap" in n]
                if gaps and (counts["unsettled"] or counts["segments"] == 0):
                    # the log lost samples: that, not the holds, is what cut them short
                    msg = compose(f"axis {name}: {len(pts)} of {counts['segments']} holds "
                                  f"usable, need {min_segments}: the log has missing samples "
                                  "that cut them short; fix: repair or re-record the log",
                                  *gaps, msg)
                raise IdentificationError(msg, {"axis": name, "usable": len(pts),
                                                "need": min_segments,
                                                "rejected": counts["rejected"],
                                                "stuck": counts["stuck"],
                                                "tau_s": counts["tau"]})
            if counts["unsettled"]:
                pass_notes.append(
                    f"axis {name}: {counts['unsettled']} of {counts['segments']} hold(s) not "
                    f"used: {hold_advice(name, counts)} (e.g. {counts['reasons'][0]})")
            vel = np.array([p[0] for p in pts])
            force = np.array([p[1] for p in pts])
            if np.all(vel > 0) or np.all(vel < 0):
                side = "> 0" if vel[0] > 0 else "< 0"
                pass_notes.append(f"axis {name}: excitation of one sign only ({name} {side}): "
                                  f"C_{name} assumes friction symmetric in direction; run the "
                                  "plan's levels of the other sign to check")
                # one speed: equal to round-off (not np.round to 12 digits, where two equal
                # speeds 1e-16 apart can straddle a rounding boundary); then B, C are collinear
                if np.ptp(vel) <= 1e-9 * float(np.max(np.abs(vel))):
                    raise InputError(f"axis {name}: one sign and a single speed: B_{name} and "
                                     f"C_{name} cannot be separated")
            prior_B = getattr(current, f"B_{name}")
            prior_C = getattr(current, f"C_{name}")
            fits[j] = fit_friction(vel, force, prior_B, prior_C)
            points[j] = pts
            stuck_all[j] = stuck
        values = {}
        for j, f in fits.items():
            values[f"B_{AXES[j]}"] = f.B
            values[f"C_{AXES[j]}"] = f.C
        inertia_fits, inertia_std = {}, {}
        if inertia:
            trs = _transients(runs, st, idx, params, tau, T, n_fit_tau)
            groups = (("M", [j for j in (0, 1) if j in idx]), ("I_n", [2] if 2 in idx else []))
            for name, js in groups:
                if not js:
                    continue
                tr = [t for j in js for t in trs[j]]
                if len(tr) < min_transients:
                    pass_notes.append(
                        f"{name} not estimated: {len(tr)} usable transient(s) on "
                        f"{'/'.join(AXES[j] for j in js)} (need >= {min_transients}: a step "
                        "from rest or a run-down to rest right after a steady segment); "
                        f"kept {getattr(params, name)!r} from the given parameters")
                    continue
                fit, std = _fit_mass(tr, fits, damping, T, getattr(current, name), sampling)
                inertia_fits[name], inertia_std[name] = fit, std
                values[name] = fit.value
        current = apply_estimates(params, values)
        tau_model = time_constants(current)
        for j in idx:  # the model's tau where its inertia was identified
            if (j < 2 and "M" in values) or (j == 2 and "I_n" in values):
                tau[j] = tau_model[j]
        if key == prev_key or passes >= max_passes:
            break
        prev_key = key
    notes += pass_notes
    res = assemble(FitOutcome(params, current, fits, points, stuck_all, inertia_fits,
                              inertia_std, runs, st, notes, passes, T), level, axes, inertia)
    res.input_delay = input_delay
    return res


