"""Break-away probe: measure where the robot starts to move before planning the levels.

docs/identification.md sec. 3.1.  The plan of :func:`omnimpc.identify.plan.design_plan`
puts its lowest level at ``margin`` x the break-away voltage of the given
parameters.  A robot whose friction is several times the guess (or whose
friction sits at the wheels, not on the body axes) then has half its levels
below break-away, and holds sized from the guessed time constants do not
settle.  The probe measures both first, open loop, in the plan format (so
``omnimpc run --plan`` and ``omnimpc identify simulate`` play it):

* a slow voltage ramp per body axis (pattern of :func:`axis_pattern`) and per
  wheel alone (u = U e_i), each sign, from 0 to ``ramp_top`` x saturation in
  ``ramp_s`` seconds, each followed by a run-down: the break-away voltage is
  the ramp's U one sample before the first motion (wheel speeds above
  ``motion_counts`` encoder counts per sample or 6 noise standard deviations);
* a step per axis to ``step_level`` x saturation, held ``step_s``: the time to
  reach 95 % of the step's final speed (``t95``) and the time until it stays
  within the fit's drift floor of it (``settle``, segments.settle_time), which
  bound the hold the fit needs (wheel slip makes the response slower than
  first order: a slow tail t95 does not see).

:func:`analyze_probe` reads the probe's log; ``design_plan(params, probe=...)``
then chooses the levels from the measured break-away and holds of at least
``HOLD_T95`` x t95 and the settling time plus ``MIN_WINDOW`` + 4 samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, ParameterError
from ..model import wheel_speeds
from ..params import RobotParams
from .plan import AXES, Plan, Segment, axis_pattern, saturation_voltage
from .segments import axis_quantum, load_log, settle_time

__all__ = ["WHEELS", "TARGETS", "Probe", "design_probe", "analyze_probe", "target_pattern",
           "HOLD_T95"]

WHEELS = ("wheel1", "wheel2", "wheel3")
TARGETS = AXES + WHEELS
#: a plan's hold is at least this many times the probe's 95 % rise time
HOLD_T95 = 2.5


def target_pattern(params: RobotParams, target: str) -> np.ndarray:
    """Voltage pattern of a probe target: an axis pattern, or e_i for ``wheel<i>``."""
    if target in AXES:
        return axis_pattern(params, target)
    if target in WHEELS:
        e = np.zeros(3)
        e[WHEELS.index(target)] = 1.0
        return e
    raise ParameterError("target", target, f"must be one of {', '.join(TARGETS)}")


def target_saturation(params: RobotParams, target: str) -> float:
    """Largest U of the target's pattern within +-u_max [V]."""
    if target in AXES:
        return saturation_voltage(params, target)
    return params.u_max


