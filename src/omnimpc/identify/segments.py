"""From a run log to constant-voltage segments and their steady states.

The log is the runner's (omnimpc.log.COLUMNS): row k has time t_k, the
velocities measured at t_k -- encoder counts over [t_k - T_s, t_k] divided
by T_s, i.e. the *average* velocity over the sample that just ended -- and
the voltages commanded for [t_k, t_k + T_s).  So the voltage of row k is
seen in the velocity of row k + 1 (row k + 1 + d with a d-sample input delay).

A *segment* is a maximal run of samples with the same applied voltage and no
gap in time; sample i = 1..n of a segment starting at t_0 is the average
velocity over [t_0 + (i - 1) T_s, t_0 + i T_s].

Steady-state rule (documented in the README and the report): in a segment
exciting axis j, skip the first ``n_tau`` = 5 time constants tau_j = -1/A_jj
(first estimated from the log's steps from rest, then the identified
model's) and at least 2 samples -- for a run-down (u = 0 after motion)
skip until 2 samples after the model's stop time if that is later
(:func:`stop_time`, about 7 tau for w); the rest is the window.  A hold of
the plan therefore needs (ceil(5 tau / T_s) + ``min_window``) samples, 1.1 s
for v in Table I (``Steady.need_s``); the plan's default is 15 tau.

The segment is *steady* if the window has >= ``min_window`` finite samples
and is flat on the axis it excites (:func:`drift_test`; off-axis motion is
reported by the per-wheel stage, never rejects): the mean of its second half
differs from the mean of its first half by less than the physical floor (one
encoder count on the axis, or DRIFT_FLOOR_REL = 1 % of the level), or by no
more than noise -- Student's t times the standard error from the window's
own long-run variance (Newey-West: coloured ripple of rollers, gears and
slip is noise) -- while its quarter means are not monotone (a transient's
remainder is).  One sample far off the rest (of the next segment) rejects.
The test is on what the samples leave after the first-order transient when
the velocity at the voltage change is known (x0: the segment before was
steady, and no reversal), i.e. on y_i - x_ss - (x0 - x_ss) g_i with g_i the
samples' reading of exp(-t/tau) (sampling.sample_decay) and x_ss the
tail-corrected mean.  The skip is at least the log's own settling time
(:func:`data_settle_time`) so a slow mode the first-order tau misses is
waited out.

A steady segment is *moving* if |mean| > 4 standard errors (long-run), else *stuck*
(below break-away).  When x0 is known, the little that is left of the
first-order transient in the window is removed from the mean
(:meth:`Steady.correct_tail`; the B fit is sensitive to it).

Input delay: on a robot at rest the first sample that moves after a step
shows when the voltage took effect (:func:`onset_delay`); a wrong delay
shifts every window by a sample into the next segment or out of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.stats import t as student_t

from ..errors import InputError
from ..log import read_log
from ..model import continuous_model, drive_gains
from ..params import RobotParams, wheel_matrix
from .sampling import sample_decay

__all__ = [
    "LogData", "Run", "Steady", "load_log", "split_runs", "steady_state", "drive_force",
    "time_constants", "data_time_constant", "stop_time", "onset_delay", "N_TAU", "MIN_WINDOW",
    "voltage_change_fraction", "check_not_closed_loop", "CLOSED_LOOP_CHANGE",
    "drift_test", "DriftTest", "long_run_variance", "wheel_quantum", "axis_quantum",
    "settle_time", "data_settle_time",
]

N_TAU = 5.0  # time constants skipped after a voltage change
MIN_WINDOW = 8  # samples a steady window needs
FLAT_P = 1e-4  # flatness test: a drift above the floor passes as noise at this level
# a drift below this fraction of the level (or below one encoder count) is steady: the
# physical floor (half of it biases the mean by <= 1 %, the friction fit's B by ~5 %)
DRIFT_FLOOR_REL = 0.01
AXIS_NAMES = ("v", "vn", "w")
OUTLIER_SPREAD, OUTLIER_FLOOR = 8.0, 10.0  # a sample off by both is not of this hold
REST_FRACTION = 0.75  # a window this much exactly 0 is at rest (quantised encoders)
# A plan holds each voltage for >= 1 s (20 periods): its driven periods change voltage in
# ~1-5 % of cases; a feedback controller's change in nearly every one (100 % on the square).
# Half is far from both, so no round-off of a saturated stretch can move a log across it.
CLOSED_LOOP_CHANGE = 0.5

_REQUIRED = ("t_s", "v", "vn", "w", "u1", "u2", "u3")


@dataclass(frozen=True)
class LogData:
    """The columns identification needs, checked.

    Attributes
    ----------
    t : ndarray (N,)
        Row times [s], strictly increasing.
    x : ndarray (N, 3)
        Measured [v, v_n, w] [m/s, m/s, rad/s]; NaN where missing.
    u : ndarray (N, 3)
        Commanded voltages [V]; NaN where missing.
    T : float
        Sample time, the median time step [s].
    gap_after : ndarray (N,) of bool
        True where the step to the next row is not one sample.
    notes : list of str
        What was wrong with the log (gaps, NaN rows), for warnings.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    T: float
    gap_after: np.ndarray
    notes: list = field(default_factory=list)


