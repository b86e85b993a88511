"""A physics robot: the project's own MuJoCo model of a three-omniwheel ("kiwi") robot.

An independent plant for MPC-COMP: rigid bodies, contacts, passive rollers,
gear-reflected rotor inertia and friction at each wheel joint instead of the
paper's per-body-axis friction (eqs. 4-6).  :class:`MuJoCoPlant` has exactly
the interface of :class:`omnimpc.plant.Plant`.  ``mujoco`` is an optional
extra (``pip install 'omnimpc[mujoco]'``); it is imported only when a plant
is built, so this module (and :func:`robot_mjcf`) imports without it.

The MJCF (:func:`robot_mjcf`)
-----------------------------
* **Chassis**: a body with a free joint on a plane, origin at the robot centre
  P at wheel-axle height r; visual geometry only (it never touches the floor).
* **Wheels** at radius b from P, placed from the traction directions of
  :func:`omnimpc.params.wheel_matrix`: column i of G is (d_x, d_y, b) with d_i
  the unit traction direction, so the wheel sits at p_i = b (d_y, -d_x) (then
  p_i x d_i = b, the torque row of G).  For Table I (delta = 30 deg) the wheels
  are at 180, -60 and +60 deg.  The wheel hinge axis is a_i = -p_i/b (pointing
  to the centre), so a positive wheel-joint speed omega_i rolls the wheel
  along +d_i: the rim speed is r omega_i = (G' x)_i, the convention of
  :func:`omnimpc.model.wheel_speeds` (tested).
* **Rollers**: N (``rollers_per_wheel``, default 20) spheres of radius
  rho = 0.9 r centred at r - rho = 0.1 r from the axle, each on a hinge
  tangent to the rim, frictionless (1e-7 N m s/rad damping only; a worn
  bearing: ``roller_damping``), so a wheel rolls freely sideways: the roller
  in contact spins at (lateral speed)/rho.
  Spheres give the cheapest and smoothest contact (analytic sphere-plane).  A
  real roller is a barrel whose profile in the wheel plane follows the rim
  circle; a sphere's profile has curvature 1/rho, so the envelope of the
  spheres dips by (r - rho)(1 - cos(pi/N)) between rollers: 0.04 mm for
  Table I and N = 20.  Each dip is a small impact; with rho = r/2 (0.2 mm
  dips) the impacts cost 6 % of the friction-free speed, with 0.9 r 0.5 %.
  The lateral radius rho only sets how fast a roller spins.  Only rollers
  touch the floor (roller-roller and chassis contacts are off).
* **Mass split** (so that the whole robot has Table I's M and I_n): each
  wheel's rotating part is 4.5 % of M (hub 3 %, rollers 1.5 % in total,
  ``rollers_mass_fraction``; 67.5 g per wheel for M = 1.5 kg), the chassis
  carries the rest.  The chassis yaw
  inertia is I_n minus what the wheels and rollers contribute about P (their
  m |p|^2 plus their own inertia), computed in closed form; the test checks
  MuJoCo's composite mass and yaw inertia (mj_fullM).  The chassis CoM is
  shifted so the whole robot's CoM is at P (it is at P anyway for delta = 30).
* **Low CoM, no tipping**: the chassis CoM is at 0.4 r above the floor (the
  batteries and motors hang low), the robot's at ~0.5 r.  The robot tips only
  under a horizontal acceleration a > g (b/2)/h_CoM (b/2: distance from P to
  an edge of the wheel triangle) = 29 m/s^2 for Table I, but the floor can
  transmit at most mu g = 9.8 m/s^2, so it cannot tip.  Contacts are condim 3
  (sliding friction only, no torsional/rolling resistance).
* **Rotor inertia**: joint ``armature`` = l^2 J_rotor.  RobotParams has no
  rotor-inertia field; ``MuJoCoConfig.rotor_inertia`` (None: a field
  ``J_rotor``/``J_m`` of the params if one exists, else the Maxon A-max 22
  value :data:`AMAX22_ROTOR_INERTIA` = 4.0 g cm^2) -> 1.44e-4 kg m^2 at the
  wheel for l = 19, i.e. 0.12 kg of extra effective mass per wheel at the rim.
  The paper's model (eq. 13) neglects it: with it the time constants are
  13-15 % longer than the model's (see :func:`effective_mass_matrix`).
* **Wheel friction**: joint ``frictionloss`` c_i [N m at the wheel] (Coulomb;
  MuJoCo's dry friction has the same static and kinetic level, so the
  break-away *is* c_i) and ``damping`` b_i [N m s/rad] (viscous, gearhead and
  bearings).  c_i is given as the voltage U_i that just balances it at stall,
  c_i = l K_t U_i / R_a (default 1.5 V per wheel).  The default b_i = 1e-3
  N m s/rad is Table I's B_w moved to the wheels (B_w r^2/(3 b^2) = 0.98e-3).
  The body-axis friction of RobotParams (B_*, C_*, Cs_*) is NOT used: all
  friction of this robot is at the wheels (and nothing at the floor but the
  traction itself).
* **Motors**: one ``general`` actuator per wheel, eq. (11) with L_a neglected
  (L_a/R_a = 66 us << 1 ms), evaluated by MuJoCo at every substep:
  i = (u - K_v l omega)/R_a, torque = l K_t i, i.e. gain l K_t/R_a [N m/V]
  and velocity bias -l^2 K_t K_v/R_a [N m s/rad]; ``ctrlrange`` +-u_max.  At
  the rim this is f = k_u u - k_d r omega of :func:`omnimpc.model.drive_gains`
  (same constants), so the friction-free steady speed equals the model's.
* **Floor**: a plane, friction ``floor_friction`` (default 1.0, rubber on a
  hard floor), on both geoms of the contact; gravity on.
* **Numerics**: timestep 1 ms (50 substeps per 50 ms sample), the
  ``implicitfast`` integrator (the back-emf damping and the roller hinges are
  integrated implicitly), Newton solver, contact ``solref`` 4 ms (stiffer than
  MuJoCo's 20 ms default: less contact creep and rolling loss, still >= 2
  timesteps).  MuJoCo's dry friction is a soft constraint that creeps in
  proportion to the torque below the break-away; ``solimpfriction`` 0.999
  (default 0.9) and ``solreffriction`` 2 ms cut that creep to < 0.1 encoder
  count per second at 2/3 of the break-away (9 counts/s with the defaults).

What differs from eq. (13) besides friction (measured, see the tests): the
rotor inertia above; the Coriolis coupling of a rigid body turning while it
translates, M (dv/dt - w v_n) = F_v, M (dv_n/dt + w v) = F_vn, which eq. (13)
omits (at u = (3, -1, 2) V the steady v, v_n differ from eq. (13) by 40 %);
wheel slip when the traction exceeds mu times the wheel load (about 4.9 N per
wheel: from rest, a wheel slips when driven ~2.5 V beyond its break-away
voltage, for mu = 1); and ~0.5 % rolling loss at the
roller transitions.

Measurement (:meth:`MuJoCoPlant.step`)
--------------------------------------
Like encoders on the wheel shafts: the wheel joint angles are quantised to
``encoder_cpr`` counts per wheel revolution (count edges half a count from
the rest angle, so a robot at rest shows no stray count), the speed is
the count difference over the sample divided by T (the mean over the sample,
a multiple of 2 pi/(cpr T)), then seeded Gaussian noise (``noise_std``
rad/s) is added; ``Measurement.x`` is the body twist of those speeds
(:func:`omnimpc.model.body_twist`).  ``pose`` is the true pose of the chassis
(yaw unwrapped continuously) and :attr:`MuJoCoPlant.state` the true body
twist [v, v_n, w] of point P in the body frame.

Default encoder: 1216 counts per wheel revolution = a 16-CPT two-channel
magnetic encoder on the motor shaft (Maxon's MR type S, the cheap encoder of
the A-max 22), quadrature x4 = 64 counts per motor turn, times the 19:1
gearhead.  At T_s = 50 ms one count is 0.103 rad/s of wheel speed, 3.6 mm/s at
the rim.

Friction truth for identification (:func:`wheel_friction_truth`)
-----------------------------------------------------------------
Wheel i obeys J_i domega_i/dt = (l K_t/R_a)(u_i - K_v l omega_i) - c_i
sgn(omega_i) - b_i omega_i - r f_i (f_i the floor's traction force).  Divided
by l K_t/R_a, the friction is a voltage: u_f,i = (R_a/(l K_t)) c_i sgn(omega_i)
(= ``coulomb_V`` sgn(omega_i)) plus (R_a/(l K_t)) b_i omega_i (``viscous_V``
per wheel rad/s).  That is the per-wheel compensation a controller should
apply; an identification is compared with these numbers.  As body-axis
viscous friction the b_i are B = G diag(b_i/r^2) G' (diagonal for
delta = 30 deg: B_v = B_vn = 1.5 b/r^2, B_w = 3 b^2 b/r^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contracts import Measurement
from .encoder import Encoders
from .errors import InputError, ParameterError, require_extra
from .model import body_twist, drive_gains, wheel_speeds
from .params import TABLE_I, RobotParams, wheel_matrix
from .plant import checked_voltages

__all__ = [
    "AMAX22_ROTOR_INERTIA",
    "MuJoCoConfig",
    "MuJoCoPlant",
    "WheelFrictionTruth",
    "robot_mjcf",
    "wheel_friction_truth",
    "wheel_torque_to_volts",
    "volts_to_wheel_torque",
    "rotor_inertia",
    "effective_mass_matrix",
    "mass_split",
    "wheel_layout",
]

#: Rotor inertia of a Maxon A-max 22 (the 6 W windings with Table I's R_a, K_t) [kg m^2]:
#: about 4.0 g cm^2 on the datasheet (the gearhead's own inertia is not included).
AMAX22_ROTOR_INERTIA = 4.0e-7


# Geometry and mass split (fractions; see the module docstring).
_HUB_MASS_FRACTION = 0.03       # of M, per wheel
_ROLLERS_MASS_FRACTION = 0.015  # of M, per wheel, all rollers together
_ROLLER_RADIUS_FRACTION = 0.9   # rho / r
_CHASSIS_COM_HEIGHT = 0.4       # chassis CoM above the floor, in units of r
_ROLLER_DAMPING = 1e-7          # N m s/rad, numerical hygiene only (the default)
_CONTACT_SOLREF = (0.004, 1.0)
_FRICTION_SOLREF = (0.002, 1.0)
_FRICTION_SOLIMP = (0.999, 0.9999, 0.001)


def _mujoco():
    require_extra("mujoco", "the MuJoCo robot (--plant mujoco)")
    import mujoco

    return mujoco


def _three(name: str, value) -> tuple[float, float, float]:
    """A scalar or 3 values -> 3 finite floats >= 0 (ParameterError otherwise)."""
    if isinstance(value, (bool, str)):
        raise ParameterError(name, value, "must be a number or 3 numbers")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a number or 3 numbers") from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ParameterError(name, value, "must be a number or 3 numbers (one per wheel)")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ParameterError(name, value, "must be finite and >= 0")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class MuJoCoConfig:
    """Options of the MuJoCo robot.

    Attributes
    ----------
    rollers_per_wheel : int
        Passive rollers on each wheel, 6..64 (default 20).
    wheel_breakaway_V : float or 3 floats
        Coulomb (= break-away) friction of each wheel joint, expressed as the
        motor voltage that just balances it at stall [V]: c_i = l K_t U_i/R_a
        [N m].  Default 1.5 V on every wheel.  Stored as a 3-tuple.
    wheel_viscous : float or 3 floats
        Viscous friction of each wheel joint [N m s/rad] (default 1e-3).
    floor_friction : float
        Sliding friction coefficient of the roller-floor contact (default 1.0).
    timestep : float
        Physics step [s], in (0, 5e-3] (default 1e-3).
    encoder_cpr : int or None
        Encoder counts per wheel revolution (default 1216: 16 CPT x4 x 19:1).
        None: the exact mean wheel speed over the sample.
    noise_std : float
        Gaussian noise on the measured wheel speeds [rad/s] (default 0).
    input_delay : int
        Samples between command and application, 0 or 1 (default 0).
    seed : int
        Seed of the noise generator.
    rotor_inertia : float or None
        Motor rotor inertia [kg m^2] (reflected as l^2 J at the wheel).  None:
        the params' ``J_rotor``/``J_m`` if it has one, else
        :data:`AMAX22_ROTOR_INERTIA`.
    roller_damping : float
        Viscous friction of each roller's bearing [N m s/rad] (default 1e-7:
        numerical hygiene only; a worn bearing is 1e-5 or more).
    rollers_mass_fraction : float
        Mass of all rollers of one wheel as a fraction of M, in (0, 0.1]
        (default 0.015).  Heavier rollers (with fewer of them) make each roller
        transition a small impact: a ripple on the wheel speeds.

    Raises
    ------
    ParameterError
        Naming the field, the value and the rule, at construction.
    """

    rollers_per_wheel: int = 20
    wheel_breakaway_V: float | tuple = 1.5
    wheel_viscous: float | tuple = 1e-3
    floor_friction: float = 1.0
    timestep: float = 1e-3
    encoder_cpr: int | None = 1216
    noise_std: float = 0.0
    input_delay: int = 0
    seed: int = 0
    rotor_inertia: float | None = None
    roller_damping: float = _ROLLER_DAMPING
    rollers_mass_fraction: float = _ROLLERS_MASS_FRACTION

    def __post_init__(self) -> None:
        n = self.rollers_per_wheel
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 6 <= n <= 64:
            raise ParameterError("rollers_per_wheel", n, "must be an integer in [6, 64]")
        object.__setattr__(self, "rollers_per_wheel", int(n))
        object.__setattr__(self, "wheel_breakaway_V",
                           _three("wheel_breakaway_V", self.wheel_breakaway_V))
        object.__setattr__(self, "wheel_viscous", _three("wheel_viscous", self.wheel_viscous))
        if not _real(self.floor_friction) or not self.floor_friction > 0.0:
            raise ParameterError("floor_friction", self.floor_friction, "must be finite and > 0")
        if not _real(self.timestep) or not 0.0 < self.timestep <= 5e-3:
            raise ParameterError("timestep", self.timestep, "must be in (0, 0.005] s")
        cpr = self.encoder_cpr
        if cpr is not None and (isinstance(cpr, bool) or not isinstance(cpr, (int, np.integer))
                                or cpr < 1):
            raise ParameterError("encoder_cpr", cpr, "must be a positive integer or None")
        if not _real(self.noise_std) or self.noise_std < 0.0:
            raise ParameterError("noise_std", self.noise_std, "must be finite and >= 0")
        if self.input_delay not in (0, 1) or isinstance(self.input_delay, bool):
            raise ParameterError("input_delay", self.input_delay, "must be 0 or 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ParameterError("seed", self.seed, "must be an integer")
        J = self.rotor_inertia
        if J is not None and (not _real(J) or J < 0.0):
            raise ParameterError("rotor_inertia", J, "must be finite and >= 0 (or None)")
        if not _real(self.roller_damping) or self.roller_damping < 0.0:
            raise ParameterError("roller_damping", self.roller_damping, "must be finite and >= 0")
        f = self.rollers_mass_fraction
        if not _real(f) or not 0.0 < f <= 0.1:
            raise ParameterError("rollers_mass_fraction", f, "must be in (0, 0.1]")


def _real(v) -> bool:
    return (not isinstance(v, bool) and isinstance(v, (int, float, np.floating, np.integer))
            and math.isfinite(v))


# -- friction in volts and newton-metres -----------------------------------

def volts_to_wheel_torque(params: RobotParams, volts):
    """Wheel-joint torque [N m] that a stall voltage ``volts`` [V] balances: l K_t U / R_a."""
    return np.asarray(volts, dtype=float) * params.l * params.K_t / params.R_a


def wheel_torque_to_volts(params: RobotParams, torque):
    """Stall voltage [V] that balances a wheel-joint torque ``torque`` [N m]: R_a c/(l K_t)."""
    return np.asarray(torque, dtype=float) * params.R_a / (params.l * params.K_t)


@dataclass(frozen=True)
class WheelFrictionTruth:
    """The wheel friction that the MJCF contains (the truth for identification).

    Attributes
    ----------
    coulomb_V : ndarray (3,)
        Coulomb (= break-away) friction per wheel as a voltage [V]:
        u_f,i = coulomb_V[i] sgn(omega_i).
    coulomb_Nm : ndarray (3,)
        The same as joint torque [N m] (the MJCF's ``frictionloss``).
    viscous_Nms : ndarray (3,)
        Viscous friction per wheel joint [N m s/rad] (the MJCF's ``damping``).
    viscous_V : ndarray (3,)
        The same as a voltage per wheel speed [V s/rad]: R_a b_i/(l K_t).
    B_body : ndarray (3, 3)
        The viscous part as body-axis friction G diag(b_i/r^2) G'
        [N s/m, N s/m, N m s/rad on the diagonal].
    """

    coulomb_V: np.ndarray
    coulomb_Nm: np.ndarray
    viscous_Nms: np.ndarray
    viscous_V: np.ndarray
    B_body: np.ndarray

    def to_dict(self) -> dict:
        """Plain lists (for JSON)."""
        return {k: np.asarray(getattr(self, k)).tolist() for k in
                ("coulomb_V", "coulomb_Nm", "viscous_Nms", "viscous_V", "B_body")}


def wheel_friction_truth(params: RobotParams = TABLE_I,
                         config: MuJoCoConfig | None = None) -> WheelFrictionTruth:
    """Per-wheel Coulomb and viscous friction of :func:`robot_mjcf` (see the module docstring)."""
    cfg = config or MuJoCoConfig()
    cV = np.array(cfg.wheel_breakaway_V)
    b = np.array(cfg.wheel_viscous)
    G = wheel_matrix(params.b, params.delta)
    return WheelFrictionTruth(
        coulomb_V=cV, coulomb_Nm=volts_to_wheel_torque(params, cV), viscous_Nms=b,
        viscous_V=wheel_torque_to_volts(params, b), B_body=G @ np.diag(b / params.r**2) @ G.T)


# -- geometry and masses ---------------------------------------------------

def rotor_inertia(params: RobotParams, config: MuJoCoConfig | None = None) -> float:
    """Rotor inertia J [kg m^2] used for the armature l^2 J (see :class:`MuJoCoConfig`)."""
    cfg = config or MuJoCoConfig()
    if cfg.rotor_inertia is not None:
        return float(cfg.rotor_inertia)
    for name in ("J_rotor", "J_m"):
        value = getattr(params, name, None)
        if value is not None:
            return float(value)
    return AMAX22_ROTOR_INERTIA


def wheel_layout(params: RobotParams) -> list[dict]:
    """Per wheel: ``pos`` p_i (body frame, [m]), traction direction ``d``, hinge ``axis``.

    From the columns (d_x, d_y, b) of :func:`wheel_matrix`: p_i = b (d_y, -d_x).
    """
    G = wheel_matrix(params.b, params.delta)
    out = []
    for i in range(3):
        d = np.array([G[0, i], G[1, i], 0.0])
        d /= np.linalg.norm(d)
        p = params.b * np.array([d[1], -d[0], 0.0])
        out.append({"pos": p, "d": d, "axis": -p / params.b})
    return out


def mass_split(params: RobotParams, config: MuJoCoConfig | None = None) -> dict:
    """Masses [kg] and inertias [kg m^2] of chassis, hubs and rollers (module docstring).

    Raises :class:`ParameterError` if I_n is too small for the wheels alone.
    """
    cfg = config or MuJoCoConfig()
    N = cfg.rollers_per_wheel
    r = params.r
    rho = _ROLLER_RADIUS_FRACTION * r
    Rc = r - rho
    m_hub = _HUB_MASS_FRACTION * params.M
    m_rol = cfg.rollers_mass_fraction * params.M / N
    hub_len = rho  # axial length of the hub
    # hub: cylinder of radius Rc about its own axis (local z)
    I_hub_axis = 0.5 * m_hub * Rc**2
    I_hub_diam = m_hub * (3 * Rc**2 + hub_len**2) / 12.0
    I_rol = 0.4 * m_rol * rho**2  # solid sphere
    layout = wheel_layout(params)
    # yaw inertia about P of all wheel parts; the hub axis is horizontal, so its
    # vertical inertia is the diametral one; rollers around the rim at Rc
    yaw = 0.0
    first = 0.0
    for w in layout:
        p = w["pos"]
        yaw += m_hub * (p[0] ** 2 + p[1] ** 2) + I_hub_diam
        first = first + (m_hub + N * m_rol) * p[:2]
        for k in range(N):
            psi = 0.5 * math.pi + 2 * math.pi * k / N
            # roller centre in the wheel frame (x = d, y = down, z = axis)
            c = p + Rc * math.cos(psi) * w["d"]
            yaw += m_rol * (c[0] ** 2 + c[1] ** 2) + I_rol
    m_chassis = params.M - 3 * (m_hub + N * m_rol)
    com = -first / m_chassis  # chassis CoM offset so the robot's CoM is at P
    I_zz = params.I_n - yaw - m_chassis * float(com @ com)
    if I_zz <= 0.05 * params.I_n:
        raise ParameterError("I_n", params.I_n,
                             f"too small for the wheels alone ({yaw:.4g} kg m^2 about P)")
    return {"m_chassis": m_chassis, "chassis_com_xy": com, "I_chassis_zz": I_zz,
            "m_hub": m_hub, "I_hub_axis": I_hub_axis, "I_hub_diam": I_hub_diam,
            "hub_len": hub_len, "m_roller": m_rol, "I_roller": I_rol, "rho": rho, "Rc": Rc,
            "wheels_yaw_inertia": yaw}


def effective_mass_matrix(params: RobotParams, config: MuJoCoConfig | None = None) -> np.ndarray:
    """Mass matrix of the body twist with the wheels' spin inertia (Lagrange) [kg, kg, kg m^2].

    diag(M, M, I_n) + (J_w/r^2) G G', J_w = l^2 J_rotor + the wheel's own spin
    inertia (hub + rollers about the axle).  Replacing diag(M, M, I_n) by it
    in eq. (13) gives the MuJoCo robot's friction-free time constants.
    """
    cfg = config or MuJoCoConfig()
    s = mass_split(params, cfg)
    N = cfg.rollers_per_wheel
    J_w = (params.l**2 * rotor_inertia(params, cfg) + s["I_hub_axis"]
           + N * (s["m_roller"] * s["Rc"] ** 2 + s["I_roller"]))
    G = wheel_matrix(params.b, params.delta)
    return params.mass_matrix + J_w / params.r**2 * G @ G.T


# -- the MJCF --------------------------------------------------------------

def _v(*xs) -> str:
    return " ".join(f"{float(x):.10g}" for x in xs)


def robot_mjcf(params: RobotParams = TABLE_I, config: MuJoCoConfig | None = None) -> str:
    """MJCF text of the robot (see the module docstring for every choice).

    Names: body ``chassis`` (free joint ``root``), bodies ``wheel{i}`` with
    hinge ``wheel{i}`` and actuator ``motor{i}`` (i = 1..3, the wheel order of
    G), rollers ``roller{i}_{k}`` (k = 0..N-1, roller 0 at the bottom at zero
    wheel angle), floor geom ``floor``.
    """
    cfg = config or MuJoCoConfig()
    p = params
    s = mass_split(p, cfg)
    N = cfg.rollers_per_wheel
    r, rho, Rc = p.r, s["rho"], s["Rc"]
    mu = cfg.floor_friction
    c_wheel = volts_to_wheel_torque(p, cfg.wheel_breakaway_V)
    k_u, k_d = drive_gains(p)
    gain = k_u * r       # l K_t/R_a [N m/V]
    emf = k_d * r * r    # l^2 K_t K_v/R_a [N m s/rad]
    armature = p.l**2 * rotor_inertia(p, cfg)
    com_z = (_CHASSIS_COM_HEIGHT - 1.0) * r     # chassis origin is at axle height r
    Izz = s["I_chassis_zz"]
    Ixx = 0.6 * Izz  # a plate: Ixx + Iyy >= Izz
    cx, cy = s["chassis_com_xy"]
    lines = [
        '<mujoco model="omnimpc_kiwi">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_v(cfg.timestep)}" integrator="implicitfast" '
        'solver="Newton" iterations="50" ls_iterations="20" gravity="0 0 -9.81" cone="pyramidal"/>',
        "  <default>",
        f'    <geom condim="3" friction="{_v(mu, 0.005, 0.0001)}" '
        f'solref="{_v(*_CONTACT_SOLREF)}" contype="0" conaffinity="0"/>',
        "  </default>",
        "  <worldbody>",
        '    <light pos="0 0 3" dir="0 0 -1"/>',
        '    <geom name="floor" type="plane" size="0 0 0.05" contype="0" conaffinity="1"/>',
        f'    <body name="chassis" pos="0 0 {_v(r)}">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_v(cx, cy, com_z)}" mass="{_v(s["m_chassis"])}" '
        f'diaginertia="{_v(Ixx, Ixx, Izz)}"/>',
        f'      <geom name="deck" type="cylinder" size="{_v(0.8 * p.b, 0.1 * r)}" '
        f'pos="0 0 {_v(0.5 * r)}" rgba="0.3 0.3 0.35 1" group="1"/>',
    ]
    for i, w in enumerate(wheel_layout(p), start=1):
        x_axis, y_axis = w["d"], np.array([0.0, 0.0, -1.0])  # z = x cross y = hinge axis
        ci = c_wheel[i - 1]
        lines += [
            f'      <body name="wheel{i}" pos="{_v(*w["pos"])}" '
            f'xyaxes="{_v(*x_axis, *y_axis)}">',
            f'        <joint name="wheel{i}" type="hinge" axis="0 0 1" '
            f'damping="{_v(cfg.wheel_viscous[i - 1])}" frictionloss="{_v(ci)}" '
            f'armature="{_v(armature)}" solreffriction="{_v(*_FRICTION_SOLREF)}" '
            f'solimpfriction="{_v(*_FRICTION_SOLIMP)}"/>',
            f'        <inertial pos="0 0 0" mass="{_v(s["m_hub"])}" '
            f'diaginertia="{_v(s["I_hub_diam"], s["I_hub_diam"], s["I_hub_axis"])}"/>',
            f'        <geom name="hub{i}" type="cylinder" '
            f'size="{_v(0.9 * Rc, 0.5 * s["hub_len"])}" rgba="0.8 0.5 0.1 1" group="1"/>',
        ]
        for k in range(N):
            psi = 0.5 * math.pi + 2 * math.pi * k / N
            c = (Rc * math.cos(psi), Rc * math.sin(psi), 0.0)
            t = (-math.sin(psi), math.cos(psi), 0.0)  # tangent to the rim
            lines += [
                f'        <body name="roller{i}_{k}" pos="{_v(*c)}">',
                f'          <joint name="roller{i}_{k}" type="hinge" axis="{_v(*t)}" '
                f'damping="{_v(cfg.roller_damping)}"/>',
                f'          <inertial pos="0 0 0" mass="{_v(s["m_roller"])}" '
                f'diaginertia="{_v(s["I_roller"], s["I_roller"], s["I_roller"])}"/>',
                f'          <geom name="roller{i}_{k}" type="sphere" size="{_v(rho)}" '
                'contype="1" rgba="0.1 0.1 0.1 1"/>',
                "        </body>",
            ]
        lines.append("      </body>")
    lines += ["    </body>", "  </worldbody>", "  <actuator>"]
    for i in range(1, 4):
        lines.append(
            f'    <general name="motor{i}" joint="wheel{i}" gainprm="{_v(gain)}" '
            f'biastype="affine" biasprm="{_v(0.0, 0.0, -emf)}" '
            f'ctrlrange="{_v(-p.u_max, p.u_max)}"/>')
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines)


# -- the plant -------------------------------------------------------------

def _yaw(q) -> float:
    w, x, y, z = (float(c) for c in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _quat_mul(a, b) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class MuJoCoPlant:
    """The MuJoCo robot, with the interface of :class:`omnimpc.plant.Plant`.

    Parameters
    ----------
    params : RobotParams
        Geometry, masses, motor constants, u_max and T_s of the robot (its
        body-axis friction fields are not used: friction is at the wheels).
    config : MuJoCoConfig
        Wheel friction, rollers, floor, encoder and simulation options.

    Attributes
    ----------
    params, config, t, pose
        As in Plant (``pose`` is the true [x_r, y_r, theta], theta unwrapped).
    mjcf : str
        The model text.
    model, data
        MuJoCo's ``MjModel`` and ``MjData`` (for inspection).
    """

    SETTLE_TIME = 0.2  # s of settling on the floor at construction
    COUNT_OFFSET = 0.5  # encoder count edges half a count from the rest angle (_measure)

    def __init__(self, params: RobotParams = TABLE_I, config: MuJoCoConfig | None = None) -> None:
        mujoco = _mujoco()
        self._mj = mujoco
        self.params = params
        self.config = config or MuJoCoConfig()
        self.mjcf = robot_mjcf(params, self.config)
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        m = self.model
        N = self.config.rollers_per_wheel

        def jid(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

        self._chassis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
        root = jid("root")
        self._root_q, self._root_v = int(m.jnt_qposadr[root]), int(m.jnt_dofadr[root])
        self._wheel_q = np.array([m.jnt_qposadr[jid(f"wheel{i}")] for i in (1, 2, 3)])
        self._wheel_v = np.array([m.jnt_dofadr[jid(f"wheel{i}")] for i in (1, 2, 3)])
        self._roller_v = np.array([[m.jnt_dofadr[jid(f"roller{i}_{k}")] for k in range(N)]
                                   for i in (1, 2, 3)])
        self._rho = mass_split(params, self.config)["rho"]
        self._layout = wheel_layout(params)
        self._settle()
        self.reset()

    # -- setup -----------------------------------------------------------
    def _settle(self) -> None:
        """Let the robot sink into its contacts at rest; keep that as the rest state."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        d.ctrl[:] = 0.0
        mj.mj_step(m, d, nstep=max(1, round(self.SETTLE_TIME / m.opt.timestep)))
        q = d.qpos.copy()
        # remove any drift of the settling: x = y = 0, yaw 0, wheels at 0
        q[self._root_q:self._root_q + 2] = 0.0
        quat = q[self._root_q + 3:self._root_q + 7]
        yaw = _yaw(quat)
        quat = _quat_mul((math.cos(-yaw / 2), 0.0, 0.0, math.sin(-yaw / 2)), quat)
        q[self._root_q + 3:self._root_q + 7] = quat / np.linalg.norm(quat)
        q[self._wheel_q] = 0.0
        self._rest_qpos = q

    def reset(self, pose=(0.0, 0.0, 0.0), x=(0.0, 0.0, 0.0)) -> None:
        """Place the robot at ``pose`` [m, m, rad] with body velocity ``x``, time 0.

        The wheels turn at the rolling speeds of ``x`` and every roller at the
        speed it would have in contact (no slip anywhere).
        """
        mj, m, d = self._mj, self.model, self.data
        pose = np.array(pose, dtype=float).reshape(3)
        x = np.array(x, dtype=float).reshape(3)
        mj.mj_resetData(m, d)
        q = self._rest_qpos.copy()
        a = self._root_q
        q[a:a + 2] = pose[:2]
        th = float(pose[2])
        q[a + 3:a + 7] = _quat_mul((math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)), q[a + 3:a + 7])
        d.qpos[:] = q
        c, s = math.cos(th), math.sin(th)
        v = self._root_v
        d.qvel[v:v + 3] = [c * x[0] - s * x[1], s * x[0] + c * x[1], 0.0]  # world frame
        d.qvel[v + 3:v + 6] = [0.0, 0.0, x[2]]  # body frame (upright: the same)
        d.qvel[self._wheel_v] = wheel_speeds(self.params, x)
        for i, w in enumerate(self._layout):
            # lateral speed of the wheel along its axle / rho (see the docstring)
            lateral = -(x[0] * w["pos"][0] + x[1] * w["pos"][1]) / self.params.b
            d.qvel[self._roller_v[i]] = lateral / self._rho
        d.ctrl[:] = 0.0
        mj.mj_forward(m, d)
        self.t = 0.0
        self.pose = pose.copy()
        self._u_pending = np.zeros(3)
        # the count edges sit half a count from the rest angle 0: no stray count at rest
        self.encoders = Encoders(self.config.encoder_cpr, self.config.noise_std,
                                 self.config.seed, edge=0.5)
        self.encoders.reset(self.wheel_angle)

    # -- interface -------------------------------------------------------
    def step(self, u, T: float | None = None) -> Measurement:
        """Apply voltages ``u`` [V] for one sample ``T`` [s] (default T_s); measure.

        ``u`` is saturated at +-u_max.  Non-finite voltages raise
        :class:`InputError`: a controller must never send them.
        """
        u = checked_voltages(u)
        T = self.params.T_s if T is None else float(T)
        if not (math.isfinite(T) and T > 0.0):
            raise InputError(f"T = {T!r}: need a sample time > 0 [s]")
        if self.config.input_delay:
            u, self._u_pending = self._u_pending, u
        u_applied = np.clip(u, -self.params.u_max, self.params.u_max)
        mj, m, d = self._mj, self.model, self.data
        n_sub = max(1, round(T / self.config.timestep))
        m.opt.timestep = T / n_sub
        d.ctrl[:] = u_applied
        # chunks short enough that the yaw turns by less than pi in one
        chunk = 50
        while n_sub > 0:
            n = min(chunk, n_sub)
            mj.mj_step(m, d, nstep=n)
            n_sub -= n
            self._update_pose()
        self.t += T
        return self._measure(T, u_applied)

    def _update_pose(self) -> None:
        a = self._root_q
        q = self.data.qpos
        yaw = _yaw(q[a + 3:a + 7])
        th = float(self.pose[2])
        th += (yaw - th + math.pi) % (2.0 * math.pi) - math.pi
        self.pose = np.array([float(q[a]), float(q[a + 1]), th])

    def _measure(self, T: float, u_applied: np.ndarray) -> Measurement:
        angle = self.wheel_angle
        enc = self.encoders
        omega = enc.sample(angle, T, enc.mean_speeds(angle, T) if enc.cpr is None else None)
        return Measurement(x=body_twist(self.params, omega), pose=self.pose.copy(),
                           u_applied=u_applied, t=self.t, wheel_speeds=omega)

    def initial_measurement(self) -> Measurement:
        """What the encoders report before the first sample: no count has changed, 0."""
        if self.config.encoder_cpr is None and self.config.noise_std == 0.0:
            x = self.state
        else:
            x = np.zeros(3)
        return Measurement(x=x, pose=self.pose.copy(), u_applied=np.zeros(3), t=self.t,
                           wheel_speeds=wheel_speeds(self.params, x))

    @property
    def state(self) -> np.ndarray:
        """True body velocities [v, v_n, w] [m/s, m/s, rad/s] of P in the body frame."""
        res = np.zeros(6)
        self._mj.mj_objectVelocity(self.model, self.data, self._mj.mjtObj.mjOBJ_BODY,
                                   self._chassis, res, 1)
        return np.array([res[3], res[4], res[2]])

    # -- extras (not in Plant's interface) ---------------------------------
    @property
    def wheel_angle(self) -> list[float]:
        """True wheel joint angles [rad] (what the encoders count; as Plant.wheel_angle)."""
        return [float(a) for a in self.data.qpos[self._wheel_q]]

    @property
    def wheel_joint_speeds(self) -> np.ndarray:
        """True wheel joint speeds [rad/s]."""
        return self.data.qvel[self._wheel_v].copy()

    @property
    def roller_speeds(self) -> np.ndarray:
        """True roller joint speeds [rad/s], shape (3, rollers_per_wheel)."""
        return self.data.qvel[self._roller_v].copy()

    @property
    def wheel_currents(self) -> np.ndarray:
        """Armature currents [A] of eq. (11) with L_a = 0: (u - K_v l omega)/R_a."""
        p = self.params
        return (self.data.ctrl - p.K_v * p.l * self.wheel_joint_speeds) / p.R_a
