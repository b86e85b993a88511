"""Sweep configuration files (TOML): validation with one-line errors, and the run list.

A configuration names a design, the experiments, the controllers, the
repetitions (seeds) and the axes::

    [sweep]
    design = "grid"            # "grid": every combination; "random": `samples` draws
    samples = 200              # random only
    seed = 0                   # seeds the random draws and the first repetition's noise
    seeds = 3                  # repetitions per point: noise seeds seed, seed+1, ...
    experiments = ["deadzone"] # square, fig4ab, fig4cd, deadzone, circle, figure8
    controllers = ["MPC-COMP", "MPC-NOCOMP", "MPC-LMI", "PID"]
    plant = "simulated"        # or "mujoco" (the physics robot; Python loop)

    [grid]                     # axis = [values]   (design = "grid")
    noise_std = [0.0, 0.02, 0.05]
    cs_ratio = [1.0, 1.25, 1.5]

    [random]                   # axis = [low, high] (design = "random"), or a list of
    mismatch_M = [-0.5, 0.5]   # choices for text axes: bound = ["first", "horizon"]

    [fixed]                    # axis = value for every run
    encoder_cpr = 38912

Axes (:data:`AXES`, with their defaults = the demo's robot and the paper's tuning):
plant ``noise_std`` [rad/s], ``encoder_cpr`` (0: exact speeds), ``cs_ratio``
(break-away / Coulomb, >= 1), ``input_delay`` (0, 1), ``mismatch_M``,
``mismatch_I_n``, ``mismatch_B``, ``mismatch_C`` (the plant's value is the
controller's times 1 + m, |m| <= 0.5; B and C scale all three axes),
``friction_error_1``..``_3`` (the friction the controller identified at wheel i is
the true one times 1 + e, e in [-0.5, 1]: its compensation voltage on wheel i is
scaled, ``MPCTuning.friction_scale``; controllers without a friction model ignore it),
``floor_friction`` and ``wheel_breakaway_V`` (MuJoCo only: the floor's
friction coefficient, and the wheels' break-away friction as the motor voltage
that balances it at stall, omnimpc.mujoco_robot; cs_ratio, mismatch_B and mismatch_C are
the simulated robot's only); tuning ``Q``, ``R``, ``H_p``, ``H_u``,
``bound``, ``sign_at_rest`` (MPC controllers; MPC-COMP-REF always uses the
reference's sign).  Every error names the key, the value and the rule.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..controllers import CONTROLLERS
from ..errors import InputError

__all__ = ["AXES", "EXPERIMENTS", "SweepConfig", "load_config", "parse_config", "Point",
           "EXAMPLE"]

EXPERIMENTS = ("square", "fig4ab", "fig4cd", "deadzone", "circle", "figure8")
PLANTS = ("simulated", "mujoco")


def _real(lo=-math.inf, hi=math.inf, lo_open=False):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return "must be a finite number"
        if (v <= lo if lo_open else v < lo) or v > hi:
            return f"must be in {'(' if lo_open else '['}{lo}, {hi}]"
        return None
    return check


def _integer(lo, hi):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            return f"must be an integer in {lo}..{hi}"
        return None
    return check


def _choice(*options):
    def check(v):
        return None if v in options else f"must be one of {', '.join(map(str, options))}"
    return check


#: axis -> (default, check, kind) ; kind "real" | "int" | "text"
AXES = {
    "noise_std": (0.0, _real(0.0, 10.0), "real"),
    "encoder_cpr": (38912, _integer(0, 10_000_000), "int"),
    "cs_ratio": (1.25, _real(1.0, 10.0), "real"),
    "input_delay": (0, _integer(0, 1), "int"),
    "mismatch_M": (0.0, _real(-0.5, 0.5), "real"),
    "mismatch_I_n": (0.0, _real(-0.5, 0.5), "real"),
    "mismatch_B": (0.0, _real(-0.5, 0.5), "real"),
    "mismatch_C": (0.0, _real(-0.5, 0.5), "real"),
    "friction_error_1": (0.0, _real(-0.5, 1.0), "real"),
    "friction_error_2": (0.0, _real(-0.5, 1.0), "real"),
    "friction_error_3": (0.0, _real(-0.5, 1.0), "real"),
    "floor_friction": (1.0, _real(0.0, 10.0, lo_open=True), "real"),
    "wheel_breakaway_V": (1.5, _real(0.0, 6.0), "real"),
    "Q": (100.0, _real(0.0, 1e9, lo_open=True), "real"),
    "R": (0.01, _real(0.0, 1e9, lo_open=True), "real"),
    "H_p": (3, _integer(1, 64), "int"),
    "H_u": (3, _integer(1, 16), "int"),
    "bound": ("first", _choice("first", "horizon"), "text"),
    "sign_at_rest": ("zero", _choice("zero", "reference"), "text"),
}
_SWEEP_KEYS = {"design", "samples", "seed", "seeds", "experiments", "controllers", "plant"}


@dataclass(frozen=True)
class Point:
    """One run: experiment, controller, plant kind, repetition, noise seed and every axis."""

    experiment: str
    controller: str
    plant: str
    rep: int
    seed: int
    axes: tuple  # ((name, value), ...) in AXES order

    @property
    def values(self) -> dict:
        return dict(self.axes)

    @property
    def outcome_id(self) -> str:
        """Like :attr:`run_id` but without the seed where the seed cannot matter (no
        noise: the seed only seeds the wheel-speed noise), so that repetitions of a
        noise-free point are computed once."""
        if self.values["noise_std"] == 0.0:
            return Point(self.experiment, self.controller, self.plant, 0, -1, self.axes).run_id
        return self.run_id

    @property
    def run_id(self) -> str:
        """Stable hash of everything that defines the run (resumability key)."""
        key = {"experiment": self.experiment, "controller": self.controller,
               "plant": self.plant, "seed": self.seed, **self.values}
        return hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepConfig:
    design: str
    samples: int
    seed: int
    seeds: int
    experiments: tuple
    controllers: tuple
    plant: str
    grid: dict
    random: dict
    fixed: dict

    @property
    def swept(self) -> list[str]:
        """The axes that vary, in AXES order."""
        src = self.grid if self.design == "grid" else self.random
        return [a for a in AXES if a in src]

    def points(self) -> list[Point]:
        """Every run, in a fixed order (deterministic for the config)."""
        combos = []
        if self.design == "grid":
            names = self.swept
            for values in itertools.product(*(self.grid[n] for n in names)):
                combos.append(dict(zip(names, values, strict=True)))
        else:
            rng = np.random.default_rng(self.seed)
            for _ in range(self.samples):
                c = {}
                for n in self.swept:
                    spec, kind = self.random[n], AXES[n][2]
                    if kind == "text" or len(spec) != 2:
                        c[n] = spec[int(rng.integers(len(spec)))]
                    elif kind == "int":
                        c[n] = int(rng.integers(spec[0], spec[1] + 1))
                    else:
                        c[n] = float(rng.uniform(spec[0], spec[1]))
                combos.append(c)
        out = []
        for combo in combos:
            values = {n: self.fixed.get(n, AXES[n][0]) for n in AXES}
            values.update(combo)
            axes = tuple((n, values[n]) for n in AXES)
            for exp in self.experiments:
                for ctrl in self.controllers:
                    for rep in range(self.seeds):
                        out.append(Point(exp, ctrl, self.plant, rep, self.seed + rep, axes))
        return out


def _fail(where: str, key: str, value, rule: str):
    shown = json.dumps(value, default=str)
    if len(shown) > 80:
        shown = shown[:80] + "..."
    raise InputError(f"{where}{key} = {shown}: {rule}")


def _check_axis(where, name, value):
    if name not in AXES:
        _fail(where, name, value, f"unknown axis; axes are {', '.join(AXES)}")
    rule = AXES[name][1](value)
    if rule:
        _fail(where, name, value, rule)


def parse_config(data: dict, where: str = "") -> SweepConfig:
    """Check a parsed TOML document; :class:`InputError` names key, value and rule."""
    for section in data:
        if section not in ("sweep", "grid", "random", "fixed"):
            _fail(where, section, "...", "unknown section; sections are sweep, grid, random, "
                  "fixed")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        _fail(where, "sweep", sw, "a [sweep] table is required")
    for k in sw:
        if k not in _SWEEP_KEYS:
            _fail(where, f"sweep.{k}", sw[k],
                  f"unknown key; keys are {', '.join(sorted(_SWEEP_KEYS))}")
    design = sw.get("design", "grid")
    if design not in ("grid", "random"):
        _fail(where, "sweep.design", design, "must be grid or random")
    samples = sw.get("samples", 0 if design == "grid" else None)
    if design == "random" and (isinstance(samples, bool) or not isinstance(samples, int)
                               or not 1 <= samples <= 10_000_000):
        _fail(where, "sweep.samples", samples, "random design: an integer in 1..10000000")
    seed = sw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        _fail(where, "sweep.seed", seed, "must be an integer in 0..2147483647")
    seeds = sw.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= 10_000:
        _fail(where, "sweep.seeds", seeds, "must be an integer in 1..10000")
    exps = sw.get("experiments", ["square"])
    if not isinstance(exps, list) or not exps:
        _fail(where, "sweep.experiments", exps, "must be a non-empty list")
    for e in exps:
        if e not in EXPERIMENTS:
            _fail(where, "sweep.experiments", e, f"must be one of {', '.join(EXPERIMENTS)}")
    ctrls = sw.get("controllers", ["MPC-COMP"])
    if not isinstance(ctrls, list) or not ctrls:
        _fail(where, "sweep.controllers", ctrls, "must be a non-empty list")
    for c in ctrls:
        if c not in CONTROLLERS:
            _fail(where, "sweep.controllers", c, f"must be one of {', '.join(CONTROLLERS)}")
    plant = sw.get("plant", "simulated")
    if plant not in PLANTS:
        _fail(where, "sweep.plant", plant, "must be simulated or mujoco")
    tables = {}
    for section in ("grid", "random", "fixed"):
        t = data.get(section, {})
        if not isinstance(t, dict):
            _fail(where, section, t, "must be a table of axis = value")
        tables[section] = t
    if design == "grid" and tables["random"]:
        _fail(where, "random", list(tables["random"]), "needs sweep.design = \"random\"")
    if design == "random" and tables["grid"]:
        _fail(where, "grid", list(tables["grid"]), "needs sweep.design = \"grid\"")
    for name, values in tables["grid"].items():
        if not isinstance(values, list) or not values:
            _fail(where, f"grid.{name}", values, "must be a non-empty list of values")
        for v in values:
            _check_axis(where + "grid.", name, v)
    for name, spec in tables["random"].items():
        kind = AXES.get(name, (None, None, None))[2]
        if kind is None:
            _check_axis(where + "random.", name, spec)
        if not isinstance(spec, list) or not spec:
            _fail(where, f"random.{name}", spec, "must be [low, high] or a list of choices")
        for v in spec:
            _check_axis(where + "random.", name, v)
        if kind != "text" and len(spec) == 2 and not spec[0] <= spec[1]:
            _fail(where, f"random.{name}", spec, "needs low <= high")
    for name, v in tables["fixed"].items():
        _check_axis(where + "fixed.", name, v)
        if name in tables["grid"] or name in tables["random"]:
            _fail(where, f"fixed.{name}", v, "is also swept")
    # axes the chosen plant does not have: the simulated robot has no floor; the MuJoCo
    # robot's friction is at its wheels (omnimpc.mujoco_robot), not the body-axis B, C, Cs
    unused = ("floor_friction", "wheel_breakaway_V") if plant == "simulated" else \
        ("cs_ratio", "mismatch_B", "mismatch_C")
    for section in ("grid", "random", "fixed"):
        for name in unused:
            if name in tables[section]:
                _fail(where, f"{section}.{name}", tables[section][name],
                      f"not an axis of plant = \"{plant}\"")
    cfg = SweepConfig(design, int(samples or 0), seed, seeds, tuple(exps), tuple(ctrls), plant,
                      tables["grid"], tables["random"], tables["fixed"])
    for pt in cfg.points():
        v = pt.values
        if v["H_u"] > v["H_p"]:
            _fail(where, "H_u", v["H_u"], f"must be <= H_p (= {v['H_p']} in one of the runs)")
    return cfg


def load_config(path) -> SweepConfig:
    """Read and check a sweep TOML file."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not TOML: {exc}") from None
    return parse_config(data, where=f"{path}: ")


#: ``omnimpc sweep --example``: where does friction compensation pay off (Fig. 5's claim)?
EXAMPLE = """\
# omnimpc sweep: where does friction compensation pay off?  (Fig. 5's claim)
# Dead-zone width of each controller over wheel-speed noise x static/Coulomb friction,
# three noise seeds per point.  Run:  omnimpc sweep this.toml --out sweep-fig5/
[sweep]
design = "grid"
experiments = ["deadzone"]
controllers = ["MPC-COMP", "MPC-COMP-REF", "MPC-COMP-W", "MPC-COMP-OF", "MPC-NOCOMP",
               "MPC-LMI", "PID"]
seeds = 3
seed = 0
plant = "simulated"

[grid]
noise_std = [0.0, 0.01, 0.02, 0.05, 0.1]   # rad/s on each measured wheel speed
cs_ratio = [1.0, 1.25, 1.5, 2.0]           # break-away / Coulomb friction of the plant

[fixed]
encoder_cpr = 38912                        # 512 lines x4 x gear 19, as in the demo's robot
"""