@dataclass
class Run:
    """One constant-voltage segment.

    Attributes
    ----------
    index : int
        Position in the log (0, 1, ...).
    t0 : float
        Time the voltage was applied [s].
    u : ndarray (3,)
        Applied voltages [V].
    y : ndarray (n, 3)
        Sample-averaged measured velocities, sample i over [t0+(i-1)T, t0+iT].
    axis : int or None
        Excited axis (0 v, 1 v_n, 2 w); None for u = 0 or a mixed triple.
    zero : bool
        u = 0 (rest or run-down).
    after_break : bool
        A gap or a missing voltage precedes it: the state at t0 is unknown.
    """

    index: int
    t0: float
    u: np.ndarray
    y: np.ndarray
    axis: int | None
    zero: bool
    after_break: bool


@dataclass
class Steady:
    """Steady-state statistics of a run's window (see the module docstring).

    Attributes
    ----------
    steady : bool
        The window is long enough and flat.
    moving : bool
        Steady and away from zero on the run's axis.
    mean : ndarray (3,)
        Window mean of [v, v_n, w].
    se : ndarray (3,)
        Standard error of the mean.
    n : int
        Finite samples in the window.
    skip : int
        Samples skipped after the voltage change.
    reason : str
        Why not steady ("" if steady).
    samples : ndarray of int
        Sample numbers of the window in the segment.
    tail : float
        Transient remainder removed from the mean on the run's axis.
    need_s : float
        Hold [s] the rule needs for ``min_window`` samples after the skip.
    drift : float
        Second-half minus first-half mean of the window (after the
        transient remainder when it is modelled), on the run's axis.
    """

    steady: bool
    moving: bool
    mean: np.ndarray
    se: np.ndarray
    n: int
    skip: int
    reason: str = ""
    samples: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    tail: float = 0.0
    need_s: float = math.nan
    drift: float = math.nan

    def at_rest(self) -> np.ndarray:
        """Per axis: whether the window mean is zero within 4 standard errors."""
        return np.abs(self.mean) <= np.maximum(4.0 * self.se, 1e-12)

    def correct_tail(self, axis: int, x0: float, tau: float, T: float,
                     sampling: str = "average") -> None:
        """Remove what is left of the transient from the window mean on ``axis``.

        The B fit is sensitive to it: the back-emf damping k_d (GG')_jj is
        about 5 B_v, so a velocity 0.1 % low makes B_v 0.5 % high.  With
        x(t) = x_ss + (x0 - x_ss) e^{-t/tau} the window mean of the samples
        is x_ss + (x0 - x_ss) m, m the window mean of what the samples read
        of e^{-t/tau} (sampling.sample_decay); solved for x_ss.
        """
        m = float(np.mean(sample_decay(self.samples, tau, T, sampling)))
        x_ss = (self.mean[axis] - x0 * m) / (1.0 - m)
        self.tail = float(x_ss - self.mean[axis])
        self.mean = self.mean.copy()
        self.mean[axis] = x_ss


