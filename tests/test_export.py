"""omnimpc export: the exported C equals MPCComp.step; float within 1e-4 V of exact.

The exported pair is compiled here with the host's C compiler, as double and
with -DOMC_FLOAT, and run on the benchmark's 2 039 instances (benchmarks/
bench.py make_instances), in order, from a fresh setup, as MPCComp.step runs
them.  Float is also held against the extended-precision reference of the
benchmark (quadprog's active set re-solved in long double: independent of
the core).  The cross builds, freestanding with -Werror and their undefined
symbols: ``make export-check``.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import bench
from omnimpc import TABLE_I
from omnimpc.cli import main
from omnimpc.controllers import make_controller
from omnimpc.discretize import discretize
from omnimpc.export import EXPORTABLE, design_for, export_controller
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp, MPCTuning

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "tests" / "export_harness.c"
CC = shutil.which("cc") or shutil.which("gcc")
WARN = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wshadow",
        "-Wconversion", "-Wno-sign-conversion"]
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")


@pytest.fixture(scope="module")
def instances():
    inst = bench.make_instances()
    text = f"{len(inst)}\n" + "".join(
        " ".join(repr(float(v)) for v in [*inst.x[k], *inst.xbar[k].ravel()]) + "\n"
        for k in range(len(inst)))
    return inst, text


def _run_exported(tmp_path, d, name, text, single):
    out = tmp_path / ("f" if single else "d")
    export_controller(out, d, name)
    exe = out / "harness"
    flags = ["-DOMC_FLOAT", "-Wdouble-promotion"] if single else []
    subprocess.run([CC, *WARN, *flags, "-I", str(out), str(HARNESS), str(out / "omnimpc_robot.c"),
                    "-o", str(exe), "-lm"], check=True)
    res = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    a = np.array([[float(v) for v in line.split()] for line in res.stdout.splitlines()])
    return a[:, 0].astype(int), a[:, 1:]


CASES = [("MPC-COMP", "active_set"), ("MPC-COMP", "ipm"), ("MPC-COMP-REF", "ipm"),
         ("MPC-NOCOMP", "active_set")]


@pytest.mark.parametrize("name,solver", CASES)
def test_exported_steps_equal_mpccomp(tmp_path, instances, name, solver):
    inst, text = instances
    d = design_for(name, TABLE_I, {"solver": solver})
    ctrl = MPCComp(discretize(continuous_model(TABLE_I)),
                   MPCTuning(solver=solver, **{k: v for k, v in EXPORTABLE[name].items()
                                               if k != "compensation"}),
                   compensation=EXPORTABLE[name].get("compensation", True))
    steps = [ctrl.step(inst.x[k], inst.xbar[k]) for k in range(len(inst))]
    u_py = np.array([r.u for r in steps])
    status, u_d = _run_exported(tmp_path, d, name, text, single=False)
    np.testing.assert_array_equal(status, [r.status for r in steps])
    assert np.max(np.abs(u_d - u_py)) <= 1e-12
    status_f, u_f = _run_exported(tmp_path, d, name, text, single=True)
    assert np.all(status_f == 0)
    assert np.max(np.abs(u_f - u_py)) <= 1e-4
    if name == "MPC-COMP":  # against the independent extended-precision solutions
        u_ref = bench.reference_solutions(ctrl, inst)
        assert np.max(np.abs(u_d - u_ref)) <= 1e-9
        assert np.max(np.abs(u_f - u_ref)) <= 1e-4


def test_design_is_the_controllers(dmodel):
    # the exporter's table gives the data the named controllers run on
    for name in EXPORTABLE:
        ctrl = make_controller(name, TABLE_I)
        d = design_for(name, TABLE_I)
        assert (d.compensate, d.sign_mode, d.u_max) == (
            ctrl.data.compensate, ctrl.data.sign_mode, ctrl.data.u_max)
        for key, a in d.arrays().items():
            b = ctrl.data.arrays()[key]
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)


def test_cli_export_byte_identical_and_errors(tmp_path, capsys):
    args = ["export", "--controller", "MPC-COMP", "--solver", "active_set"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    for f in ("omnimpc_robot.h", "omnimpc_robot.c"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    src = (tmp_path / "a" / "omnimpc_robot.c").read_text()
    assert "int omnimpc_robot_step(const double x[3], const double xbar[], double u[3])" in src
    assert "malloc" not in src and "printf" not in src
    capsys.readouterr()
    for name in ("MPC-LMI", "PID"):
        assert main(["export", "--controller", name, "--out", str(tmp_path / "c")]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0] and "does not run in the C core" in err[0]
    assert main(["export", "--prefix", "9bad", "--out", str(tmp_path / "c")]) == 1
    assert "prefix = '9bad'" in capsys.readouterr().err
    assert not (tmp_path / "c").exists() or not any((tmp_path / "c").iterdir())


def test_two_exports_link_side_by_side(tmp_path):
    # prefixed names: two controllers (and the core) in one program
    for prefix, solver in (("ctl_a", "ipm"), ("ctl_b", "active_set")):
        export_controller(tmp_path, design_for("MPC-COMP", TABLE_I, {"solver": solver}),
                          "MPC-COMP", prefix)
    main_c = tmp_path / "main.c"
    main_c.write_text(
        '#include "ctl_a.h"\n#include "ctl_b.h"\n#include <math.h>\n'
        "int main(void) {\n"
        "    const double x[3] = {0.1, 0.0, 0.0};\n"
        "    const double xb[9] = {0.3, 0.3, 0, 0.3, 0.3, 0, 0.3, 0.3, 0};\n"
        "    double ua[3], ub[3];\n"
        "    if (ctl_a_setup() || ctl_b_setup()) return 1;\n"
        "    if (ctl_a_step(x, xb, ua) || ctl_b_step(x, xb, ub)) return 2;\n"
        "    return fabs(ua[0] - ub[0]) + fabs(ua[1] - ub[1]) + fabs(ua[2] - ub[2]) < 1e-12\n"
        "        ? 0 : 3;\n"
        "}\n")
    exe = tmp_path / "two"
    subprocess.run([CC, *WARN, "-I", str(tmp_path), str(main_c), str(tmp_path / "ctl_a.c"),
                    str(tmp_path / "ctl_b.c"), "-o", str(exe), "-lm"], check=True)
    assert subprocess.run([str(exe)]).returncode == 0


def test_members_added_later_are_written():
    # a member the friction work adds to omc_config / omc_data is data, not exporter code
    import dataclasses

    from omnimpc.export import render

    d = design_for("MPC-COMP", TABLE_I)
    d = dataclasses.replace(d, config_extra={"observer": 1, "d_max": 6.0,
                                             "sign_on": (0.1, 0.2, 0.3)},
                            data_extra={"S": np.eye(3), "L": None})
    _, src = render(d, "MPC-COMP")
    for text in ("c.observer = 1;", "c.d_max = OMC_R(6.0);", "c.sign_on[2] = OMC_R(0.3);",
                 ".S = omnimpc_robot_S,", ".L = NULL,",
                 "static const omc_real omnimpc_robot_S[9]"):
        assert text in src, text


@pytest.mark.parametrize("name", ["MPC-COMP-W", "MPC-COMP-OF"])
def test_friction_controllers_are_refused_not_exported_wrong(name, tmp_path, capsys):
    # the robust sign and the observer are not checked on the exported step yet
    from omnimpc.errors import ParameterError

    with pytest.raises(ParameterError, match="not exportable yet"):
        design_for(name, TABLE_I)
    assert main(["export", "--controller", name, "--out", str(tmp_path / "o")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not exportable yet" in err[0]
    assert not (tmp_path / "o").exists()


def test_the_design_carries_the_friction_members():
    # MPCComp and export share one design: MPC-COMP-OF's extras come from controller_data
    c = make_controller("MPC-COMP-OF", TABLE_I)
    assert c.data.config_extra["observer"] == 1
    assert set(c.data.data_extra) >= {"S", "Ad", "Bd", "L"}
    assert c.L.shape == (6, 3) and c.S is c.data.data_extra["S"]
