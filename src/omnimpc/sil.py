"""Software in the loop: an exported controller (``omnimpc export``), compiled, as a Controller.

The C files that go on the robot, built for this machine as a shared library
and stepped from Python through ``PREFIX_step``: any experiment can then run
the exported code against any plant (``omnimpc compare --controllers
exported:DIR,...``, the MuJoCo robot with ``--plant mujoco``).  The
controller's state (plan, the robust sign's memory, the observer's estimate)
is the exported file's own static buffer, so every instance loads its own copy
of the library; ``reset`` calls ``PREFIX_setup``.
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .contracts import ControlResult, Status
from .errors import ParameterError

__all__ = ["ExportedController", "EXPORTED_PREFIXES", "parse_spec", "Recorder",
           "closed_loop_sequence"]

#: Controller names of this form run an export: ``exported:DIR`` (double) or
#: ``exported-float:DIR`` (compiled with -DOMC_FLOAT, as for the Cortex-M4F).
EXPORTED_PREFIXES = {"exported:": False, "exported-float:": True}

# omc_status of a step whose u is its own solution (the others are the fallback)
_SOLVED = (Status.SOLVED, Status.MAX_ITER)


def parse_spec(name: str):
    """(directory, single precision) of an ``exported[-float]:DIR`` name, else None."""
    for prefix, single in EXPORTED_PREFIXES.items():
        if name.startswith(prefix):
            return name[len(prefix):], single
    return None


def _find_export(directory: Path) -> str:
    """The PREFIX of the one PREFIX.h / PREFIX.c pair omnimpc export wrote in ``directory``."""
    if not directory.is_dir():
        raise ParameterError("exported", str(directory), "is not a directory (omnimpc export "
                             "--out DIR writes one)")
    found = []
    for h in sorted(directory.glob("*.h")):
        prefix = h.stem
        if (directory / f"{prefix}.c").is_file() and \
                f"int {prefix}_step(" in h.read_text(encoding="utf-8", errors="replace"):
            found.append(prefix)
    if len(found) != 1:
        raise ParameterError("exported", str(directory), f"holds {len(found)} exported "
                             "controllers (PREFIX.h + PREFIX.c of omnimpc export); need one")
    return found[0]


class ExportedController:
    """The exported controller in ``directory``, compiled for the host.

    Parameters
    ----------
    directory : path
        Where ``omnimpc export --out`` wrote ``PREFIX.h`` and ``PREFIX.c``.
    single : bool
        Compile with ``-DOMC_FLOAT`` (single precision, the M4F build).

    Raises
    ------
    ParameterError
        No export (or several) in ``directory``, no C compiler, a failed build or setup.
    """

    def __init__(self, directory, single: bool = False) -> None:
        d = Path(directory)
        prefix = _find_export(d)
        header = (d / f"{prefix}.h").read_text(encoding="utf-8")
        U = prefix.upper()

        def define(key: str, pattern: str = r"(\S+)"):
            m = re.search(rf"^#define {U}_{key} {pattern}", header, re.M)
            return m.group(1) if m else None

        self.H_p = int(define("HP") or 0)
        if self.H_p < 1:
            raise ParameterError("exported", str(d), f"{prefix}.h has no {U}_HP")
        t_s = define("T_S")
        self.T_s = float(t_s) if t_s is not None else None
        base = define("CONTROLLER", r'"([^"]*)"') or prefix
        self.name = f"{base} (exported{', float' if single else ''})"
        self.single = bool(single)
        self._lib = self._build(d, prefix, single)
        dp = ctypes.POINTER(ctypes.c_double)
        self._setup = getattr(self._lib, f"{prefix}_setup")
        self._setup.restype = ctypes.c_int
        self._step = getattr(self._lib, f"{prefix}_step")
        self._step.argtypes = [dp, dp, dp]
        self._step.restype = ctypes.c_int
        self._dp = dp
        self._xbar_len = 3 * self.H_p
        self.reset()

    @staticmethod
    def _build(d: Path, prefix: str, single: bool):
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if not cc:
            raise ParameterError("exported", str(d), "needs a C compiler (cc) to build")
        # a library per instance: the controller's state is the file's static buffer
        with tempfile.TemporaryDirectory(prefix="omnimpc-sil-") as tmp:
            lib = Path(tmp) / f"lib{prefix}.so"
            cmd = [cc, "-std=c99", "-O2", "-fPIC", "-shared", *(["-DOMC_FLOAT"] if single else []),
                   "-I", str(d), str(d / f"{prefix}.c"), "-o", str(lib), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if res.returncode != 0:
                first = (res.stderr.strip().splitlines() or ["?"])[0]
                raise ParameterError("exported", str(d), f"does not compile: {first}")
            return ctypes.CDLL(str(lib))  # mapped: the file may go

    def reset(self) -> None:
        """``PREFIX_setup``: a fresh controller (plan, sign memory, observer)."""
        err = self._setup()
        if err != 0:
            raise ParameterError("exported", self.name, f"setup failed: omc_error {err}")

    def step(self, x, xbar) -> ControlResult:
        """``PREFIX_step`` on x (3) and xbar (H_p x 3); u as the exported code returns it."""
        xa = np.ascontiguousarray(x, dtype=np.float64).reshape(3)
        xb = np.ascontiguousarray(xbar, dtype=np.float64).reshape(self._xbar_len)
        u = np.zeros(3)
        st = self._step(xa.ctypes.data_as(self._dp), xb.ctypes.data_as(self._dp),
                        u.ctypes.data_as(self._dp))
        uu = tuple(float(v) for v in u)
        return ControlResult(u=uu, u_c=uu, status=int(st), fallback=st not in _SOLVED)


class Recorder:
    """A controller that records what it was given and what it answered, step by step:
    the sequence an exported copy must reproduce (tests/test_export.py, make footprint)."""

    def __init__(self, ctrl) -> None:
        self.ctrl, self.name, self.H_p = ctrl, ctrl.name, ctrl.H_p
        self.T_s = getattr(ctrl, "T_s", None)
        self.x, self.xbar, self.u, self.status = [], [], [], []

    def reset(self) -> None:
        if self.x:
            raise RuntimeError("a recorded sequence comes from one fresh controller")
        self.ctrl.reset()

    def step(self, x, xbar):
        r = self.ctrl.step(x, xbar)
        self.x.append(np.array(x, dtype=float))
        self.xbar.append(np.array(xbar, dtype=float).ravel())
        self.u.append(tuple(float(v) for v in r.u))
        self.status.append(int(r.status))
        return r


def closed_loop_sequence(controller, params, plant_config, laps: float = 6.0) -> Recorder:
    """``controller`` in the loop on omnimpc's plant: the square of Table II, then a
    figure eight of ``laps`` laps (16 s each); every step recorded (about 320 + 320 laps
    steps at 50 ms), the controller's state carried from one run into the next."""
    from .guidance import TABLE_II, FigureEightPath, GoalGuidance, PathGuidance
    from .loop import run_closed_loop
    from .plant import Plant

    rec = Recorder(controller)
    run_closed_loop(rec, GoalGuidance(TABLE_II), Plant(params, plant_config), 40.0)
    path = FigureEightPath(size=0.6, period=16.0, laps=laps)
    plant = Plant(params, plant_config)
    plant.reset(pose=path.pose(0.0))
    run_closed_loop(rec, PathGuidance(path, params.T_s), plant, path.duration,
                    stop_when_done=False)
    return rec