def load_log(source, T_s: float | None = None) -> LogData:
    """Read and check a log (path, or a column dict as :func:`read_log` returns).

    Rows with a NaN time are dropped; NaN velocities or voltages are kept as
    missing samples; steps in t_s other than one sample are gaps.  All of it
    is noted in ``notes``.

    Raises
    ------
    InputError
        Unreadable file, missing columns, fewer than 10 usable rows, time not
        increasing.
    """
    if isinstance(source, (str, Path)):
        try:
            cols = read_log(source)
        except OSError as exc:
            raise InputError(f"{source}: cannot read log: {exc.strerror}") from exc
        except InputError:  # read_log names the file and the line itself
            raise
        except (ValueError, StopIteration) as exc:
            raise InputError(f"{source}: not a CSV log of omnimpc: {exc}") from exc
        name = str(source)
    else:
        cols, name = source, "log"
    missing = [c for c in _REQUIRED if c not in cols]
    if missing:
        raise InputError(f"{name}: missing column(s) {', '.join(missing)} "
                         f"(identification needs {', '.join(_REQUIRED)})")
    t = np.asarray(cols["t_s"], dtype=float)
    x = np.column_stack([np.asarray(cols[c], dtype=float) for c in ("v", "vn", "w")])
    u = np.column_stack([np.asarray(cols[c], dtype=float) for c in ("u1", "u2", "u3")])
    notes = []
    ok_t = np.isfinite(t)
    if not ok_t.all():
        notes.append(f"{int((~ok_t).sum())} row(s) without a time stamp dropped")
        t, x, u = t[ok_t], x[ok_t], u[ok_t]
    if t.size < 10:
        raise InputError(f"{name}: only {t.size} usable rows; identification needs a log of "
                         "the plan (omnimpc identify plan)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise InputError(f"{name}: t_s does not increase at row {k + 1} (t = {t[k + 1]:.4g} s)")
    T = float(np.median(dt))
    if T_s is not None and abs(T - T_s) > 0.01 * T_s:
        notes.append(f"log sample time {T:.4g} s differs from T_s = {T_s:.4g} s of the "
                     "parameters; the log's is used")
    gap_after = np.zeros(t.size, dtype=bool)
    gap_after[:-1] = np.abs(dt - T) > 0.25 * T
    if gap_after.any():
        k = int(np.argmax(np.where(gap_after[:-1], dt, 0.0)))
        notes.append(f"{int(gap_after.sum())} gap(s) in t_s (longest {dt[k]:.3g} s after "
                     f"t = {t[k]:.4g} s): segments are split there and the samples across "
                     "a gap are not used")
    for what, arr in (("velocity", x), ("voltage", u)):
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            notes.append(f"{int(bad.sum())} row(s) with NaN {what} (first at t = "
                         f"{t[np.argmax(bad)]:.4g} s): those samples are not used"
                         + (" and segments are split there" if what == "voltage" else ""))
    if not np.isfinite(x).any():
        raise InputError(f"{name}: no finite velocity in the log")
    return LogData(t=t, x=x, u=u, T=T, gap_after=gap_after, notes=notes)


def voltage_change_fraction(data: LogData) -> tuple[float, int]:
    """Fraction of driven periods whose voltage differs from the period before.

    Driven: finite, not all zero, the period before in the log without a gap.
    Returns ``(fraction, periods)``; ``(0.0, 0)`` for a log that never drives.
    """
    u = data.u
    driven = np.isfinite(u).all(axis=1) & (np.abs(u).max(axis=1, initial=0.0) > 1e-9)
    follows = np.zeros(u.shape[0], dtype=bool)
    follows[1:] = driven[1:] & np.isfinite(u[:-1]).all(axis=1) & ~data.gap_after[:-1]
    n = int(follows.sum())
    if n == 0:
        return 0.0, 0
    changed = np.any(u[1:] != u[:-1], axis=1)[follows[1:]]
    return float(changed.mean()), n


def check_not_closed_loop(data: LogData, name: str = "log") -> None:
    """Refuse a feedback controller's log: it has no holds to read a steady state from.

    A closed-loop log is recognised by what makes it one -- voltages that change in
    most periods where a plan would hold them -- not by the absence of a single-axis
    segment (a saturated stretch can look like one, depending on round-off).
    """
    frac, n = voltage_change_fraction(data)
    if n and frac >= CLOSED_LOOP_CHANGE:
        raise InputError(
            f"{name}: the voltages change in {100 * frac:.0f} % of its {n} driven periods: "
            "identification needs a plan's constant-voltage holds (omnimpc identify plan, "
            "played with omnimpc run --plan), not a closed-loop run")


def _axis_of(params: RobotParams, u: np.ndarray) -> int | None:
    """Axis a voltage triple drives alone (body force G u along one axis), else None."""
    G = wheel_matrix(params.b, params.delta)
    d = np.abs(G @ u) / np.linalg.norm(G, axis=1)  # comparable across force and torque
    j = int(np.argmax(d))
    others = np.delete(d, j)
    return j if np.all(others <= 1e-3 * d[j]) else None


def split_runs(data: LogData, params: RobotParams, input_delay: int = 0) -> list[Run]:
    """Split the log into constant-voltage segments (see the module docstring).

    ``input_delay`` [samples] shifts the commanded voltages to when they act
    (1 if the log records commands sent over a one-sample radio link).
    """
    if not (isinstance(input_delay, int) and 0 <= input_delay < 10):
        raise InputError(f"input_delay = {input_delay!r}: must be an integer in 0..9")
    n = data.t.size
    u = np.full_like(data.u, np.nan)
    u[input_delay:] = data.u[: n - input_delay]
    # sample k: voltage u[k] over [t_k, t_k+1], measured in row k+1
    usable = np.isfinite(u[:-1]).all(axis=1) & ~data.gap_after[:-1]
    y = data.x[1:]
    delay_gap = np.zeros(n - 1, dtype=bool)  # with a delay, a gap also breaks the shifted rows
    for d in range(1, input_delay + 1):
        delay_gap[d:] |= data.gap_after[: n - 1 - d]
    usable &= ~delay_gap
    runs: list[Run] = []
    k, broken = 0, True
    while k < n - 1:
        if not usable[k]:
            k, broken = k + 1, True
            continue
        e = k + 1
        while e < n - 1 and usable[e] and np.array_equal(u[e], u[k]):
            e += 1
        uk = u[k].copy()
        zero = bool(np.all(np.abs(uk) < 1e-9))
        runs.append(Run(index=len(runs), t0=float(data.t[k]), u=uk, y=y[k:e].copy(),
                        axis=None if zero else _axis_of(params, uk), zero=zero,
                        after_break=broken))
        k, broken = e, False
    return runs


def time_constants(params: RobotParams) -> np.ndarray:
    """tau_j = -1/A_jj of eq. (13) [s] for the three axes."""
    return -1.0 / np.diag(continuous_model(params).A)


def stop_time(x0: float, tau: float, B: float, C: float, damping: float) -> float:
    """Time [s] a run-down (u = 0) from ``x0`` takes to reach rest.

    x_inf = -sgn(x0) C/(B + damping), t_stop = tau ln(1 + |x0|/|x_inf|);
    infinite without Coulomb friction.
    """
    if C <= 0.0:
        return math.inf
    return tau * math.log1p(abs(x0) * (B + damping) / C)


def steady_state(run: Run, axis: int, tau: float, T: float, n_tau: float = N_TAU,
                 min_window: int = MIN_WINDOW, settle_s: float = 0.0, x0: float | None = None,
                 sampling: str = "average", quantum: float = 0.0) -> Steady:
    """Apply the steady-state rule of the module docstring to ``run`` on ``axis``.

    ``quantum`` is one encoder count of velocity on ``axis`` (:func:`axis_quantum`):
    a drift below it is steady whatever the noise estimate says.

    ``settle_s`` [s] is a longer settling time if known (a run-down's stop time).
    ``x0`` is the velocity on ``axis`` at the voltage change if known (the
    segment before was steady; 0 at rest): the flatness test is then on what
    the first-order transient leaves, and the mean is tail-corrected
    (:meth:`Steady.correct_tail`) unless the velocity reverses.
    """
    skip = max(2, math.ceil(n_tau * tau / T - 1e-9), math.ceil(settle_s / T - 1e-9) + 2)
    need_s = (skip + min_window) * T
    win = run.y[skip:]
    ok = np.isfinite(win).all(axis=1)
    win = win[ok]
    n = int(win.shape[0])
    nan3 = np.full(3, np.nan)
    if n < min_window:
        return Steady(False, False, nan3, nan3, n, skip,
                      f"{n} samples after {skip * T:.2f} s of settling (need {min_window}, "
                      f"i.e. a hold >= {need_s:.2f} s)", need_s=need_s)
    mean = win.mean(axis=0)
    # standard error of the mean from the long-run variance: ripple (rollers, gears,
    # slip) is correlated from sample to sample, and an i.i.d. standard error would
    # call a rippling hold "moving" or "drifting" on noise alone
    se = np.array([math.sqrt(long_run_variance(win[:, k])[0] / n) for k in range(3)])
    samples = skip + np.flatnonzero(ok)
    y = win[:, axis]
    if np.mean(win == 0.0) >= REST_FRACTION:
        # quantised encoders at rest read exactly 0; a stray count must not make the
        # window "drifting" (its noise estimate is 0): at rest, i.e. stuck
        return Steady(True, False, mean, np.maximum(se, 0.0), n, skip,
                      samples=samples, need_s=need_s, drift=0.0)
    moving = abs(mean[axis]) > max(4.0 * se[axis], 1e-12)
    model = (x0 is not None and moving
             and (x0 == 0.0 or np.sign(x0) == np.sign(mean[axis])))  # no reversal
    if model:
        g = sample_decay(samples, tau, T, sampling)
        m = float(np.mean(g))
        x_ss = (mean[axis] - x0 * m) / (1.0 - m)
        r = y - x_ss - (x0 - x_ss) * g
    else:
        x_ss = float(mean[axis])
        r = y - x_ss
    test = drift_test(r, x_ss, quantum)
    drift = test.drift
    if test.outlier:
        return Steady(False, False, mean, se, n, skip,
                      f"a sample of {AXIS_NAMES[axis]} {test.outlier:.3g} off the rest of the "
                      f"window after {skip * T:.2f} s (of another segment: wrong input delay?)",
                      samples=samples, need_s=need_s, drift=drift)
    if not test.flat:
        return Steady(False, False, mean, se, n, skip,
                      f"{AXIS_NAMES[axis]} still drifting {skip * T:.2f} s after the voltage "
                      f"change: the window's halves differ by {drift:.3g} "
                      f"({test.z:.1f} standard errors, above {test.floor:.3g}, "
                      f"{'' if model else 'no transient model, '}{n} samples)",
                      samples=samples, need_s=need_s, drift=drift)
    s = Steady(True, moving, mean, se, n, skip, samples=samples, need_s=need_s, drift=drift)
    if model:
        s.correct_tail(axis, float(x0), tau, T, sampling)
    return s


@dataclass(frozen=True)
class DriftTest:
    """Outcome of :func:`drift_test`: is a window flat, and by how much it is not."""

    flat: bool
    drift: float     # second-half minus first-half mean
    se: float        # its standard error from the long-run variance
    floor: float     # the physical floor: a drift below it is steady
    z: float         # |drift| / se (inf for se = 0)
    outlier: float = 0.0  # a sample this far from the window's median rejected it


def long_run_variance(y: np.ndarray) -> tuple[float, int]:
    """Newey-West (Bartlett kernel) long-run variance of ``y`` about a straight line.

    var(mean of n samples) = LRV / n for stationary noise of any colour: the
    autocovariances up to lag L = ceil(sqrt(n)) count, with Bartlett weights
    1 - l/(L + 1) (never negative).  The line fitted first keeps a trend from
    passing for coloured noise; samples beyond 3.5 robust standard deviations
    of the line are clipped before it is refitted, so one foreign sample (of the
    next segment) inflates it little.  Returns ``(LRV, L)``.
    """
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    n = y.size
    if n < 4:
        return (float(np.var(y)) if n > 1 else 0.0), 0
    t = np.linspace(-1.0, 1.0, n)
    V = np.column_stack([np.ones(n), t])
    e = y - V @ np.linalg.lstsq(V, y, rcond=None)[0]
    s = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    if s > 0.0:  # clip the outliers and refit (quantised data may have s = 0: no clip)
        yc = y - e + np.clip(e, -3.5 * s, 3.5 * s)
        e = yc - V @ np.linalg.lstsq(V, yc, rcond=None)[0]
    L = min(n - 2, math.ceil(math.sqrt(n)))
    lrv = float(e @ e) / n
    for lag in range(1, L + 1):
        lrv += 2.0 * (1.0 - lag / (L + 1.0)) * float(e[lag:] @ e[:-lag]) / n
    return max(lrv, 0.0) * n / (n - 2), L


def drift_test(r: np.ndarray, level: float, quantum: float = 0.0) -> DriftTest:
    """Whether a window ``r`` (on the excited axis or wheel) is flat.

    The drift is the second-half minus first-half mean.  Below the physical
    floor -- one encoder count ``quantum`` or DRIFT_FLOOR_REL of the ``level``
    -- the window is steady.  Above it, the window is steady only if the drift
    is noise: within the critical value of Student's t (FLAT_P two-sided,
    n/(L + 1) degrees of freedom: Newey-West's variance of a short window is
    itself uncertain) times the standard error from the window's own long-run
    variance (:func:`long_run_variance`: coloured, deterministic ripple of
    rollers, gears and slip counts as the noise it is), and the four quarter
    means are not monotone (what is left of a transient decays monotonically,
    ripple does not).  A sample further from the window's median than
    OUTLIER_SPREAD robust standard deviations and OUTLIER_FLOOR floors (a
    sample of the next segment) makes it not steady either.
    """
    r = np.asarray(r, dtype=float)
    r = r[np.isfinite(r)]
    n = r.size
    h = n // 2
    drift = float(np.mean(r[n - h:]) - np.mean(r[:h]))
    lrv, L = long_run_variance(r)
    se = math.sqrt(lrv * 2.0 / h)
    floor = max(float(quantum), DRIFT_FLOOR_REL * abs(float(level)), 1e-12)
    z = abs(drift) / se if se > 0 else math.inf
    dev = np.abs(r - np.median(r))
    spread = 1.4826 * float(np.median(dev))
    # one sample far off the rest (of another segment: a wrong input delay) is not ripple
    worst = float(dev.max()) if n else 0.0
    if worst > max(OUTLIER_SPREAD * spread, OUTLIER_FLOOR * floor):
        return DriftTest(flat=False, drift=drift, se=se, floor=floor, z=math.inf,
                         outlier=worst)
    flat = abs(drift) <= floor
    if not flat and n >= 8:
        q = np.array([np.mean(c) for c in np.array_split(r, 4)])
        monotone = bool(np.all(np.diff(q) > 0) or np.all(np.diff(q) < 0))
        crit = float(student_t.ppf(1.0 - FLAT_P / 2.0, max(n / (L + 1.0), 1.0)))
        flat = z <= crit and not monotone
    return DriftTest(flat=flat, drift=drift, se=se, floor=floor, z=z)


def settle_time(y: np.ndarray, T: float, quantum: float = 0.0) -> float:
    """Time [s] after which a step response ``y`` (samples from the voltage change) stays
    settled by the steady-state rule's own measure, whatever the order of the response.

    Settled from sample k on: the mean of every MIN_WINDOW samples from k on is
    within the drift floor (one count ``quantum``, DRIFT_FLOOR_REL of the final
    level: the mean of the last quarter) plus 4 of their standard errors of the
    final level.  A slow mode (wheel slip, a second time constant) shows here,
    where a rise time to 95 % would miss it.  NaN if ``y`` is too short.
    """
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    n = y.size
    if n < 2 * MIN_WINDOW:
        return math.nan
    tail = y[-max(MIN_WINDOW, n // 4):]
    final = float(np.mean(tail))
    lrv, _ = long_run_variance(tail)
    tol = max(float(quantum), DRIFT_FLOOR_REL * abs(final)) + 4.0 * math.sqrt(lrv / MIN_WINDOW)
    m = np.convolve(y, np.ones(MIN_WINDOW) / MIN_WINDOW, mode="valid")
    off = np.flatnonzero(np.abs(m - final) > tol)
    return float((off[-1] + 1 if off.size else 0) * T)


def wheel_quantum(y: np.ndarray, params: RobotParams) -> float:
    """One encoder count of wheel speed [rad/s] the log shows: its smallest wheel speed
    above 1e-3 rad/s (0 if none)."""
    G = wheel_matrix(params.b, params.delta)
    om = np.abs(np.nan_to_num(y) @ G / params.r)
    om = om[om > 1e-3]
    return float(om.min()) if om.size else 0.0


def axis_quantum(q_wheel: float, params: RobotParams) -> np.ndarray:
    """One wheel's encoder count ``q_wheel`` [rad/s] seen on each body axis [m/s, m/s, rad/s]
    (the largest of the three wheels'; x = (G')^-1 r omega)."""
    G = wheel_matrix(params.b, params.delta)
    return q_wheel * params.r * np.abs(np.linalg.inv(G.T)).max(axis=1)


def drive_force(params: RobotParams, u: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Body drive forces [F_v, F_vn, Gamma] [N, N, N m] from voltages and velocities.

    F = G f, f = k_u u - k_d G' x (eqs. 7-12 with L_a = 0; drive_gains).  The
    motor and geometry constants are the datasheet's, not estimated.
    Accepts x of shape (3,) or (N, 3).
    """
    G = wheel_matrix(params.b, params.delta)
    k_u, k_d = drive_gains(params)
    x = np.asarray(x, dtype=float)
    return k_u * (G @ u) - k_d * (x @ (G @ G.T).T)


def data_time_constant(runs: list[Run], axis: int, T: float, tau0: float,
                       sampling: str = "average") -> float | None:
    """Time constant of axis ``axis`` from the data alone: its steps from rest.

    The settling rule needs tau before any parameter is identified, and the
    given parameters may be far off (a heavier robot settles slower).  Each
    step from rest (a u = 0 segment, then a voltage exciting ``axis``) is
    fitted by the samples of x_ss (1 - exp(-t/tau)), tau shared by all
    and x_ss per step (linear given tau: variable projection, a 1-D search
    over tau in [tau0/5, 10 tau0]).  Returns None with fewer than 2 steps.
    """
    steps = []
    for i in range(1, len(runs)):
        r, prev = runs[i], runs[i - 1]
        if r.axis != axis or r.after_break or not prev.zero or prev.y.shape[0] < 2:
            continue
        if not _at_rest(prev.y):
            continue  # not at rest before the step
        y = r.y[:, axis]
        if y.size < 8 or _at_rest(y[:, None]):
            continue  # too short, or did not break away
        steps.append(y)
    if len(steps) < 2:
        return None

    def sse(tau):
        total = 0.0
        for y in steps:
            i = np.arange(y.size)
            g = 1.0 - sample_decay(i, tau, T, sampling)
            ok = np.isfinite(y)
            x_ss = float(g[ok] @ y[ok] / (g[ok] @ g[ok]))
            total += float(np.sum((y[ok] - x_ss * g[ok]) ** 2))
        return total

    sol = minimize_scalar(sse, bounds=(tau0 / 5.0, 10.0 * tau0), method="bounded",
                          options={"xatol": 1e-4 * tau0})
    return float(sol.x)


def data_settle_time(runs: list[Run], axis: int, T: float, quantum: float = 0.0) -> float:
    """Median settling time [s] (:func:`settle_time`) of the log's steps from rest on
    ``axis`` that broke away; 0 with none.  The fit skips at least this long."""
    found = []
    for i in range(1, len(runs)):
        r, prev = runs[i], runs[i - 1]
        if r.axis != axis or r.after_break or not prev.zero or prev.y.shape[0] < 2:
            continue
        if not _at_rest(prev.y) or _at_rest(r.y[:, axis:axis + 1]):
            continue
        ts = settle_time(r.y[:, axis], T, quantum)
        if math.isfinite(ts):
            found.append(ts)
    return float(np.median(found)) if found else 0.0


def onset_delay(data: LogData, params: RobotParams, min_snr: float = 200.0,
                max_delay: int = 9) -> tuple[int | None, list[int]]:
    """Input delay [samples] the log's steps from rest show, and each step's onset.

    Split without delay, a step from rest (a u = 0 segment whose last quarter
    is at rest, then a voltage exciting one axis) reads zero in its samples
    0..d-1 and moves from sample d on, d the input delay: the robot does not
    move before the voltage acts and sample d already averages part of the
    motion.  The onset of a step is its first sample beyond max(6 sigma,
    0.1 % of its level) in the direction of the level, sigma the noise at rest
    (the rest's last quarter), the level the median of the step's second
    half.  Only steps whose level is >= ``min_snr`` sigma count (a weak step
    may read its first moving sample as noise: one sample late).  Returns
    the lower median of the onsets (None with fewer than 2 steps) and the
    onsets.
    """
    runs = split_runs(data, params, 0)
    onsets = []
    for i in range(1, len(runs)):
        r, prev = runs[i], runs[i - 1]
        if r.axis is None or r.after_break or not prev.zero or prev.y.shape[0] < 4:
            continue
        j = r.axis
        if not _at_rest(prev.y):
            continue
        rest = prev.y[-max(4, prev.y.shape[0] // 4):, j]
        rest = rest[np.isfinite(rest)]
        y = r.y[:, j]
        if rest.size < 3 or y.size < 4:
            continue
        sigma = float(np.std(rest, ddof=1))
        y = y - float(np.mean(rest))
        late = y[y.size // 2:]
        level = float(np.median(late[np.isfinite(late)])) if np.isfinite(late).any() else 0.0
        if level == 0.0 or abs(level) < min_snr * sigma:
            continue
        moved = np.flatnonzero(np.sign(y) * np.sign(level) * np.abs(y)
                               > max(6.0 * sigma, 1e-3 * abs(level)))
        if moved.size and moved[0] <= max_delay:
            onsets.append(int(moved[0]))
    if len(onsets) < 2:
        return None, onsets
    return int(np.sort(onsets)[(len(onsets) - 1) // 2]), onsets


def _at_rest(y: np.ndarray) -> bool:
    """Whether the last quarter of samples y (n, k) is zero within 4 standard errors."""
    tail = y[-max(2, y.shape[0] // 4):]
    tail = tail[np.isfinite(tail).all(axis=1)]
    if tail.shape[0] < 2:
        return False
    se = tail.std(axis=0, ddof=1) / math.sqrt(tail.shape[0])
    return bool(np.all(np.abs(tail.mean(axis=0)) <= np.maximum(4.0 * se, 1e-12)))
