"""The fast closed loop: whole runs of the cascade in C, in batches (sim/.../loop.h).

:func:`run_batch` runs :class:`FastRun` descriptions - a controller that runs in
C, a guidance, the simulated robot's parameters and options - through
``oms_run_batch`` of the shared library ``libomnimpc_sim`` (built with the
package by CMake, loaded with ctypes).  Each run is what
:func:`omnimpc.loop.run_closed_loop` does with the same objects - the guidance of
eqs. (30)-(32) (:class:`~omnimpc.guidance.GoalGuidance`, :class:`~omnimpc.guidance.PathGuidance`
on a circle or a figure eight, :class:`~omnimpc.guidance.VelocityProfile` of a
:class:`~omnimpc.guidance.SineProfile` or :class:`~omnimpc.guidance.StepProfile`),
``omc_step`` of core/src/mpc.c, the C plant of firmware/sim/omc_plant.c -
with the same log (``tests/test_fastloop.py`` compares them) and the metrics
of :mod:`omnimpc.sweep.metrics` computed in C as the run goes.

Controllers that run in C: every :class:`omnimpc.mpc.MPCComp` (MPC-COMP,
MPC-COMP-REF, MPC-NOCOMP, MPC-COMP-W, MPC-COMP-OF and any tuning) except
``ubar="given"``, and the PID baseline.  Another controller needs a C adapter (an
``oms_controller``) and an entry in :data:`ADAPTERS`.  MPC-LMI runs in
:func:`omnimpc.loop.run_closed_loop`.

Wheel-speed noise is drawn here from the generator omnimpc.plant uses
(``numpy.random.default_rng(seed)``, three draws per sample) and passed to C.
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _core
from .errors import ParameterError
from .guidance import (
    CirclePath,
    FigureEightPath,
    GoalGuidance,
    PathGuidance,
    SineProfile,
    StepProfile,
    VelocityProfile,
)
from .log import COLUMNS
from .mpc import MPCComp
from .params import RobotParams
from .plant import PlantConfig
from .threads import one_core

__all__ = ["FastRun", "FastResult", "run_batch", "supports", "library", "ADAPTERS",
           "MAX_GOALS"]

MAX_GOALS = 16
_D3 = ctypes.c_double * 3


class _PlantParams(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in (
        "M", "I_n", "b", "r", "delta", "l", "L_a", "R_a", "K_v", "K_t", "B_v", "B_vn", "B_w",
        "C_v", "C_vn", "C_w", "Cs_v", "Cs_vn", "Cs_w", "u_max", "T_s")]


class _PlantConfig(ctypes.Structure):
    _fields_ = [("dt", ctypes.c_double), ("electrical", ctypes.c_int),
                ("encoder_cpr", ctypes.c_uint32), ("input_delay", ctypes.c_int)]


class _Guidance(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("T_s", ctypes.c_double), ("n_goals", ctypes.c_int),
                ("goals", (ctypes.c_double * 4) * MAX_GOALS), ("start", ctypes.c_double * 2),
                ("tolerance", ctypes.c_double), ("k_p", ctypes.c_double),
                ("k_theta", ctypes.c_double), ("radius", ctypes.c_double),
                ("speed", ctypes.c_double), ("centre", ctypes.c_double * 2),
                ("tangent", ctypes.c_int), ("size", ctypes.c_double),
                ("period", ctypes.c_double), ("amplitude", ctypes.c_double),
                ("first", _D3), ("second", _D3), ("step_s", ctypes.c_double)]


class _Controller(ctypes.Structure):
    _fields_ = [("hp", ctypes.c_int), ("self", ctypes.c_void_p), ("step", ctypes.c_void_p),
                ("reset", ctypes.c_void_p)]


_DP = ctypes.POINTER(ctypes.c_double)


class _MPCSpec(ctypes.Structure):
    _fields_ = [("hp", ctypes.c_int), ("hu", ctypes.c_int), ("bound_all", ctypes.c_int),
                ("compensate", ctypes.c_int), ("sign_mode", ctypes.c_int),
                ("ubar_mode", ctypes.c_int), ("sign_threshold", _D3),
                ("u_max", ctypes.c_double), ("method", ctypes.c_int),
                ("max_iter", ctypes.c_int), ("tol", ctypes.c_double), ("tau", ctypes.c_double),
                ("polish", ctypes.c_int), ("F", _DP), ("Mss", _DP), ("Hr", _DP), ("Gr", _DP),
                ("Pz", _DP), ("Pp", _DP), ("sign_on", _D3), ("sign_off", _D3),
                ("sign_ref", _D3), ("S", _DP), ("observer", ctypes.c_int),
                ("d_max", ctypes.c_double), ("Ad", _DP), ("Bd", _DP), ("L", _DP)]


class _PIDSpec(ctypes.Structure):
    _fields_ = [("Kp", _D3), ("Ki", _D3), ("Kd", _D3), ("mix", ctypes.c_double * 9),
                ("F", ctypes.c_double * 9), ("friction_feedforward", ctypes.c_int),
                ("u_max", ctypes.c_double), ("T_s", ctypes.c_double)]


class _PID(ctypes.Structure):
    _fields_ = [("spec", _PIDSpec), ("integral", _D3), ("e_prev", _D3),
                ("have_prev", ctypes.c_int)]


class _Run(ctypes.Structure):
    _fields_ = [("plant", _PlantParams), ("config", _PlantConfig), ("guide", _Guidance),
                ("pose0", _D3), ("duration", ctypes.c_double),
                ("stop_when_done", ctypes.c_int), ("settle_time", ctypes.c_double),
                ("noise", _DP), ("noise_rows", ctypes.c_long)]


_G = ctypes.c_double * MAX_GOALS


class _Metrics(ctypes.Structure):
    _fields_ = [("rows", ctypes.c_long), ("completed", ctypes.c_int),
                ("n_arrivals", ctypes.c_int), ("arrivals", _G), ("max_abs_u", ctypes.c_double),
                ("nonfinite", ctypes.c_int), ("fallbacks", ctypes.c_int),
                ("max_iterations", ctypes.c_int), ("max_status", ctypes.c_int),
                ("peak_position_error", ctypes.c_double),
                ("max_orientation_error_deg", ctypes.c_double),
                ("heading_step_deg", _G), ("settling_time", _G),
                ("error_at_arrival_deg", _G), ("overshoot_deg", _G),
                ("rms_position_error", ctypes.c_double),
                ("max_position_error", ctypes.c_double),
                ("max_heading_error_deg", ctypes.c_double),
                ("deadzone_width", ctypes.c_double), ("deadzone_span", ctypes.c_double),
                ("steady_error", _D3 * 2), ("settling_time_step", ctypes.c_double * 2),
                ("stall_s", ctypes.c_double), ("stalled", ctypes.c_int),
                ("max_abs_w", ctypes.c_double), ("max_abs_wbar", ctypes.c_double),
                ("spin", ctypes.c_int)]


N_COLUMNS = len(COLUMNS)
_LIB = None
#: wall time [s] of the last oms_run_batch call alone (the C loop, without the binding)
last_batch_seconds = 0.0


def library() -> ctypes.CDLL:
    """``libomnimpc_sim``, installed beside ``omnimpc._core`` (loaded once)."""
    global _LIB
    if _LIB is not None:
        return _LIB
    here = [Path(_core.__file__).parent, Path(__file__).parent]
    found = [p for d in here for p in sorted(d.glob("libomnimpc_sim*"))]
    if not found:
        raise ParameterError("fast loop", "libomnimpc_sim", "not built: run `make all` "
                             "(or pip install .) to build the package's C libraries")
    lib = ctypes.CDLL(str(found[0]))
    for name, struct in (("oms_sizeof_run", _Run), ("oms_sizeof_metrics", _Metrics),
                         ("oms_sizeof_controller", _Controller), ("oms_sizeof_pid", _PID)):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_ulong
        if fn() != ctypes.sizeof(struct):  # the header and this mirror must agree
            raise RuntimeError(f"{name}: C {fn()} bytes, ctypes {ctypes.sizeof(struct)}")
    lib.oms_mpc_size.restype = ctypes.c_size_t
    lib.oms_mpc_size.argtypes = [ctypes.POINTER(_MPCSpec)]
    lib.oms_mpc_init.restype = ctypes.c_int
    lib.oms_mpc_init.argtypes = [ctypes.POINTER(_MPCSpec), ctypes.c_void_p, ctypes.c_size_t,
                                 ctypes.POINTER(_Controller)]
    lib.oms_pid_init.restype = ctypes.c_int
    lib.oms_pid_init.argtypes = [ctypes.POINTER(_PIDSpec), ctypes.POINTER(_PID),
                                 ctypes.POINTER(_Controller)]
    lib.oms_run_batch.restype = ctypes.c_int
    lib.oms_run_batch.argtypes = [ctypes.c_int, ctypes.POINTER(_Run),
                                  ctypes.POINTER(_Controller), ctypes.POINTER(_DP),
                                  ctypes.c_long, ctypes.POINTER(_Metrics),
                                  ctypes.POINTER(ctypes.c_int)]
    _LIB = lib
    return lib


# ---- controllers -----------------------------------------------------------------
def _ptr(a):
    return None if a is None else a.ctypes.data_as(_DP)


def _mpc_adapter(ctrl: MPCComp, keep: list) -> _Controller:
    """An omc_controller in numpy-owned memory, set up with MPCComp's data (the robust
    sign's thresholds and map, the observer's model and gain included)."""
    d = ctrl.data
    arrays = {**d.arrays(), **{k: v for k, v in d.config_extra.items()
                               if k.startswith("sign_")}}
    arrays = {k: None if v is None else np.ascontiguousarray(v, dtype=float)
              for k, v in arrays.items()}
    keep.extend(a for a in arrays.values() if a is not None)
    spec = _MPCSpec(hp=d.hp, hu=d.hu, bound_all=d.bound_all, compensate=d.compensate,
                    sign_mode=d.sign_mode, ubar_mode=d.ubar_mode,
                    sign_threshold=_D3(*map(float, d.sign_threshold)), u_max=d.u_max,
                    method=d.method, max_iter=d.max_iter, tol=d.tol, tau=d.tau,
                    polish=d.polish, observer=int(d.config_extra.get("observer", 0)),
                    d_max=float(d.config_extra.get("d_max", 0.0)))
    for name in ("F", "Mss", "Hr", "Gr", "Pz", "Pp", "S", "Ad", "Bd", "L"):
        setattr(spec, name, _ptr(arrays.get(name)))
    for name in ("sign_on", "sign_off", "sign_ref"):
        if arrays.get(name) is not None:
            setattr(spec, name, _D3(*map(float, arrays[name])))
    lib = library()
    size = lib.oms_mpc_size(ctypes.byref(spec))
    mem = np.zeros(size // 8 + 1)  # float64: 8-byte aligned
    out = _Controller()
    err = lib.oms_mpc_init(ctypes.byref(spec), mem.ctypes.data, mem.nbytes, ctypes.byref(out))
    if err != 0:
        raise ParameterError("controller", ctrl.name, f"rejected by the C loop (omc_error {err})")
    keep.append(mem)  # omc_setup copied the arrays; the memory must outlive the run
    return out


def _pid_adapter(ctrl, keep: list) -> _Controller:
    """oms_pid (sim/src/loop.c) with the gains and matrices of a PID object."""
    def row_major(a):
        return (ctypes.c_double * 9)(*map(float, np.asarray(a, dtype=float).ravel()))

    spec = _PIDSpec(Kp=_D3(*map(float, ctrl.Kp)), Ki=_D3(*map(float, ctrl.Ki)),
                    Kd=_D3(*map(float, ctrl.Kd)), mix=row_major(ctrl.mix), F=row_major(ctrl.F),
                    friction_feedforward=int(bool(ctrl.tuning.friction_feedforward)),
                    u_max=ctrl.u_max, T_s=ctrl.T_s)
    pid, out = _PID(), _Controller()
    err = library().oms_pid_init(ctypes.byref(spec), ctypes.byref(pid), ctypes.byref(out))
    if err != 0:
        raise ParameterError("controller", ctrl.name, f"rejected by the C loop (oms error {err})")
    keep.append(pid)  # the state lives here: it must outlive the run
    return out


def _is_pid(c) -> bool:
    from .baselines.pid import PID

    return type(c) is PID  # a subclass may step differently


#: type -> (test, adapter): how a controller object becomes an oms_controller.
ADAPTERS = [
    # every MPCComp but ubar="given" (the loop has no input references to give): MPC-COMP,
    # -REF, -NOCOMP, and -W, -OF with the robust sign, per-wheel compensation and the
    # observer (docs/mpc.md sec. 11-12), all in core's omc_step
    (lambda c: isinstance(c, MPCComp) and c.tuning.ubar != "given", _mpc_adapter),
    # the PID baseline (omnimpc.baselines.pid)
    (_is_pid, _pid_adapter),
]


def supports(controller) -> bool:
    """True when ``controller`` can run in the fast loop."""
    return any(test(controller) for test, _ in ADAPTERS)


# ---- runs ------------------------------------------------------------------------
@dataclass
class FastRun:
    """One run: what :func:`omnimpc.loop.run_closed_loop` would get.

    ``params``/``config`` are the simulated robot's (omnimpc.plant.Plant); the
    robot starts at ``pose0`` at rest; ``duration``, ``stop_when_done`` and
    ``settle_time`` as in run_closed_loop.
    """

    controller: object
    guidance: object
    params: RobotParams
    config: PlantConfig
    duration: float
    pose0: tuple = (0.0, 0.0, 0.0)
    stop_when_done: bool = True
    settle_time: float = 1.0


@dataclass
class FastResult:
    """A finished fast run: its raw metrics (omnimpc.sweep.metrics names them), the goal
    arrival times, and the log columns (with ``log=True``) as in RunResult."""

    metrics: dict
    arrivals: list
    completed: bool
    log: dict | None = None

    def __getitem__(self, key: str) -> np.ndarray:
        return self.log[key]


def _guidance(g, T_s: float) -> _Guidance:
    s = _Guidance(T_s=T_s)
    if isinstance(g, GoalGuidance):
        if len(g.goals) > MAX_GOALS:
            raise ParameterError("goals", len(g.goals), f"the fast loop takes at most {MAX_GOALS}")
        s.kind, s.n_goals, s.tolerance = 0, len(g.goals), g.tolerance
        s.start[0], s.start[1] = g.start
        for i, goal in enumerate(g.goals):
            s.goals[i][:] = [goal.x, goal.y, goal.theta, goal.v_nav]
    elif isinstance(g, PathGuidance) and isinstance(g.path, (CirclePath, FigureEightPath)):
        s.T_s = g.T_s
        s.k_p, s.k_theta = float(g.gains[0]), float(g.gains[2])
        p = g.path
        if isinstance(p, CirclePath):
            s.kind, s.radius, s.speed, s.tangent = 1, p.radius, p.speed, p.heading == "tangent"
            s.centre[0], s.centre[1] = p.centre
        else:
            s.kind, s.size, s.period = 2, p.size, 2 * math.pi / p.a
    elif isinstance(g, VelocityProfile) and isinstance(g.profile, SineProfile):
        s.T_s, s.kind = g.T_s, 3
        s.amplitude, s.period = g.profile.amplitude, g.profile.period
    elif isinstance(g, VelocityProfile) and isinstance(g.profile, StepProfile):
        s.T_s, s.kind, s.step_s = g.T_s, 4, g.profile.step_s
        s.first[:], s.second[:] = g.profile.first, g.profile.second
    else:
        raise ParameterError("guidance", type(g).__name__, "the fast loop runs GoalGuidance, "
                             "PathGuidance (circle, figure eight) and VelocityProfile "
                             "(SineProfile, StepProfile)")
    return s


def _metrics(m: _Metrics, n_goals: int) -> dict:
    def nan_none(v):
        return None if not math.isfinite(v) else float(v)

    out = {k: getattr(m, k) for k in (
        "rows", "completed", "n_arrivals", "max_abs_u", "nonfinite", "fallbacks",
        "max_iterations", "max_status", "peak_position_error", "max_orientation_error_deg",
        "rms_position_error", "max_position_error", "max_heading_error_deg", "deadzone_width",
        "deadzone_span", "stall_s", "stalled", "max_abs_w", "max_abs_wbar", "spin")}
    out["arrivals"] = [m.arrivals[i] for i in range(m.n_arrivals)]
    for key in ("heading_step_deg", "settling_time", "error_at_arrival_deg", "overshoot_deg"):
        out[key] = [nan_none(getattr(m, key)[i]) for i in range(n_goals)]
    out["steady_error"] = [list(m.steady_error[j]) for j in range(2)]
    out["settling_time_step"] = list(m.settling_time_step)
    return out


def run_batch(runs, log: bool = False) -> list[FastResult]:
    """Run every :class:`FastRun` in one C call; return their results in order.

    ``log``: also return each run's log (the columns of omnimpc.log.RUN_SCHEMA; the
    step and solve times are 0, the C loop does not time itself).
    """
    runs = list(runs)
    n = len(runs)
    if n == 0:
        return []
    with one_core():  # no BLAS thread spinning beside the batch (omnimpc.threads)
        return _run_batch(runs, log)


def _run_batch(runs: list, log: bool) -> list[FastResult]:
    lib = library()
    n = len(runs)
    c_runs = (_Run * n)()
    ctrls = (_Controller * n)()
    keep: list = []
    rows = []
    for i, r in enumerate(runs):
        for test, adapter in ADAPTERS:
            if test(r.controller):
                ctrls[i] = adapter(r.controller, keep)
                break
        else:
            raise ParameterError("controller", getattr(r.controller, "name", r.controller),
                                 "does not run in the fast loop (use omnimpc.loop)")
        p, c = r.params, r.config
        if p.has_wheel_friction:  # omnimpc.plant has it, firmware/sim/omc_plant.c not
            raise ParameterError("params", "Cw1..3, Bw1..3", "the fast loop's plant has no "
                                 "friction at the wheels (use omnimpc.loop)")
        cr = c_runs[i]
        for f, _ in _PlantParams._fields_:
            setattr(cr.plant, f, float(getattr(p, f)))
        cr.config.dt, cr.config.electrical = c.dt, int(c.electrical)
        cr.config.encoder_cpr = 0 if c.encoder_cpr is None else int(c.encoder_cpr)
        cr.config.input_delay = int(c.input_delay)
        cr.guide = _guidance(r.guidance, p.T_s)
        cr.pose0[:] = [float(v) for v in r.pose0]
        cr.duration, cr.settle_time = float(r.duration), float(r.settle_time)
        cr.stop_when_done = int(bool(r.stop_when_done))
        n_rows = int(round(r.duration / p.T_s))
        rows.append(n_rows)
        if c.noise_std > 0.0:  # the draws omnimpc.encoder.Encoders would make
            noise = np.random.default_rng(c.seed).normal(0.0, c.noise_std, (max(n_rows, 1), 3))
            keep.append(noise)
            cr.noise, cr.noise_rows = _ptr(noise), noise.shape[0]
    log_rows = max(rows) if log else 0
    logs = [np.empty((log_rows, N_COLUMNS)) for _ in range(n)] if log else []
    log_ptrs = (_DP * n)(*[_ptr(a) for a in logs]) if log else None
    mets = (_Metrics * n)()
    status = (ctypes.c_int * n)()
    t0 = time.perf_counter()
    lib.oms_run_batch(n, c_runs, ctrls, log_ptrs, log_rows, mets, status)
    global last_batch_seconds
    last_batch_seconds = time.perf_counter() - t0
    out = []
    for i in range(n):
        if status[i] != 0:
            raise ParameterError("run", i, f"the fast loop refused it (oms error {status[i]})")
        n_goals = c_runs[i].guide.n_goals if c_runs[i].guide.kind == 0 else 0
        met = _metrics(mets[i], n_goals)
        cols = None
        if log:
            a = logs[i][: met["rows"]]
            cols = {name: a[:, j].copy() for j, name in enumerate(COLUMNS)}
        done = met["completed"] == 1 if n_goals else False
        out.append(FastResult(metrics=met, arrivals=met["arrivals"], completed=bool(done),
                              log=cols))
    return out
