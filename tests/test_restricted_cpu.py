"""The restricted-dispatch run of `make test` really runs on other kernels.

Checked in a child process with the environment `tests/restricted_cpu.py` prints, against
numpy's and OpenBLAS's own reports (np.show_runtime's "found" dispatch targets,
OPENBLAS_VERBOSE's core), not against the script's intent.
"""

import os
import subprocess
import sys

from restricted_cpu import numpy_dispatch_features, openblas_core, restricted_env


def test_restricted_env_takes_effect():
    env = restricted_env()
    child = dict(os.environ, **env)
    out = subprocess.run([sys.executable, "-c", "import numpy; numpy.show_runtime()"],
                         env=child, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    found = out.stdout.split("'found':", 1)[1].split("]", 1)[0]
    have = numpy_dispatch_features()
    disabled = [f for f in env.get("NPY_DISABLE_CPU_FEATURES", "").split(",") if f]
    assert sorted(disabled) == sorted(have)  # every family this CPU has, none it lacks
    for feat in disabled:
        assert f"'{feat}'" not in found, out.stdout
    assert openblas_core(child) == env["OPENBLAS_CORETYPE"]
    assert openblas_core({k: v for k, v in os.environ.items()
                          if k != "OPENBLAS_CORETYPE"}) != env["OPENBLAS_CORETYPE"]
