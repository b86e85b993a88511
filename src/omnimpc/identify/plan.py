"""Excitation plan of the identification (docs/identification.md §3, the paper's ref. [20]).

Constant voltage triples excite one body motion at a time,

    v:   u = U (0, 1, -1)      F = k_u G u = (2 cos(delta) k_u U, 0, 0)
    v_n: u = U (-2, 1, 1)      F = (0, (2 + 2 sin(delta)) k_u U, 0)
    w:   u = U (1, 1, 1)       Gamma = 3 b k_u U

(G of eqs. 7-9, k_u of eqs. 10-12).  For any wheel angle the pattern of axis
j is G^-1 e_j scaled so its smallest non-zero entry is 1, which gives the
three triples above for delta = 30 deg.

For each axis and each level U (both signs, from just above break-away to
near saturation) the plan holds +U, lets the robot run down to rest (u = 0),
holds -U and runs down again.  The holds give the steady states of the
friction fit F = B vel + C sgn(vel); the steps from rest and the run-downs
are the transients the inertia is fitted on.  Alternating the sign brings
the robot back near its start after each pair.

The plan is a CSV with one row per control period, ``t_s,u1,u2,u3,segment,axis``:
row k holds the voltages to command from t_s = k T_s to (k + 1) T_s.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..contracts import ControlResult
from ..errors import InputError, ParameterError
from ..model import continuous_model, drive_gains
from ..params import RobotParams, wheel_matrix
from ..plant import Plant
from .segments import MIN_WINDOW, N_TAU

__all__ = [
    "AXES", "Plan", "Segment", "axis_pattern", "breakaway_voltage", "saturation_voltage",
    "design_plan", "write_plan", "read_plan", "simulate_plan", "PlanPlayer", "PlanGuidance",
]

AXES = ("v", "vn", "w")
PLAN_COLUMNS = ("t_s", "u1", "u2", "u3", "segment", "axis")


@dataclass(frozen=True)
class Segment:
    """One constant-voltage piece of a plan.

    Attributes
    ----------
    index : int
        Segment number (the CSV's ``segment`` column).
    axis : str
        Excited axis (``v``, ``vn``, ``w``) or ``rest``.
    kind : str
        ``hold`` (voltage U held), ``rundown`` (u = 0 after a hold) or ``rest``.
    U : float
        Level U of the pattern [V] (0 for run-downs and rest).
    u : tuple of float
        Motor voltages [V].
    start_s, duration_s : float
        Start time and length [s].
    v_ss : float
        Steady velocity the given parameters predict [m/s or rad/s] (0 if stuck).
    """

    index: int
    axis: str
    kind: str
    U: float
    u: tuple
    start_s: float
    duration_s: float
    v_ss: float


@dataclass(frozen=True)
class Plan:
    """An excitation sequence, one row per control period.

    Attributes
    ----------
    t : ndarray (N,)
        Row times k T_s [s].
    u : ndarray (N, 3)
        Voltages to command during [t_k, t_k + T_s) [V].
    segment : ndarray (N,) of int
        Segment number of each row.
    axis : tuple of str (N,)
        Excited axis of each row (``rest`` for the initial rest).
    T_s : float
        Control period [s].
    segments : tuple of Segment
        The constant-voltage pieces (empty when read back from a CSV).
    notes : tuple of str
        Warnings for the operator (holds the fit cannot use), in :meth:`summary`.
    """

    t: np.ndarray
    u: np.ndarray
    segment: np.ndarray
    axis: tuple
    T_s: float
    segments: tuple = ()
    notes: tuple = ()

    @property
    def duration(self) -> float:
        """Length of the plan [s]."""
        return float(self.t.size * self.T_s)

    def summary(self) -> str:
        """A few lines for the operator: length, levels and travel per axis."""
        lines = [f"identification plan: {len(self.segments)} segments, "
                 f"{self.duration:.1f} s at T_s = {1000 * self.T_s:.0f} ms"]
        for ax in (*AXES, "wheel1", "wheel2", "wheel3"):
            holds = [s for s in self.segments if s.axis == ax and s.kind == "hold"]
            if not holds:
                continue
            levels = sorted({abs(s.U) for s in holds})
            travel = max(abs(s.v_ss) * s.duration_s for s in holds)
            unit = "rad" if ax == "w" else "m"
            if ax.startswith("wheel"):
                lines.append(f"  {ax}: U = {', '.join(f'{x:.3g}' for x in levels)} V (both "
                             f"signs, this wheel alone), hold {holds[0].duration_s:.2f} s")
                continue
            lines.append(f"  {ax:>2}: U = {', '.join(f'{x:.3g}' for x in levels)} V (both signs), "
                         f"hold {holds[0].duration_s:.2f} s, longest travel of one hold "
                         f"~{travel:.2f} {unit} (predicted by the given parameters)")
        lines += [f"  warning: {n}" for n in self.notes]
        return "\n".join(lines)


def axis_pattern(params: RobotParams, axis: str) -> np.ndarray:
    """Voltage pattern exciting only ``axis``: G^-1 e_j, smallest non-zero entry 1.

    For delta = 30 deg: v -> (0, 1, -1), vn -> (-2, 1, 1), w -> (1, 1, 1).
    """
    j = _axis_index(axis)
    G = wheel_matrix(params.b, params.delta)
    p = np.linalg.solve(G, np.eye(3)[j])
    p[np.abs(p) < 1e-9 * np.abs(p).max()] = 0.0
    return p / np.abs(p[p != 0.0]).min()


def breakaway_voltage(params: RobotParams, axis: str) -> float:
    """Level U [V] at which the pattern's drive force equals static friction Cs at rest."""
    j = _axis_index(axis)
    G = wheel_matrix(params.b, params.delta)
    k_u, _ = drive_gains(params)
    force_per_volt = abs(float((G @ axis_pattern(params, axis))[j])) * k_u
    return float(params.Cs_body[j] / force_per_volt)


def saturation_voltage(params: RobotParams, axis: str) -> float:
    """Level U [V] at which the pattern's largest voltage reaches u_max."""
    return float(params.u_max / np.abs(axis_pattern(params, axis)).max())


def _axis_index(axis: str) -> int:
    if axis not in AXES:
        raise ParameterError("axis", axis, f"must be one of {', '.join(AXES)}")
    return AXES.index(axis)


def _levels(lo: float, hi: float, n: int, spacing: str) -> np.ndarray:
    if spacing == "geometric":
        return np.geomspace(lo, hi, n)
    if spacing == "linear":
        return np.linspace(lo, hi, n)
    raise ParameterError("spacing", spacing, "must be 'geometric' or 'linear'")


def design_plan(params: RobotParams, *, levels: int = 6, spacing: str = "geometric",
                margin: float = 1.3, top: float = 0.9, hold_tau: float = 15.0,
                min_hold: float = 1.5, w_hold_factor: float = 4.0, hold: float | None = None,
                rest: float = 1.0, axes=AXES, probe=None, wheels: bool | None = None) -> Plan:
    """The excitation sequence for the robot described by ``params``.

    Parameters
    ----------
    params : RobotParams
        Best knowledge of the robot: motor and geometry from the datasheet,
        friction and inertia guessed (Table I will do).
    levels : int
        Levels U per sign and axis (>= 2).
    spacing : {"geometric", "linear"}
        Geometric spacing puts more levels at low speed, where the Coulomb
        level C is seen best; the top levels fix the slope B.
    margin : float
        Lowest level = ``margin`` x break-away voltage (from Cs_* and k_u), > 1.
    top : float
        Highest level = ``top`` x the saturation level (u_max), in (0, 1].
    hold_tau : float
        Hold length in time constants tau_j = -1/A_jj of the model
        (continuous_model); the fit skips the first 5 tau, the rest is averaged.
    min_hold : float
        Shortest hold [s].
    w_hold_factor : float
        Rotation holds are this many times longer: turning on the spot costs no
        floor space, and the Coulomb torque C_w (0.1 % of the top torque in
        Table I) needs much more averaging than C_v, C_vn.
    hold : float or None
        Hold length [s] for every axis, overriding the three above.
    rest : float
        Rest at the start [s] (shows the encoders' zero).
    axes : sequence of str
        Axes to excite, from ``("v", "vn", "w")``.
    probe : omnimpc.identify.probe.Probe or None
        What the break-away probe measured (docs/identification.md sec. 3.1): the
        lowest level of each axis is then ``margin`` x its measured break-away,
        and every hold (and run-down) at least ``HOLD_T95`` x the measured 95 %
        rise time and the measured settling time + MIN_WINDOW + 4 samples,
        whatever the given parameters say.
    wheels : bool or None
        Also hold each wheel alone (u = U e_i, both signs, from ``margin`` x
        its measured break-away to ``top`` x u_max): the steady states of the
        per-wheel friction fit.  Default: when a probe is given.

    Returns
    -------
    Plan
        ``notes`` warns of a ``hold`` shorter than the fit's steady-state rule
        needs (5 tau of the given parameters + 8 samples).
        Each run-down lasts ``hold_tau`` time constants (at least ``min_hold``,
        and at least the stop time from the top speed plus 10 tau): long
        enough to stop (about 3 tau for v, 7 tau for w) and to show the robot
        at rest.

    Raises
    ------
    ParameterError
        Bad options, or an axis whose break-away voltage is above saturation.
    """
    if not (isinstance(levels, int) and 2 <= levels <= 50):
        raise ParameterError("levels", levels, "must be an integer in [2, 50]")
    if not (math.isfinite(margin) and 1.0 < margin <= 10.0):
        raise ParameterError("margin", margin, "must be in (1, 10] (above break-away)")
    if not (0.0 < top <= 1.0):
        raise ParameterError("top", top, "must be in (0, 1]")
    if hold is not None and not (math.isfinite(hold) and 0 < hold <= 120.0):
        raise ParameterError("hold", hold, "must be in (0, 120] s")
    if not (math.isfinite(rest) and 0 <= rest <= 120.0):
        raise ParameterError("rest", rest, "must be in [0, 120] s")
    axes = tuple(axes)
    if not axes or len(set(axes)) != len(axes):
        raise ParameterError("axes", axes, "must name each axis at most once")
    T = params.T_s
    tau = -1.0 / np.diag(continuous_model(params).A)
    k_u, k_d = drive_gains(params)
    G = wheel_matrix(params.b, params.delta)
    GGt = G @ G.T

    rows_u, rows_seg, rows_axis, segments, notes = [], [], [], [], []

    def add(axis, kind, U, u, seconds, v_ss):
        n = max(1, math.ceil(seconds / T - 1e-9))
        seg = Segment(len(segments), axis, kind, float(U), tuple(float(c) for c in u),
                      len(rows_u) * T, n * T, float(v_ss))
        segments.append(seg)
        rows_u.extend([u] * n)
        rows_seg.extend([seg.index] * n)
        rows_axis.extend([axis] * n)

    if rest > 0:
        add("rest", "rest", 0.0, np.zeros(3), rest, 0.0)
    measured = getattr(probe, "breakaway", {}) or {}
    t95 = getattr(probe, "t95", {}) or {}
    hold_t95 = 2.5
    longest = max((v for v in t95.values() if math.isfinite(v)), default=0.0)
    settled = max((v for v in (getattr(probe, "settle", {}) or {}).values()
                   if math.isfinite(v)), default=0.0)
    # the fit skips the settling (segments.settle_time) and then needs MIN_WINDOW samples
    probe_hold = max(hold_t95 * longest, settled + (MIN_WINDOW + 4) * T) \
        if probe is not None else 0.0
    hold_used = []
    for axis in axes:
        j = _axis_index(axis)
        ub = measured.get(axis, math.nan)
        # with friction at the wheels the pattern moves only once every driven wheel
        # does: U >= max_i breakaway_i / |pattern_i| (the wheels' own probe ramps)
        pat = axis_pattern(params, axis)
        per_wheel = [measured.get(f"wheel{i + 1}", math.nan) / abs(pat[i])
                     for i in range(3) if pat[i] != 0]
        per_wheel = [v for v in per_wheel if math.isfinite(v)]
        if per_wheel:
            ub = max(max(per_wheel), ub) if math.isfinite(ub) else max(per_wheel)
        lo = margin * (ub if math.isfinite(ub) else breakaway_voltage(params, axis))
        hi = top * saturation_voltage(params, axis)
        if lo >= hi:
            raise ParameterError(
                "margin", margin, f"axis {axis}: break-away needs U >= {lo:.3g} V but "
                f"saturation allows only {hi:.3g} V (check Cs_{axis}, u_max)")
        seconds = hold if hold is not None else max(max(hold_tau * tau[j], min_hold) * (
            w_hold_factor if axis == "w" else 1.0), probe_hold)
        hold_used.append(seconds)
        # run-down: stop from the top speed (segments.stop_time, ~7 tau for w), then rest
        k = params.B_body[j] + k_d * GGt[j, j]
        v_top = (top * saturation_voltage(params, axis) * abs(float(
            (k_u * G @ axis_pattern(params, axis))[j])) - params.C_body[j]) / k
        t_stop = tau[j] * math.log1p(v_top * k / params.C_body[j]) if params.C_body[j] > 0 \
            else 10.0 * tau[j]
        down = hold if hold is not None else max(hold_tau * tau[j], min_hold,
                                                 t_stop + 10.0 * tau[j], probe_hold)
        # the fit's steady-state rule (segments.py): skip 5 tau, then >= 8 samples
        need = (max(2, math.ceil(N_TAU * tau[j] / T - 1e-9)) + MIN_WINDOW) * T
        if seconds < need - 1e-9:
            notes.append(f"hold {seconds:.2f} s along {axis} is too short for the fit: it skips "
                         f"{N_TAU:g} time constants ({N_TAU * tau[j]:.2f} s) and then needs "
                         f"{MIN_WINDOW} samples, a hold >= {need:.2f} s (the time constant the "
                         "log shows decides; default 15 tau)")
        pattern = axis_pattern(params, axis)
        for U in _levels(lo, hi, levels, spacing):
            for sign in (1.0, -1.0):
                u = sign * U * pattern
                drive = float((k_u * G @ u)[j])
                # predicted steady speed: k_u (Gu)_j = (B_j + k_d (GG')_jj) v + C_j sgn(v)
                v_ss = (drive - math.copysign(params.C_body[j], drive)) / (
                    params.B_body[j] + k_d * GGt[j, j]) if abs(drive) > params.Cs_body[j] else 0.0
                add(axis, "hold", sign * U, u, seconds, v_ss)
                add(axis, "rundown", 0.0, np.zeros(3), down, 0.0)
    if wheels is None:
        wheels = probe is not None
    if wheels:  # each wheel alone: the per-wheel friction's steady states (sec. 5.7)
        seconds = hold if hold is not None else max(
            [max(hold_tau * float(np.max(tau)), min_hold), probe_hold]
            + [h for h, a in zip(hold_used, axes, strict=True) if a != "w"])
        for i in range(3):
            ub = measured.get(f"wheel{i + 1}", math.nan)
            if not math.isfinite(ub):
                # the guess: the per-wheel friction, else the largest per-axis break-away
                ub = max(params.Cs_wheel[i] * params.R_a / (params.l * params.K_t), 0.0)
                if ub == 0.0:
                    ub = max(breakaway_voltage(params, a) for a in AXES)
            lo, hi = margin * ub, top * params.u_max
            if lo >= hi:
                raise ParameterError("margin", margin, f"wheel{i + 1}: break-away needs "
                                     f"U >= {lo:.3g} V but saturation allows {hi:.3g} V")
            for U in _levels(lo, hi, levels, spacing):
                for sign in (1.0, -1.0):
                    u = np.zeros(3)
                    u[i] = sign * U
                    add(f"wheel{i + 1}", "hold", sign * U, u, seconds, 0.0)
                    add(f"wheel{i + 1}", "rundown", 0.0, np.zeros(3), seconds, 0.0)
    u = np.array(rows_u, dtype=float)
    return Plan(t=np.arange(u.shape[0]) * T, u=u, segment=np.array(rows_seg, dtype=int),
                axis=tuple(rows_axis), T_s=T, segments=tuple(segments), notes=tuple(notes))


def write_plan(plan: Plan, path: str | Path | None = None) -> str:
    """Write ``plan`` as CSV (``t_s,u1,u2,u3,segment,axis``); returns the text."""
    lines = [",".join(PLAN_COLUMNS)]
    for k in range(plan.t.size):
        u = plan.u[k]
        lines.append(f"{plan.t[k]:.6f},{u[0]:.6g},{u[1]:.6g},{u[2]:.6g},"
                     f"{int(plan.segment[k])},{plan.axis[k]}")
    text = "\n".join(lines) + "\n"
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text, encoding="utf-8")
    return text