def design_probe(params: RobotParams, *, ramp_s: float = 6.0, ramp_top: float = 0.6,
                 rundown_s: float = 3.0, step_level: float = 0.5, step_s: float = 5.0,
                 rest: float = 1.0) -> Plan:
    """The probe as a plan (``axis`` column: the target, ``rest`` for rests).

    Parameters
    ----------
    ramp_s : float
        Length of each ramp [s] from 0 to ``ramp_top`` x saturation.
    ramp_top : float
        End of the ramps as a fraction of the saturation level, in (0, 1].
    rundown_s : float
        u = 0 after each ramp and step [s].
    step_level, step_s : float
        The per-axis step (fraction of saturation) and its length [s].
    rest : float
        Rest at the start [s] (the encoders' zero and noise).
    """
    for name, v, lo, hi in (("ramp_s", ramp_s, 0.5, 120.0), ("ramp_top", ramp_top, 0.05, 1.0),
                            ("rundown_s", rundown_s, 0.2, 60.0),
                            ("step_level", step_level, 0.05, 1.0), ("step_s", step_s, 0.5, 60.0),
                            ("rest", rest, 0.0, 60.0)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
            raise ParameterError(name, v, f"must be in [{lo:g}, {hi:g}]")
    T = params.T_s
    rows_u, rows_seg, rows_axis, segments = [], [], [], []

    def add(axis, kind, U, us, seconds):
        seg = Segment(len(segments), axis, kind, float(U), tuple(float(c) for c in us[0]),
                      len(rows_u) * T, len(us) * T, 0.0)
        segments.append(seg)
        rows_u.extend(us)
        rows_seg.extend([seg.index] * len(us))
        rows_axis.extend([axis] * len(us))

    def hold(seconds, u):
        return [np.asarray(u, dtype=float)] * max(1, math.ceil(seconds / T - 1e-9))

    if rest > 0:
        add("rest", "rest", 0.0, hold(rest, np.zeros(3)), rest)
    for target in TARGETS:
        pattern = target_pattern(params, target)
        top = ramp_top * target_saturation(params, target)
        n = max(2, math.ceil(ramp_s / T - 1e-9))
        for sign in (1.0, -1.0):
            ramp = [sign * top * (k + 1) / n * pattern for k in range(n)]
            add(target, "ramp", sign * top, ramp, ramp_s)
            add(target, "rundown", 0.0, hold(rundown_s, np.zeros(3)), rundown_s)
    for target in AXES:
        U = step_level * target_saturation(params, target)
        for sign in (1.0, -1.0):
            add(target, "step", sign * U, hold(step_s, sign * U * target_pattern(params, target)),
                step_s)
            add(target, "rundown", 0.0, hold(rundown_s, np.zeros(3)), rundown_s)
    u = np.array(rows_u, dtype=float)
    return Plan(t=np.arange(u.shape[0]) * T, u=u, segment=np.array(rows_seg, dtype=int),
                axis=tuple(rows_axis), T_s=T, segments=tuple(segments),
                notes=("break-away probe: play it, then omnimpc identify plan --probe LOG.csv",))


@dataclass
class Probe:
    """What the probe measured.

    Attributes
    ----------
    breakaway : dict target -> float
        Break-away level U of the target's pattern [V] (the larger of the two
        signs); NaN if the ramp never moved.
    t95 : dict axis -> float
        Time from the step to 95 % of its final speed [s] (NaN if not seen).
    threshold : float
        Wheel speed counted as motion [rad/s].
    notes : list of str
    settle : dict axis -> float
        Time from the step until it stays settled by the fit's own measure
        (segments.settle_time: within the drift floor of its final level) [s]:
        the slow part of the response that t95 misses.
    """

    breakaway: dict
    t95: dict
    threshold: float
    notes: list = field(default_factory=list)
    settle: dict = field(default_factory=dict)

    def summary(self) -> str:
        lines = ["break-away probe: motion = a wheel speed above "
                 f"{self.threshold:.3g} rad/s"]
        notes = list(dict.fromkeys(self.notes))  # both signs' ramps may say the same
        for t in TARGETS:
            b = self.breakaway.get(t, math.nan)
            # no number without a motion: say why (its ramps' notes), once
            ramp = f"{t}: the ramp"
            why = [n.split(": ", 1)[1] for n in notes
                   if n.startswith(ramp) and not math.isfinite(b)]
            notes = [n for n in notes if not (n.startswith(ramp) and why)]
            head = (f"break-away U = {b:.3g} V" if math.isfinite(b) else
                    "no break-away measured: " + ("; ".join(why) or "no ramp in the log"))
            lines.append(f"  {t:>6}: {head}" + (
                f", 95 % rise {self.t95[t]:.2f} s" if t in self.t95 else "") + (
                f", settled {self.settle[t]:.2f} s" if t in self.settle else ""))
        lines += [f"  note: {n}" for n in notes]
        return "\n".join(lines)


def _segments_by_target(plan_axis, seg, n):
    """(target, kind-agnostic) contiguous row ranges of the log, in order."""
    out = []
    k = 0
    while k < n:
        j = k
        while j < n and seg[j] == seg[k]:
            j += 1
        out.append((plan_axis[k], k, j))
        k = j
    return out


def analyze_probe(source, params: RobotParams, *, motion_counts: float = 3.0) -> Probe:
    """Break-away voltages and rise times from the log of :func:`design_probe`'s plan.

    The targets are recognised from the voltages (the log has no plan
    columns): rows whose voltage is a positive multiple of one target's
    pattern belong to it; ramps are the runs whose voltage changes every
    sample, steps the runs of constant voltage.
    """
    data = load_log(source, params.T_s)
    T = data.T
    u, x = data.u, data.x
    omega = wheel_speeds(params, np.nan_to_num(x))
    # noise and quantum from the samples at rest before the first voltage
    first = int(np.argmax(np.any(np.abs(np.nan_to_num(u)) > 0, axis=1)))
    rest = omega[:max(first, 1)]
    sigma = float(np.std(rest)) if rest.size > 3 else 0.0
    # one encoder count: the smallest wheel speed read above 1e-3 rad/s (the log's
    # rounding makes smaller ones)
    mags = np.abs(omega[np.isfinite(omega)])
    mags = mags[mags > 1e-3]
    quantum = float(mags.min()) if mags.size else 0.0
    thr = max(motion_counts * quantum, 6.0 * sigma, 1e-6)
    patterns = {t: target_pattern(params, t) for t in TARGETS}

    def target_of(uk):
        if not np.all(np.isfinite(uk)) or not np.any(uk != 0):
            return None, 0.0
        for t, p in patterns.items():
            scale = float(uk @ p / (p @ p))
            if np.allclose(uk, scale * p, atol=1e-4 + 1e-4 * abs(scale)):
                return t, scale
        return None, 0.0

    labels, scales = [], []
    for uk in u:
        t, s = target_of(uk)
        labels.append(t)
        scales.append(s)
    scales = np.array(scales)
    breakaway = {t: [] for t in TARGETS}
    t95, settle, notes = {}, {}, []
    q_axis = axis_quantum(quantum, params)
    k, n = 0, len(labels)
    while k < n:
        if labels[k] is None:
            k += 1
            continue
        j = k
        while j < n and labels[j] == labels[k] and np.sign(scales[j]) == np.sign(scales[k]):
            j += 1
        target = labels[k]
        seg = slice(k, j)
        const = np.allclose(scales[seg], scales[k])
        # row i's velocity is the mean over the sample before t_i: the voltage of row i
        # shows from row i + 1 on
        pattern = patterns[target]
        driven = np.abs(pattern) > 0
        w = omega[k + 1:j + 1]
        if not const and j - k > 4:  # a ramp
            # the pattern moves when every driven wheel does (a wheel alone: that wheel)
            moving = np.flatnonzero(np.all(np.abs(w[:, driven]) > thr, axis=1))
            if moving.size:
                i = max(int(moving[0]) - 1, 0)
                breakaway[target].append(abs(float(scales[k + i])))
            else:
                notes.append(f"{target}: the ramp to {abs(scales[j - 1]):.3g} V never moved")
        elif const and target in AXES and j - k > 8:  # a step
            jj = AXES.index(target)
            y = x[k + 1:j + 1, jj]
            y = y[np.isfinite(y)]
            if y.size > 8:
                final = float(np.mean(y[-max(4, y.size // 4):]))
                if abs(final) > 0:
                    reach = np.flatnonzero(np.abs(y) >= 0.95 * abs(final))
                    if reach.size:
                        t95[target] = max(t95.get(target, 0.0), float(reach[0] + 1) * T)
                    ts = settle_time(y, T, float(q_axis[jj]))
                    if math.isfinite(ts):
                        settle[target] = max(settle.get(target, 0.0), ts)
                    said = any(n.startswith(f"{target}: the step") for n in notes)
                    if ts > 0.7 * y.size * T and not said:
                        notes.append(f"{target}: the step had not settled {y.size * T:.1f} s "
                                     "after it (a slow mode): the plan's holds may be short")
        k = j
    out = {}
    for t in TARGETS:
        out[t] = max(breakaway[t]) if breakaway[t] else math.nan
    if all(math.isnan(v) for v in out.values()):
        raise InputError("the log shows no ramp of the break-away probe (omnimpc identify "
                         "probe); play the probe's plan and pass its log")
    return Probe(breakaway=out, t95=t95, threshold=thr, notes=notes, settle=settle)
