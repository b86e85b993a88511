"""Fig. 2 analogue: model against the (simulated) robot in open loop, and the dead zone.

(a) v(t) for u = (0, 3 V, -3 V) from rest: the discrete model (eq. 15) and
    the plant (stick-slip, armature dynamics, encoders with noise).
(b) steady speed v against U for u = (0, U, -U), each run from rest: the
    model's steady state (eq. 13 at dx/dt = 0) and the plant's.  The plant's
    dead zone is wider than the model's because break-away (static) friction
    exceeds Coulomb friction.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import plots
from ..discretize import discretize
from ..model import continuous_model, drive_gains, round_off_zero
from ..params import TABLE_I, RobotParams
from ..plant import Plant, PlantConfig
from .output import write_csv

__all__ = ["run", "steady_speed_v", "ROBOT_CONFIG"]

# The "robot" of this figure: armature dynamics on, 512-line quadrature
# encoder on the motor (x4, gear 19:1 -> counts per wheel rev), small noise.
ROBOT_CONFIG = PlantConfig(electrical=True, encoder_cpr=512 * 4 * 19, noise_std=0.02, seed=2)


def steady_speed_v(params: RobotParams, U: float) -> float:
    """Model steady speed v [m/s] for u = (0, U, -U) [V]: eq. (13) with dx/dt = 0.

    Along v the drive is 2 cos(delta) k_u U; it moves only if that exceeds C_v.
    """
    k_u, k_d = drive_gains(params)
    drive = 2.0 * math.cos(params.delta) * k_u * U
    g2 = 2.0 * math.cos(params.delta) ** 2  # (G G')[0, 0]
    if abs(drive) <= params.C_v:
        return 0.0
    return (drive - math.copysign(params.C_v, drive)) / (k_d * g2 + params.B_v)


def _rise_time(t: np.ndarray, v: np.ndarray, v_final: float) -> float:
    """Time [s] at which v first reaches 63.2 % of v_final (linear interpolation)."""
    level = (1.0 - math.exp(-1.0)) * v_final
    k = int(np.argmax(v >= level))
    if k == 0:
        return math.nan
    return float(t[k - 1] + (level - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1]))


def _open_loop(params: RobotParams, duration: float):
    u = np.array([0.0, 3.0, -3.0])
    d = discretize(continuous_model(params))
    n = round(duration / params.T_s)
    t = np.arange(n + 1) * params.T_s
    x_model = np.zeros((n + 1, 3))
    A, B, K = np.abs(d.Ad), np.abs(d.Bd), np.abs(d.Kd)
    for k in range(n):  # eq. (15)
        x, s = x_model[k], np.sign(x_model[k])
        # v_n, w stay exactly 0 (u drives v alone): with FMA kernels B_d u gives +-1e-17
        # there, and sgn of that would start Coulomb friction on an axis at rest
        x_model[k + 1] = round_off_zero(d.Ad @ x + d.Bd @ u + d.Kd @ s,
                                        A @ np.abs(x) + B @ np.abs(u) + K @ np.abs(s))
    plant = Plant(params, ROBOT_CONFIG)
    x_robot = np.zeros((n + 1, 3))
    for k in range(n):
        x_robot[k + 1] = plant.step(u).x
    return t, x_model, x_robot


def _dead_zone(params: RobotParams, voltages: np.ndarray, hold: float):
    v_model = np.array([steady_speed_v(params, U) for U in voltages])
    v_plant = np.zeros_like(voltages)
    config = PlantConfig(dt=2e-3)
    for i, U in enumerate(voltages):
        plant = Plant(params, config)
        plant.step([0.0, U, -U], hold)
        v_plant[i] = plant.state[0]
    return v_model, v_plant


def run(out_dir: str | Path, params: RobotParams = TABLE_I) -> tuple[dict, str]:
    """Run Fig. 2, write PNGs and CSVs into ``out_dir``; return ``(metrics, report_md)``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    t, x_model, x_robot = _open_loop(params, 2.0)
    write_csv(
        out / "fig2a_open_loop.csv",
        ["t_s", "v_model_mps", "v_robot_mps", "vn_model_mps", "vn_robot_mps"],
        zip(t, x_model[:, 0], x_robot[:, 0], x_model[:, 1], x_robot[:, 1], strict=True),
    )
    fig, ax = plots.new_axes("Fig. 2(a): v for u = (0, 3, -3) V", "t [s]", "v [m/s]")
    ax.plot(t, x_model[:, 0], label="model (eq. 15)")
    ax.plot(t, x_robot[:, 0], label="robot (simulated plant)", **plots.REF_STYLE)
    ax.legend()
    plots.save(fig, out / "fig2a_open_loop.png")

    voltages = np.round(np.arange(-1.5, 1.5 + 1e-9, 0.025), 6)
    v_model, v_plant = _dead_zone(params, voltages, hold=1.0)
    write_csv(
        out / "fig2b_dead_zone.csv",
        ["U_V", "v_model_mps", "v_plant_mps"],
        zip(voltages, v_model, v_plant, strict=True),
    )
    fig, ax = plots.new_axes(
        "Fig. 2(b): dead zone, u = (0, U, -U)", "U [V]", "steady v [m/s]"
    )
    ax.plot(voltages, v_model, label="model (Coulomb)")
    ax.plot(voltages, v_plant, label="plant (stick-slip, from rest)", **plots.REF_STYLE)
    ax.legend()
    plots.save(fig, out / "fig2b_dead_zone.png")

    k_u, _ = drive_gains(params)
    stuck = voltages[(v_plant == 0.0)]
    moving = voltages[v_plant > 0.0]
    steady = steady_speed_v(params, 3.0)
    x_final = float(x_robot[-1, 0])
    A = continuous_model(params).A
    metrics = {
        "fig2": {
            "steady_v_model_mps": steady,
            "steady_v_robot_mps": x_final,
            "time_constant_model_s": -1.0 / float(A[0, 0]),
            "time_constant_robot_s": _rise_time(t, x_robot[:, 0], x_final),
            "deadzone_model_V": params.C_v / (2 * math.cos(params.delta) * k_u),
            "breakaway_theory_V": params.Cs_v / (2 * math.cos(params.delta) * k_u),
            "deadzone_plant_V": float(stuck.max()) if stuck.size else 0.0,
            "first_moving_plant_V": float(moving.min()) if moving.size else math.nan,
        }
    }
    m = metrics["fig2"]
    report = "\n".join(
        [
            "## Fig. 2 - model and robot in open loop",
            "",
            "| quantity | ours | paper |",
            "|---|---|---|",
            f"| steady v for u = (0, 3, -3) V, model | {m['steady_v_model_mps']:.3f} m/s "
            "| ~0.78 m/s (Fig. 2a) |",
            f"| steady v, simulated robot | {m['steady_v_robot_mps']:.3f} m/s | robot curve "
            "close to the model |",
            f"| time constant, model / robot | {m['time_constant_model_s']:.3f} s / "
            f"{m['time_constant_robot_s']:.3f} s | 1/7.51 s = 0.133 s (Table I) |",
            f"| dead zone half-width, model (C_v) | {m['deadzone_model_V']:.3f} V | - |",
            f"| dead zone half-width, plant (Cs_v, from rest) | {m['deadzone_plant_V']:.3f} V "
            f"(theory {m['breakaway_theory_V']:.3f} V) | - |",
            "",
            "The paper's Fig. 2 is a plot only; its steady speed follows from Table I.",
            "The plant's dead zone is wider than the model's because its break-away",
            "friction Cs_v exceeds the Coulomb level C_v (our assumption: 25 % above).",
            "",
        ]
    )
    return metrics, report