def read_plan(path: str | Path) -> Plan:
    """Read a plan CSV written by :func:`write_plan` (or by hand).

    Raises
    ------
    InputError
        Missing columns, non-numeric or non-finite values, uneven time steps.
    """
    try:
        fh = open(path, newline="", encoding="utf-8")  # noqa: SIM115
    except OSError as exc:
        raise InputError(f"{path}: cannot read plan: {exc.strerror}") from exc
    with fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or any(c not in header for c in PLAN_COLUMNS):
            raise InputError(f"{path}: a plan needs the columns {','.join(PLAN_COLUMNS)}")
        idx = [header.index(c) for c in PLAN_COLUMNS]
        t, u, seg, axis = [], [], [], []
        for lineno, row in enumerate(reader, start=2):
            if not row:
                continue
            try:
                vals = [float(row[i]) for i in idx[:4]]
                seg.append(int(row[idx[4]]))
            except (ValueError, IndexError) as exc:
                raise InputError(f"{path}:{lineno}: not a plan row: {row!r}") from exc
            if not all(math.isfinite(v) for v in vals):
                raise InputError(f"{path}:{lineno}: non-finite value in {row!r}")
            t.append(vals[0])
            u.append(vals[1:])
            axis.append(row[idx[5]])
    if len(t) < 2:
        raise InputError(f"{path}: a plan needs at least 2 rows")
    t = np.array(t)
    dt = np.diff(t)
    T = float(np.median(dt))
    if T <= 0 or np.any(np.abs(dt - T) > 1e-6 + 1e-3 * T):
        raise InputError(f"{path}: t_s must advance by one constant control period")
    return Plan(t=t, u=np.array(u), segment=np.array(seg, dtype=int), axis=tuple(axis), T_s=T)


