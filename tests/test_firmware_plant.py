"""The firmware's C plant (firmware/sim/omc_plant.c) against omnimpc.plant.

The C plant is built here with the system compiler into a shared library and
driven through ctypes with the same voltage sequences as the Python plant
(the reference); pose, true and measured velocities, armature currents,
wheel angles and encoder counts must agree to 1e-9 at every sample.
"""

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from omnimpc import TABLE_I
from omnimpc.params import _FIELDS
from omnimpc.plant import Plant, PlantConfig

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "firmware" / "sim"
TOL = 1e-9

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")


class Params(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name, _, _ in _FIELDS]


class Config(ctypes.Structure):
    _fields_ = [("dt", ctypes.c_double), ("electrical", ctypes.c_int),
                ("encoder_cpr", ctypes.c_uint32), ("input_delay", ctypes.c_int)]


class Meas(ctypes.Structure):
    _fields_ = [("x", ctypes.c_double * 3), ("pose", ctypes.c_double * 3),
                ("u_applied", ctypes.c_double * 3), ("t", ctypes.c_double),
                ("wheel_speeds", ctypes.c_double * 3)]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("plant") / "libomc_plant.so"
    subprocess.run(["cc", "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
                    "-pedantic", "-fPIC", "-shared", str(SIM / "omc_plant.c"), "-o", str(out),
                    "-lm"], check=True)
    so = ctypes.CDLL(str(out))
    so.omc_plant_size.restype = ctypes.c_ulong
    so.omc_plant_step.argtypes = [ctypes.c_void_p, ctypes.c_double * 3, ctypes.c_double,
                                  ctypes.POINTER(Meas)]
    so.omc_plant_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(Params), ctypes.POINTER(Config)]
    so.omc_plant_counts.argtypes = [ctypes.c_void_p, ctypes.c_int64 * 3]
    return so


class CPlant:
    """The C plant with omnimpc.plant.Plant's step(u, T) interface."""

    def __init__(self, lib, params, config):
        self.lib = lib
        self.buf = ctypes.create_string_buffer(lib.omc_plant_size())
        p = Params(*[getattr(params, name) for name, _, _ in _FIELDS])
        c = Config(config.dt, int(config.electrical), config.encoder_cpr or 0,
                   config.input_delay)
        assert lib.omc_plant_init(self.buf, ctypes.byref(p), ctypes.byref(c)) == 0

    def step(self, u, T=0.0):
        m = Meas()
        assert self.lib.omc_plant_step(self.buf, (ctypes.c_double * 3)(*u), T,
                                       ctypes.byref(m)) == 0
        return m

    def counts(self):
        c = (ctypes.c_int64 * 3)()
        self.lib.omc_plant_counts(self.buf, c)
        return list(c)

    def field(self, offset_doubles, n=3):
        """Doubles of the struct from omc_plant.h's layout (for currents, wheel angles)."""
        arr = (ctypes.c_double * (offset_doubles + n)).from_buffer(self.buf)
        return list(arr[offset_doubles:offset_doubles + n])


# omc_plant layout in doubles: p (21) + cfg (dt, int, uint32, int: 3 doubles' room) + G (9)
# + k_u, k_d + mass, B, C, Cs (12) + t + pose (3) + x (3) + current (3) + wheel_angle (3)
_CFG = 3
_CURRENT = 21 + _CFG + 9 + 2 + 12 + 1 + 3 + 3
_ANGLE = _CURRENT + 3


def sequences():
    rng = np.random.default_rng(7)
    yield "random", [tuple(rng.uniform(-7.0, 7.0, 3)) for _ in range(60)]
    # stick-slip: near break-away (0.449 V along v), reversals, rests
    seq = [(0.0, 0.44, -0.44)] * 10 + [(0.0, 0.46, -0.46)] * 10 + [(0.0, 0.0, 0.0)] * 10
    seq += [(1.5, -0.3, 2.0)] * 10 + [(-3.0, 3.0, -1.0)] * 10 + [(0.2, 0.2, 0.2)] * 10
    yield "stick-slip", seq


CONFIGS = {
    "ideal": PlantConfig(),
    "encoder": PlantConfig(encoder_cpr=512 * 4 * 19),
    "electrical": PlantConfig(electrical=True),
    "electrical+encoder": PlantConfig(electrical=True, encoder_cpr=512 * 4 * 19),
    "coarse-encoder+delay": PlantConfig(encoder_cpr=360, input_delay=1, dt=2e-3),
}


@pytest.mark.parametrize("cfg_name", list(CONFIGS))
@pytest.mark.parametrize("seq_name", ["random", "stick-slip"])
def test_c_plant_matches_python_plant(lib, cfg_name, seq_name):
    config = CONFIGS[cfg_name]
    us = dict(sequences())[seq_name]
    py, c = Plant(TABLE_I, config), CPlant(lib, TABLE_I, config)
    worst = 0.0
    for k, u in enumerate(us):
        T = 0.05 if k % 7 else 0.0123  # also partial periods (a command arriving mid-period)
        mp, mc = py.step(u, T), c.step(u, T)
        for a, b in ((mp.x, mc.x), (mp.pose, mc.pose), (mp.wheel_speeds, mc.wheel_speeds),
                     (py.state, c.field(21 + _CFG + 9 + 2 + 12 + 1 + 3)),
                     (py.current, c.field(_CURRENT)), (py.wheel_angle, c.field(_ANGLE))):
            diff = float(np.max(np.abs(np.asarray(a) - np.asarray(list(b)))))
            worst = max(worst, diff)
        np.testing.assert_array_equal(mp.u_applied, list(mc.u_applied))
        assert mc.t == pytest.approx(mp.t, abs=1e-12)
        if config.encoder_cpr:
            q = 2.0 * math.pi / config.encoder_cpr
            assert c.counts() == [math.floor(a / q) for a in py.wheel_angle]
    assert worst <= TOL, f"max |C - Python| = {worst:.3g}"
    print(f"{cfg_name}/{seq_name}: max |C - Python| = {worst:.3g}")


def test_c_plant_rejects_bad_input(lib):
    c = CPlant(lib, TABLE_I, PlantConfig())
    m = Meas()
    assert lib.omc_plant_step(c.buf, (ctypes.c_double * 3)(math.nan, 0, 0), 0.0,
                              ctypes.byref(m)) == 3
    bad = Params(*[getattr(TABLE_I, name) for name, _, _ in _FIELDS])
    bad.M = -1.0
    cfg = Config(1e-3, 0, 0, 0)
    assert lib.omc_plant_init(ctypes.create_string_buffer(lib.omc_plant_size()),
                              ctypes.byref(bad), ctypes.byref(cfg)) == 2
