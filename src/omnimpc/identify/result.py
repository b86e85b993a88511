"""The result of an identification and how it is told: estimates with intervals, the
table of segments, break-away brackets, warnings and the advice of the error messages
(docs/identification.md §5-6).  The estimation itself is :mod:`omnimpc.identify.estimate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import t as student_t

from ..errors import InputError
from ..params import RobotParams
from .friction import FrictionFit
from .inertia import InertiaFit
from .plan import AXES
from .segments import drive_force

__all__ = ["IdentificationWarning", "IdentificationError", "Estimate", "Identification",
           "FitOutcome", "assemble", "too_few_message", "hold_advice", "hold_fix", "compose",
           "HEAD_CHARS"]

_UNITS = {"B_v": "N s/m", "B_vn": "N s/m", "B_w": "N m s/rad", "C_v": "N", "C_vn": "N",
          "C_w": "N m", "M": "kg", "I_n": "kg m^2"}



class IdentificationWarning(UserWarning):
    """The log allows an estimate, but something is missing or suspicious."""


@dataclass(frozen=True)
class Estimate:
    """One identified parameter.

    Attributes
    ----------
    name, unit : str
        Paper's name (``B_v``, ..., ``I_n``) and SI unit.
    value, prior : float
        Estimate, and the value of the given parameters.
    std : float
        Standard error.
    ci : tuple of float
        Confidence interval at ``level`` (lower end clipped at 0).
    level : float
        Confidence level.
    n : int
        Steady-state segments (B, C) or transients (M, I_n) used.
    estimated : bool
        False: not enough data, ``value`` is the prior.
    """

    name: str
    unit: str
    value: float
    prior: float
    std: float
    ci: tuple
    level: float
    n: int
    estimated: bool = True

    def covers(self, truth: float) -> bool:
        """Whether ``truth`` lies in the confidence interval."""
        return self.ci[0] <= truth <= self.ci[1]


@dataclass
class Identification:
    """Result of :func:`identify`.

    Attributes
    ----------
    params : RobotParams
        The given parameters with the estimates in (and Cs rescaled).
    estimates : dict name -> Estimate
    friction : dict axis name -> FrictionFit
    inertia : dict "M"/"I_n" -> InertiaFit
    steady : list of dict
        Every single-axis segment: time, axis, voltages, steady/moving, mean
        velocity, drive force, residual, reason.
    breakaway : dict axis name -> (lower, upper)
        Static friction bracket the log shows [N or N m] (NaN: not seen).
    warnings : list of str
    passes : int
        Repetitions of steps 1-3.
    T : float
        Log sample time [s].
    input_delay : int
        Samples between a logged voltage and its effect (given or chosen).
    delay_scores : dict int -> float
        When the delay was chosen: rms transient residual for each tried.
    ci_method : str
    """

    params: RobotParams
    estimates: dict[str, Estimate]
    friction: dict[str, FrictionFit]
    inertia: dict[str, InertiaFit]
    steady: list
    breakaway: dict
    warnings: list = field(default_factory=list)
    passes: int = 1
    T: float = 0.05
    input_delay: int = 0
    delay_scores: dict = field(default_factory=dict)
    wheel: object = None          # wheels.WheelFrictionFit (docs/identification.md sec. 5.7)
    comparison: dict | None = None  # wheels.compare_models: which friction model fits better
    friction_model: str = "axis"  # the model whose friction ``params`` carries
    params_axis: RobotParams | None = None   # the per-axis result (friction on the body axes)
    params_wheel: RobotParams | None = None  # the per-wheel result (friction at the wheels)
    ci_method: str = ("linearised (Jacobian, residual variance, Student t; B, C: robust "
                      "covariance floored at least squares); for M and I_n "
                      "cluster-robust over transients and widened by the B, C uncertainty")

    @property
    def transient_rms(self) -> float:
        """Rms residual of all transient samples of the inertia fits [m/s, rad/s]."""
        r = [f.fit.residuals for f in self.inertia.values()]
        return float(np.sqrt(np.mean(np.concatenate(r) ** 2))) if r else math.nan

@dataclass
class FitOutcome:
    """What the estimation hands to :func:`assemble` (one pass of friction and inertia)."""

    params: RobotParams     # the given parameters (priors)
    current: RobotParams    # with the estimates in
    fits: dict              # axis index -> FrictionFit
    points: dict            # axis index -> [(velocity, force, run)] of the steady segments
    stuck_all: dict         # axis index -> [(force, run)] of holds that stayed at rest
    inertia_fits: dict      # "M" / "I_n" -> InertiaFit
    inertia_std: dict       # "M" / "I_n" -> standard error
    runs: list              # the constant-voltage segments (segments.split_runs)
    st: list                # their steady-state statistics (segments.steady_state)
    notes: list             # warnings so far
    passes: int
    T: float


class IdentificationError(InputError):
    """A log identification cannot use: the message's first clause names the axis or
    wheel, what failed and the one fix; ``details`` holds the rest (every rejected
    hold with its samples and the test it failed), for ``--json`` and ``--plot``."""

    def __init__(self, message: str, details: dict | None = None) -> None:
        super().__init__(message)
        self.details = details or {}


#: the CLI shows this many characters of a message (cli: shorten); the head of every
#: identification message fits in HEAD_CHARS, the rest is cut at a clause, never inside
HEAD_CHARS = 200
SHOWN_CHARS = 400


def compose(head: str, *more: str, limit: int = SHOWN_CHARS) -> str:
    """``head`` then as many of the clauses ``more`` as fit in ``limit`` characters, whole;
    the clauses left out are announced (they are in --json and --plot)."""
    text, left = head, 0
    for clause in more:
        if not clause:
            continue
        if left == 0 and len(text) + 2 + len(clause) <= limit - 40:
            text += "; " + clause
        else:
            left += 1
    if left:
        text += f" (+{left} more in --json/--plot)"
    return text


def hold_fix(name: str, counts: dict) -> str:
    """The one fix for holds that did not settle along ``name`` (what the data show)."""
    tau, used = counts["tau"], counts["hold_s"]
    factor = 4.0 if name == "w" else 1.0
    rule_s = max(15.0 * tau, 1.5) * factor  # design_plan's rule, with the log's tau
    if counts["short"]:
        hold = math.ceil(max(rule_s, counts["need_s"]) * 10.0) / 10.0
        return f"omnimpc identify plan --hold {hold:.1f}"
    longer = math.ceil(max(2.0 * used, rule_s) * 10.0) / 10.0
    if counts.get("from_probe"):  # the plan was made from a probe: its holds were too short
        return (f"hold longer: omnimpc identify plan --probe PROBE-LOG.csv --hold "
                f"{longer:.1f} (the response is slower than the probe's rise time)")
    return ("plan with a probe, which measures the rise time: omnimpc identify probe, play "
            "it, omnimpc identify plan --probe PROBE-LOG.csv")


def hold_advice(name, counts):
    """Why holds along ``name`` did not settle and the fix, one clause (for warnings)."""
    if counts["short"]:
        return (f"{counts['short']} too short (held {counts['hold_s']:.2f} s, need "
                f"{counts['need_s']:.2f} s: {counts['n_tau']:g} tau_{name} = "
                f"{counts['n_tau'] * counts['tau']:.2f} s + {counts['min_window']} samples); "
                f"fix: {hold_fix(name, counts)}")
    drifting = counts["unsettled"] - counts.get("outlier", 0)
    odd = (f"{counts['outlier']} with one sample far off the rest (a slip, or a wrong input "
           "delay: fix with --input-delay)") if counts.get("outlier") else ""
    if not drifting:
        return odd
    return compose(f"{drifting} still drifting on {name} after {counts['n_tau']:g} tau_{name} "
                   f"({counts['n_tau'] * counts['tau']:.2f} s); fix: {hold_fix(name, counts)}",
                   odd)


def too_few_message(name, counts, n, need):
    """The error for too few steady holds along ``name``: what failed and the fix first."""
    segs = counts["segments"]
    if segs == 0:
        return (f"axis {name}: no hold of constant voltage excites {name} alone (need "
                f"{need}); fix: play the plan of omnimpc identify plan (its {name} triple "
                "is U x axis_pattern: (0,U,-U) v, (-2U,U,U) vn, (U,U,U) w)")
    head = f"axis {name}: {n} of {segs} holds usable, need {need}: "
    causes = []  # (count, clause with its fix)
    if counts["unsettled"]:
        causes.append((counts["unsettled"], hold_advice(name, counts)))
    if counts["stuck"]:
        fix = ("omnimpc identify plan --probe PROBE-LOG.csv --margin 2" if
               counts.get("from_probe") else "plan with a probe, which measures the "
               "break-away: omnimpc identify plan --probe PROBE-LOG.csv")
        causes.append((counts["stuck"], f"{counts['stuck']} stayed at rest (below "
                       f"break-away); fix: raise the lowest level, {fix}"))
    causes.sort(key=lambda c: -c[0])
    if not causes:
        return head + "too few distinct holds; fix: more levels (omnimpc identify plan --levels 8)"
    example = f"e.g. {counts['reasons'][0]}" if counts["reasons"] else ""
    return compose(head + causes[0][1], *(c[1] for c in causes[1:]), example)


def assemble(out: FitOutcome, level: float, axes, inertia: bool) -> Identification:
    """The :class:`Identification` of a finished fit: estimates with intervals, the
    table of segments, the break-away brackets and every warning, once each, in order."""
    params, current, fits, points = out.params, out.current, out.fits, out.points
    stuck_all, inertia_fits, inertia_std = out.stuck_all, out.inertia_fits, out.inertia_std
    runs, st, notes = out.runs, out.st, list(out.notes)
    estimates, steady_rows, breakaway = {}, [], {}
    for j, f in fits.items():
        name = AXES[j]
        half = f.fit.half_width(level)
        std = np.sqrt(np.diag(f.fit.cov))
        for p, (pname, val) in enumerate(((f"B_{name}", f.B), (f"C_{name}", f.C))):
            estimates[pname] = Estimate(pname, _UNITS[pname], val, getattr(params, pname),
                                        float(std[p]), (max(val - half[p], 0.0), val + half[p]),
                                        level, int(f.vel.size))
            rel = half[p] / val if val > 0 else math.inf
            if val <= 1e-12:
                notes.append(f"{pname} is at its bound 0: friction along {name} not seen, "
                             "or a voltage offset; check the plot")
            elif rel > 0.2:
                notes.append(f"{pname} is poorly determined: +-{100 * rel:.0f} % at "
                             f"{100 * level:.0f} % confidence (more levels, longer holds)")
        for (vel, F, r), res, w in zip(points[j], f.fit.residuals, f.fit.weights, strict=True):
            steady_rows.append({"t0_s": r.t0, "axis": name, "u": r.u.tolist(), "steady": True,
                                "moving": True, "vel": vel, "force": F, "residual": float(res),
                                "weight": float(w)})
            if w < 0.3:
                notes.append(f"axis {name}: the segment at t = {r.t0:.2f} s is an outlier "
                             f"(residual {res:.3g}); down-weighted by the robust fit")
        stuck = stuck_all[j]
        lower = max((abs(F) for F, _ in stuck), default=math.nan)
        upper = _breakaway_upper(runs, st, j, params)
        breakaway[name] = (lower, upper)
        cs = getattr(current, f"Cs_{name}")
        if (math.isfinite(lower) and cs < lower) or (math.isfinite(upper) and cs > upper):
            notes.append(f"Cs_{name} = {cs:.4g} (C_{name} scaled by the given Cs/C) is outside "
                         f"the break-away bracket the log shows ({lower:.4g}, {upper:.4g})")
        for F, r in stuck:
            steady_rows.append({"t0_s": r.t0, "axis": name, "u": r.u.tolist(), "steady": True,
                                "moving": False, "vel": 0.0, "force": F, "residual": math.nan,
                                "weight": math.nan})
    for r, s in zip(runs, st, strict=True):
        if r.axis is not None and s is not None and not s.steady and AXES[r.axis] in axes:
            steady_rows.append({"t0_s": r.t0, "axis": AXES[r.axis], "u": r.u.tolist(),
                                "steady": False, "moving": False, "vel": math.nan,
                                "force": math.nan, "residual": math.nan, "weight": math.nan,
                                "reason": s.reason})
    steady_rows.sort(key=lambda d: d["t0_s"])
    if inertia:
        for name in ("M", "I_n"):
            if name not in inertia_fits:
                continue
            fit, std = inertia_fits[name], inertia_std[name]
            qq = float(student_t.ppf(0.5 + level / 2.0, max(fit.fit.dof, 1)))
            val = fit.value
            estimates[name] = Estimate(name, _UNITS[name], val, getattr(params, name), std,
                                       (max(val - qq * std, 0.0), val + qq * std), level,
                                       len(fit.transients))
            if qq * std > 0.2 * val:
                notes.append(f"{name} is poorly determined: +-{100 * qq * std / val:.0f} % at "
                             f"{100 * level:.0f} % confidence (more transients)")
    # report each warning once, in order
    seen, unique = set(), []
    for n in notes:
        if n not in seen:
            seen.add(n)
            unique.append(n)
    return Identification(params=current, estimates=estimates, friction={AXES[j]: f for j, f in
                          fits.items()}, inertia=inertia_fits, steady=steady_rows,
                          breakaway=breakaway, warnings=unique, passes=out.passes, T=out.T)


def _breakaway_upper(runs, st, j, params) -> float:
    """Smallest |drive force| at rest that made axis j move (a step from rest) [N or N m]."""
    best = math.nan
    for i in range(1, len(runs)):
        r, s, sp = runs[i], st[i], st[i - 1]
        if (r.axis != j or r.after_break or s is None or sp is None or not sp.steady
                or sp.moving or not s.steady or not s.moving):
            continue
        F = abs(float(drive_force(params, r.u, np.zeros(3))[j]))
        best = F if not math.isfinite(best) else min(best, F)
    return best