def simulate_plan(plan: Plan, plant: Plant, log_path: str | Path | None = None) -> dict:
    """Play ``plan`` open loop on the simulated robot; the log in the runner's format.

    It is :func:`omnimpc.loop.run_closed_loop` with :class:`PlanPlayer` as the
    controller: row k holds time t_k, the pose and the velocities measured at
    t_k (encoder counts over the sample that just ended), the truth, then the
    voltages commanded for [t_k, t_k + T_s).  The references ``vbar..wbar``
    are NaN, ``uc = u``, ``uf = 0``, status, iterations and fallback 0.

    Parameters
    ----------
    plan : Plan
        Its T_s must equal the plant's.
    plant : Plant
        Simulated robot, reset to where the run starts.
    log_path : path or None
        CSV written row by row (read back with :func:`omnimpc.log.read_log`).

    Returns
    -------
    dict
        Log columns as arrays (:meth:`omnimpc.log.CsvLog.array`).
    """
    if abs(plan.T_s - plant.params.T_s) > 1e-9:
        raise InputError(f"plan T_s = {plan.T_s} s differs from the plant's {plant.params.T_s} s")
    from ..loop import run_closed_loop

    player = PlanPlayer(plan)
    return run_closed_loop(player, PlanGuidance(player), plant, plan.duration,
                           log_path=log_path, progress=False, stop_when_done=False).log


class PlanGuidance:
    """The guidance of an open-loop plan: no references (NaN), done when the plan is."""

    def __init__(self, player: PlanPlayer) -> None:
        self.player = player

    @property
    def done(self) -> bool:
        return self.player.done

    def references(self, t: float, pose, H_p: int) -> np.ndarray:
        return np.full((H_p, 3), math.nan)


class PlanPlayer:
    """A "controller" that commands the plan's row k at its k-th step, then zeros.

    It is an :class:`omnimpc.contracts.Controller`, so the runner -- or the
    link's supervisor -- plays a plan on the simulated or the real robot
    through the same cascade and logs it in the same format.  Measurements
    and references are ignored.
    """

    H_p = 1

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.name = "identify-plan"
        self.k = 0

    def reset(self) -> None:
        """Back to the first row."""
        self.k = 0

    @property
    def done(self) -> bool:
        """Every row has been commanded."""
        return self.k >= self.plan.t.size

    def step(self, x, xbar):
        """The next row's voltages [V] (zeros after the end of the plan)."""
        u = tuple(float(c) for c in self.plan.u[self.k]) if not self.done else (0.0, 0.0, 0.0)
        self.k += 1
        return ControlResult(u=u, u_c=u)
