"""omnimpc export: the exported C equals MPCComp.step; float within 1e-4 V of exact.

The exported pair is compiled here with the host's C compiler, as double and
with -DOMC_FLOAT, and run on closed-loop sequences of more than 2 000 steps
(the square of Table II and a figure eight, on the simulated robot with
quantised, noisy wheel speeds): the measured x and the references xbar
MPCComp.step saw in the loop, fed in the same order to the exported step from
a fresh setup.  The robust sign's memory and the observer's estimate make a
step depend on every step before it, so single instances would not show that
the exported code keeps them.  MPC-COMP is also held, on the benchmark's
2 039 instances, against the extended-precision reference of the benchmark
(quadprog's active set re-solved in long double: independent of the core).
The cross builds, freestanding with -Werror and their undefined symbols:
``make export-check``.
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
from omnimpc.controllers import make_controller, mpc_variant
from omnimpc.discretize import discretize
from omnimpc.export import EXPORTABLE, design_for, export_controller
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp
from omnimpc.plant import PlantConfig
from omnimpc.sil import closed_loop_sequence as sil_sequence

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "tests" / "export_harness.c"
CC = shutil.which("cc") or shutil.which("gcc")
WARN = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wshadow",
        "-Wconversion", "-Wno-sign-conversion"]
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

# friction at the wheels only (what identify fit writes for the MuJoCo robot)
CW = (0.101, 0.08, 0.12)
WHEEL = TABLE_I.replace(C_v=0.0, C_vn=0.0, C_w=0.0, Cs_v=0.0, Cs_vn=0.0, Cs_w=0.0,
                        Cw1=CW[0], Cw2=CW[1], Cw3=CW[2], Csw1=CW[0], Csw2=CW[1], Csw3=CW[2])
PARAMS = {"table1": TABLE_I, "wheel": WHEEL}
# the robot's encoder and noise: the robust sign's thresholds and a loop in which the
# sign and the observer change state
SENSOR = {"encoder_cpr": 1216, "noise_std": 0.02}
# (5 ms integration without the armature: a realistic sequence at a sixth of the cost)
PLANT = PlantConfig(dt=0.005, encoder_cpr=SENSOR["encoder_cpr"],
                    noise_std=SENSOR["noise_std"], seed=3)


_SEQUENCES = {}


def closed_loop_sequence(name: str, params_key: str, solver: str):
    """The steps of ``name`` in the loop (omnimpc.sil.closed_loop_sequence), once each."""
    key = (name, params_key, solver)
    if key not in _SEQUENCES:
        params = PARAMS[params_key]
        # the controller of omnimpc.controllers with this solver
        t, comp = mpc_variant(name, params, SENSOR, {"solver": solver})
        ctrl = MPCComp(discretize(continuous_model(params)), t, u_max=params.u_max,
                       compensation=comp, name=name, params=params)
        _SEQUENCES[key] = sil_sequence(ctrl, params, PLANT)
    return _SEQUENCES[key]


def _text(x, xbar) -> str:
    return f"{len(x)}\n" + "".join(" ".join(repr(float(v)) for v in [*x[k], *xbar[k]]) + "\n"
                                    for k in range(len(x)))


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


CASES = [("MPC-COMP", "table1", "active_set"), ("MPC-COMP", "table1", "ipm"),
         ("MPC-COMP-REF", "table1", "ipm"), ("MPC-NOCOMP", "table1", "active_set"),
         ("MPC-COMP-W", "wheel", "active_set"), ("MPC-COMP-OF", "table1", "ipm"),
         ("MPC-COMP-OF", "wheel", "active_set")]


@pytest.mark.parametrize("name,params_key,solver", CASES)
def test_exported_steps_equal_mpccomp_in_the_loop(tmp_path, name, params_key, solver):
    rec = closed_loop_sequence(name, params_key, solver)
    assert len(rec.x) >= 2000
    u_py = np.array(rec.u)
    assert np.ptp(u_py) > 1.0  # the loop drove the robot
    d = design_for(name, PARAMS[params_key], {"solver": solver}, sensor=SENSOR)
    text = _text(rec.x, rec.xbar)
    status, u_d = _run_exported(tmp_path, d, name, text, single=False)
    np.testing.assert_array_equal(status, rec.status)
    # the same C arithmetic on the same inputs in the same order: equal to rounding of
    # the two compilations (no FMA contraction on x86-64 baseline), state and all
    assert np.max(np.abs(u_d - u_py)) <= 1e-12
    status_f, u_f = _run_exported(tmp_path, d, name, text, single=True)
    assert np.all(status_f <= 1)  # solved (or max_iter with the last iterate): no fallback
    # single precision: rounding 6e-8 relative on voltages of a few V, through the
    # observer and the solve (README "Float build"): within 1e-4 V of the double step
    assert np.max(np.abs(u_f - u_py)) <= 1e-4


def test_exported_mpc_comp_against_the_extended_precision_reference(tmp_path):
    inst = bench.make_instances()
    text = _text(inst.x, [xb.ravel() for xb in inst.xbar])
    d = design_for("MPC-COMP", TABLE_I, {"solver": "active_set"})
    ctrl = make_controller("MPC-COMP", TABLE_I)
    u_ref = bench.reference_solutions(ctrl, inst)
    for single, tol in ((False, 1e-9), (True, 1e-4)):
        _, u = _run_exported(tmp_path, d, "MPC-COMP", text, single=single)
        assert np.max(np.abs(u - u_ref)) <= tol


def test_setup_starts_the_state_afresh(tmp_path):
    # the observer's estimate and the sign's memory are the exported file's: setup (and
    # reset) clear them, so a second pass from setup repeats the first bit for bit
    rec = closed_loop_sequence("MPC-COMP-OF", "wheel", "active_set")
    n = 300
    text = _text(rec.x[:n], rec.xbar[:n])
    out = tmp_path / "twice"
    export_controller(out, design_for("MPC-COMP-OF", WHEEL, {"solver": "active_set"},
                                      sensor=SENSOR), "MPC-COMP-OF")
    main_c = out / "twice.c"
    main_c.write_text(HARNESS.read_text().replace("int main(void)", "static int run(void)")
                      + "int main(void) { return run() || (rewind(stdin), run()); }\n")
    exe = out / "twice"
    subprocess.run([CC, *WARN, "-I", str(out), str(main_c), str(out / "omnimpc_robot.c"),
                    "-o", str(exe), "-lm"], check=True)
    stdin = out / "in.txt"
    stdin.write_text(text)
    with stdin.open() as f:
        res = subprocess.run([str(exe)], stdin=f, capture_output=True, text=True, check=True)
    lines = res.stdout.splitlines()
    assert len(lines) == 2 * n and lines[:n] == lines[n:]
    first = np.array([[float(v) for v in ln.split()[1:]] for ln in lines[:n]])
    assert np.max(np.abs(first - np.array(rec.u[:n]))) <= 1e-12


def test_step_again_counts_the_period_once(tmp_path):
    # onboard mode steps at the tick with the last references, then again when this
    # period's REFERENCE arrives: that second step must leave the sign and the observer
    # as one step would.  Every period stepped first with other references and then
    # again with the loop's gives the loop's u, bit for bit.
    rec = closed_loop_sequence("MPC-COMP-OF", "wheel", "active_set")
    n = 600
    out = tmp_path / "again"
    export_controller(out, design_for("MPC-COMP-OF", WHEEL, {"solver": "active_set"},
                                      sensor=SENSOR), "MPC-COMP-OF")
    main_c = out / "again.c"
    main_c.write_text(HARNESS.read_text().replace(
        "status = omnimpc_robot_step(x, xbar, u);",
        "for (i = 0; i < OMNIMPC_ROBOT_XBAR_LEN; ++i) xb2[i] = 0.5 * xbar[i] + 0.1;\n"
        "        (void)omnimpc_robot_step(x, xb2, u);\n"
        "        status = omnimpc_robot_step_again(x, xbar, u);").replace(
        "double x[3], xbar[OMNIMPC_ROBOT_XBAR_LEN], u[3];",
        "double x[3], xbar[OMNIMPC_ROBOT_XBAR_LEN], xb2[OMNIMPC_ROBOT_XBAR_LEN], u[3];"))
    exe = out / "again"
    subprocess.run([CC, *WARN, "-I", str(out), str(main_c), str(out / "omnimpc_robot.c"),
                    "-o", str(exe), "-lm"], check=True)
    res = subprocess.run([str(exe)], input=_text(rec.x[:n], rec.xbar[:n]), capture_output=True,
                         text=True, check=True)
    u = np.array([[float(v) for v in ln.split()[1:]] for ln in res.stdout.splitlines()])
    assert u.shape == (n, 3)
    assert np.max(np.abs(u - np.array(rec.u[:n]))) <= 1e-12


def test_an_export_carries_one_solver(tmp_path):
    # the active-set export has no interior point in it, and the other way round
    # (the IPM keeps the active-set iterations of its polish)
    for solver, absent in (("active_set", "ipm_solve"), ("ipm", "as_solve")):
        out = tmp_path / solver
        export_controller(out, design_for("MPC-COMP-OF", WHEEL, {"solver": solver}),
                          "MPC-COMP-OF")
        obj = out / "c.o"
        # -O0: every static function keeps its symbol (none inlined)
        subprocess.run([CC, *WARN, "-O0", "-c", "-I", str(out), str(out / "omnimpc_robot.c"), "-o",
                        str(obj)], check=True)
        syms = subprocess.run(["nm", str(obj)], capture_output=True, text=True,
                              check=True).stdout.split()
        assert absent not in syms
        assert ("ipm_solve" if solver == "ipm" else "as_solve") in syms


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


def test_cli_exports_the_friction_controllers(tmp_path, capsys):
    # MPC-COMP-OF with the robot's encoder: the robust sign's thresholds and the observer
    # in the file, and the step its design's (the data are MPCComp's own)
    out = tmp_path / "of"
    assert main(["export", "--controller", "MPC-COMP-OF", "--solver", "active_set",
                 "--cpr", "38912", "--out", str(out)]) == 0
    src = (out / "omnimpc_robot.c").read_text()
    head = (out / "omnimpc_robot.h").read_text()
    d = design_for("MPC-COMP-OF", TABLE_I, {"solver": "active_set"},
                   sensor={"encoder_cpr": 38912})
    for text in ("c.observer = 1;", "#define OMQ_ONLY_ACTIVE_SET", ".L = omnimpc_robot_L,",
                 f"c.sign_on[0] = OMC_R({float(d.config_extra['sign_on'][0])!r});"):
        assert text in src, text
    assert '#define OMNIMPC_ROBOT_CONTROLLER "MPC-COMP-OF"' in head
    assert "#define OMNIMPC_ROBOT_T_S 0.05" in head
    assert "38912 counts/rev" in head


def test_the_design_carries_the_friction_members():
    # MPCComp and export share one design: MPC-COMP-OF's extras come from controller_data
    c = make_controller("MPC-COMP-OF", TABLE_I)
    assert c.data.config_extra["observer"] == 1
    assert set(c.data.data_extra) >= {"S", "Ad", "Bd", "L"}
    assert c.L.shape == (6, 3) and c.S is c.data.data_extra["S"]
