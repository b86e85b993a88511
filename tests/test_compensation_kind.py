"""A per-axis controller given per-wheel friction: converted and said, in every verb.

``identify fit`` on the MuJoCo robot writes the friction per wheel (C_v = C_vn =
C_w = 0, Cw1..3 set).  MPC-COMP compensates per body axis (eq. 16): with those
parameters it would compensate nothing under its own name.  The one check, in the
controller's design (omnimpc.design.controller_data, which MPCComp and export
share), compensates the per-axis equivalent and warns (CompensationWarning);
the verbs print the warning as one line.  The reference for the equivalent: the
stall voltage of each wheel, R_a Cw_i/(l K_t) (docs/model.md sec. 11), for a
motion along one body axis with the signs of that axis' wheels, sgn(G[j, :]).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from omnimpc import TABLE_I, dump_params
from omnimpc.cli import main
from omnimpc.controllers import make_controller
from omnimpc.errors import CompensationWarning
from omnimpc.params import wheel_matrix

CW = (0.101, 0.08, 0.12)  # N m at the wheels (about 1.5, 1.2, 1.8 V)
WHEEL = TABLE_I.replace(C_v=0.0, C_vn=0.0, C_w=0.0, Cs_v=0.0, Cs_vn=0.0, Cs_w=0.0,
                        Cw1=CW[0], Cw2=CW[1], Cw3=CW[2], Csw1=CW[0], Csw2=CW[1], Csw3=CW[2])


@pytest.mark.parametrize("name", ["MPC-COMP", "MPC-COMP-REF"])
def test_per_axis_controller_compensates_the_wheels_equivalent_and_says_so(name):
    with pytest.warns(CompensationWarning, match="friction at the wheels only"):
        ctrl = make_controller(name, WHEEL)
    stall = np.array(CW) * WHEEL.R_a / (WHEEL.l * WHEEL.K_t)  # V per wheel
    G = wheel_matrix(WHEEL.b, WHEEL.delta)
    for j in range(3):  # a motion along body axis j alone: u_f = stall * sgn(wheel speeds)
        want = stall * np.sign(G[j])
        # -B_d^-1 Kw_d = diag(stall) to the rounding of the solve (rtol 1e-9, as in
        # tests/test_wheel_friction.py)
        np.testing.assert_allclose(ctrl.F[:, j], want, rtol=1e-9, atol=1e-12)
    # and that is what the per-wheel controller applies for the same motion
    wheel = make_controller("MPC-COMP-W", WHEEL)
    x, xbar = np.array([0.3, 0.0, 0.0]), np.tile([0.3, 0.0, 0.0], (3, 1))
    np.testing.assert_allclose(ctrl.step(x, xbar).u_f, wheel.step(x, xbar).u_f,
                               rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name,params", [("MPC-COMP", TABLE_I), ("MPC-NOCOMP", WHEEL),
                                         ("MPC-COMP-W", WHEEL), ("MPC-COMP-OF", WHEEL)])
def test_no_warning_where_the_friction_is_the_kind_compensated(name, params):
    with warnings.catch_warnings():
        warnings.simplefilter("error", CompensationWarning)
        make_controller(name, params)


def test_export_and_compare_say_it_once(tmp_path, capsys):
    f = tmp_path / "robot.toml"
    f.write_text(dump_params(WHEEL))
    capsys.readouterr()
    assert main(["export", "--params", str(f), "--controller", "MPC-COMP", "--solver",
                 "active_set", "--out", str(tmp_path / "fw")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    warned = [ln for ln in err if ln.startswith("omnimpc: warning: ")]
    assert len(warned) == 1 and "MPC-COMP-W" in warned[0]
    # the exported F is not the zero of MPC-NOCOMP
    src = (tmp_path / "fw" / "omnimpc_robot.c").read_text()
    block = src[src.index("omnimpc_robot_F[9] = {"):].split("};")[0]
    assert "OMC_R(0.0), OMC_R(0.0), OMC_R(0.0), OMC_R(0.0)" not in block
    assert main(["compare", "--params", str(f), "--controllers", "MPC-COMP,MPC-COMP-REF",
                 "--experiment", "circle", "--out", str(tmp_path / "c")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len([ln for ln in err if ln.startswith("omnimpc: warning: ")]) == 1
