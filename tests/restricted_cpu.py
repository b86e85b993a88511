"""The environment for a second run of the numerically sensitive suites on other kernels.

Prints ``NPY_DISABLE_CPU_FEATURES=... OPENBLAS_CORETYPE=...`` for ``env``: numpy's runtime
dispatch restricted to its baseline (every dispatchable feature family this CPU has is
disabled: AVX2/FMA3 = X86_V3, AVX512 = X86_V4, ...) and OpenBLAS forced to a core type other
than the one it detects (Nehalem: SSE-only kernels, unless that is already the detected one).
A test that passes only on one kernel's last bits then fails on the machine that runs
``make test``, not on a user's laptop (issue 20; docs/solver.md sec. on tolerances).

Run as ``python tests/restricted_cpu.py`` (the Makefile's ``test-py-restricted``).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

FALLBACK_CORE = "Nehalem"  # SSE4.2, no AVX: the farthest from the AVX2/AVX512 kernels
SECOND_CORE = "Core2"  # used if Nehalem is what OpenBLAS detects


def numpy_dispatch_features() -> list[str]:
    """Dispatchable (non-baseline) numpy feature families this CPU supports."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]


def openblas_core(env: dict | None = None) -> str | None:
    """The core type OpenBLAS selects (its OPENBLAS_VERBOSE=2 report), or None."""
    e = dict(os.environ if env is None else env, OPENBLAS_VERBOSE="2")
    code = "import numpy as n; n.ones((4, 4)) @ n.ones((4, 4))"
    out = subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                         timeout=120)
    m = re.search(r"Core:\s*(\S+)", out.stdout + out.stderr)
    return m.group(1) if m else None


def restricted_env() -> dict[str, str]:
    """The variables of the restricted run."""
    detected = openblas_core({k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"})
    env = {"OPENBLAS_CORETYPE": SECOND_CORE if detected == FALLBACK_CORE else FALLBACK_CORE}
    feats = numpy_dispatch_features()
    if feats:
        env["NPY_DISABLE_CPU_FEATURES"] = ",".join(feats)
    return env


if __name__ == "__main__":
    print(" ".join(f"{k}={v}" for k, v in restricted_env().items()))
