"""Robot parameters: Table I of Barreto S. et al. (2014), validated, TOML in and out.

Names follow the paper (``M``, ``I_n``, ``B_v``, ...).  The REP-103 /
ros2_controllers names used by other tools map as ``robot_radius`` = ``b`` and
``wheel_radius`` = ``r``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from . import _core
from .errors import ParameterError

__all__ = ["RobotParams", "TABLE_I", "load_params", "dump_params", "check_sample_time"]

# (field, unit, description) in file order; the TOML writer and the docs use it.
_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("M", "kg", "robot mass"),
    ("I_n", "kg m^2", "robot moment of inertia about the centre (point P)"),
    ("b", "m", "robot radius: centre to wheel contact (robot_radius)"),
    ("r", "m", "wheel radius (wheel_radius)"),
    ("delta", "rad", "wheel angle delta (Fig. 1); Table I: 30 deg"),
    ("l", "1", "gear reduction l (19:1 -> 19)"),
    ("L_a", "H", "armature inductance"),
    ("R_a", "ohm", "armature resistance"),
    ("K_v", "V s/rad", "back-emf constant"),
    ("K_t", "N m/A", "torque constant"),
    ("B_v", "N s/m", "viscous friction along v"),
    ("B_vn", "N s/m", "viscous friction along v_n"),
    ("B_w", "N m s/rad", "viscous friction about w"),
    ("C_v", "N", "Coulomb friction along v"),
    ("C_vn", "N", "Coulomb friction along v_n"),
    ("C_w", "N m", "Coulomb friction about w"),
    ("Cs_v", "N", "static (break-away) friction along v, >= C_v (plant only; not in Table I)"),
    ("Cs_vn", "N", "static (break-away) friction along v_n, >= C_vn (plant only)"),
    ("Cs_w", "N m", "static (break-away) friction about w, >= C_w (plant only)"),
    ("u_max", "V", "motor voltage limit (A-max 22 nominal 6 V)"),
    ("T_s", "s", "control sample time (the robot's 50 ms time base)"),
)

# What a real kiwi-drive robot can be (SI): values outside make the model, its
# discretisation or the simulation ill-posed (a 1e-300 kg robot, a 1e6 s period), so
# they are refused with the range in the message.  Wide on purpose: from a 10 g toy to
# a 1 t platform, 1 ms to 1 s control periods (the paper's is 50 ms).
RANGES: dict[str, tuple[float, float]] = {
    "M": (1e-2, 1e3), "I_n": (1e-6, 1e3), "b": (1e-2, 5.0), "r": (1e-3, 1.0),
    "delta": (-1.5, 1.5), "l": (0.1, 1e4), "L_a": (0.0, 1.0), "R_a": (1e-3, 1e3),
    "K_v": (1e-5, 10.0), "K_t": (1e-5, 10.0),
    "B_v": (0.0, 1e4), "B_vn": (0.0, 1e4), "B_w": (0.0, 1e3),
    "C_v": (0.0, 1e4), "C_vn": (0.0, 1e4), "C_w": (0.0, 1e3),
    "Cs_v": (0.0, 1e4), "Cs_vn": (0.0, 1e4), "Cs_w": (0.0, 1e3),
    "u_max": (0.1, 1e3), "T_s": (1e-3, 1.0),
}

_UNITS = {name: unit for name, unit, _ in _FIELDS}
_POSITIVE = ("M", "I_n", "b", "r", "l", "R_a", "K_v", "K_t", "u_max", "T_s")
_NON_NEGATIVE = ("L_a", "B_v", "B_vn", "B_w", "C_v", "C_vn", "C_w", "Cs_v", "Cs_vn", "Cs_w")


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of a three-wheeled omnidirectional robot (SI units).

    The defaults are Table I of the paper.  The paper's friction model is
    static (Coulomb + viscous, eqs. 4-6); the break-away levels ``Cs_*`` are
    an addition used only by the simulated plant for stick-slip, set 25 %
    above the Coulomb levels by default (an assumption: the paper gives no
    static level).

    Attributes
    ----------
    M : float
        Robot mass [kg].
    I_n : float
        Moment of inertia about the centre [kg m^2].
    b : float
        Robot radius, centre to wheel [m] (``robot_radius``).
    r : float
        Wheel radius [m] (``wheel_radius``).
    delta : float
        Wheel angle of Fig. 1 [rad].
    l : float
        Gear reduction [-].
    L_a, R_a : float
        Armature inductance [H] and resistance [ohm].
    K_v : float
        Back-emf constant [V s/rad] (per rotor rad/s).
    K_t : float
        Torque constant [N m/A].
    B_v, B_vn, B_w : float
        Viscous friction [N s/m, N s/m, N m s/rad].
    C_v, C_vn, C_w : float
        Coulomb friction [N, N, N m].
    Cs_v, Cs_vn, Cs_w : float
        Static (break-away) friction of the plant [N, N, N m], >= Coulomb.
    u_max : float
        Motor voltage limit [V].
    T_s : float
        Control sample time [s].

    Raises
    ------
    ParameterError
        (a ``ValueError``) naming the field and the bad value, at construction.
    """

    M: float = 1.5
    I_n: float = 0.025
    b: float = 0.1
    r: float = 0.035
    delta: float = math.pi / 6
    l: float = 19.0
    L_a: float = 0.00011
    R_a: float = 1.66
    K_v: float = 0.0059
    K_t: float = 0.0059
    B_v: float = 2.0
    B_vn: float = 1.5
    B_w: float = 0.024
    C_v: float = 1.2
    C_vn: float = 0.8
    C_w: float = 0.0035
    Cs_v: float = 1.5
    Cs_vn: float = 1.0
    Cs_w: float = 0.004375
    u_max: float = _core.DEFAULT_U_MAX  # OMC_DEFAULT_U_MAX of mpc.h: the 6 V of Table I
    T_s: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ParameterError(f.name, value, "must be a real number")
            try:
                finite = math.isfinite(value)
            except OverflowError:  # an integer beyond any float
                finite = False
            if not finite:
                raise ParameterError(f.name, value, "must be finite")
            object.__setattr__(self, f.name, float(value))
        for name in _POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ParameterError(name, getattr(self, name), "must be > 0")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0.0:
                raise ParameterError(name, getattr(self, name), "must be >= 0")
        for name, (lo, hi) in RANGES.items():
            value = getattr(self, name)
            if not lo <= value <= hi:
                unit = _UNITS.get(name, "")
                raise ParameterError(name, value, f"must be in [{lo:g}, {hi:g}] {unit}".rstrip()
                                     + " (outside, the model is not a robot's)")
        for axis in ("v", "vn", "w"):
            c, cs = getattr(self, f"C_{axis}"), getattr(self, f"Cs_{axis}")
            if cs < c:
                raise ParameterError(f"Cs_{axis}", cs, f"must be >= C_{axis} = {c!r}")
        # Wheel matrix G of eqs. (7)-(9) must have full rank (cond < 1e8).
        G = wheel_matrix(self.b, self.delta)
        cond = np.linalg.cond(G)
        if not np.isfinite(cond) or cond > 1e8:
            raise ParameterError(
                "delta", self.delta, f"wheel matrix G is rank deficient (cond {cond:.3g})"
            )

    # Friction vectors in body axes [v, v_n, w].
    @property
    def B_body(self) -> np.ndarray:
        """Viscous friction diag(B_v, B_vn, B_w) as a vector [N s/m, N s/m, N m s/rad]."""
        return np.array([self.B_v, self.B_vn, self.B_w])

    @property
    def C_body(self) -> np.ndarray:
        """Coulomb friction (C_v, C_vn, C_w) [N, N, N m]."""
        return np.array([self.C_v, self.C_vn, self.C_w])

    @property
    def Cs_body(self) -> np.ndarray:
        """Static friction (Cs_v, Cs_vn, Cs_w) [N, N, N m]."""
        return np.array([self.Cs_v, self.Cs_vn, self.Cs_w])

    @property
    def mass_matrix(self) -> np.ndarray:
        """diag(M, M, I_n) [kg, kg, kg m^2]."""
        return np.diag([self.M, self.M, self.I_n])

    def replace(self, **changes: float) -> RobotParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """Field name -> value (SI)."""
        return asdict(self)


def check_sample_time(what: str, T_s: float, params: RobotParams) -> None:
    """Raise :class:`ParameterError` unless ``T_s`` equals ``params.T_s``.

    ``RobotParams.T_s`` owns the sample time; the discretised model, the
    controller and the plant are checked against it when they are built.
    Equal means equal to 1e-12 relative: both come from the same float, a
    difference is a mix-up, not rounding.
    """
    if not math.isclose(float(T_s), params.T_s, rel_tol=1e-12, abs_tol=0.0):
        raise ParameterError(what, T_s, f"differs from RobotParams.T_s = {params.T_s!r} s "
                                        "(the one sample time; build both from the same params)")


def wheel_matrix(b: float, delta: float) -> np.ndarray:
    """G of eqs. (7)-(9): body forces [F_v, F_vn, Gamma] = G @ wheel forces f [N].

    Rows are eq. (7), (8), (9).  By power balance the wheel rim speeds are
    ``G.T @ x`` [m/s].
    """
    c, s = math.cos(delta), math.sin(delta)
    return np.array([[0.0, c, -c], [-1.0, s, s], [b, b, b]])


TABLE_I = RobotParams()


def dump_params(params: RobotParams) -> str:
    """TOML text of ``params`` with units in comments, loadable by :func:`load_params`."""
    lines = [
        "# omnimpc robot parameters, SI units (angles in rad).",
        "# Defaults: Table I of Barreto S. et al., IEEE/ASME TMech 19(2), 2014.",
        "# Every key is required; unknown keys are rejected.",
        "",
    ]
    width = max(len(name) for name, _, _ in _FIELDS)
    for name, unit, desc in _FIELDS:
        value = repr(float(getattr(params, name)))
        lines.append(f"{name:<{width}} = {value:<22} # [{unit}] {desc}")
    return "\n".join(lines) + "\n"


def load_params(source: str | Path | None) -> RobotParams:
    """Read a parameter TOML file (as written by :func:`dump_params`).

    ``None`` gives Table I.  Unknown or missing keys, and values that are not
    numbers, raise :class:`ParameterError` naming the key.
    """
    if source is None:
        return TABLE_I
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("params", str(path), f"cannot read file: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        line = exc.object[:exc.start].count(b"\n") + 1
        byte = exc.object[exc.start]
        raise ParameterError("params", str(path),
                             f"not UTF-8 text: byte 0x{byte:02x} on line {line}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("params", str(path), f"not valid TOML: {exc}") from exc
    known = [name for name, _, _ in _FIELDS]
    for key in data:
        if key not in known:
            raise ParameterError(
                key, data[key], f"unknown key in {path} (known: {', '.join(known)})"
            )
    for key in known:
        if key not in data:
            raise ParameterError(key, None, f"missing from {path}")
    return RobotParams(**data)
