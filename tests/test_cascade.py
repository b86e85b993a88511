"""One period of the cascade, the contracts and the log schema."""

import math
import subprocess
import sys

import numpy as np
import pytest

from omnimpc import TABLE_I
from omnimpc.cascade import NAN3, Cascade
from omnimpc.contracts import Controller, ControlResult, Guidance, Plant, StepResult
from omnimpc.controllers import make_controller
from omnimpc.errors import ParameterError
from omnimpc.guidance import CirclePath, GoalGuidance, PathGuidance, VelocityProfile
from omnimpc.log import COLUMNS, RUN_SCHEMA, SUPERVISOR_SCHEMA, CsvLog, read_log
from omnimpc.loop import run_closed_loop
from omnimpc.plant import Plant as SimPlant


class Constant:
    """A controller that always answers ``u`` (to test what the cascade does with it)."""

    name, H_p = "constant", 2

    def __init__(self, u):
        self.u = u

    def reset(self):
        pass

    def step(self, x, xbar):
        return ControlResult(u=self.u, u_c=self.u)


def test_every_part_meets_its_contract():
    for name in ("MPC-COMP", "MPC-NOCOMP", "PID"):
        ctrl = make_controller(name, TABLE_I)
        assert isinstance(ctrl, Controller), name
        assert isinstance(ctrl.step(np.zeros(3), np.zeros((ctrl.H_p, 3))), StepResult)
    assert isinstance(Constant((0, 0, 0)), Controller)
    for g in (GoalGuidance(), PathGuidance(CirclePath()), VelocityProfile(lambda t: (0, 0, 0))):
        assert isinstance(g, Guidance)
    assert isinstance(SimPlant(), Plant)


def test_row_follows_the_schema_and_commands_are_safe():
    g = VelocityProfile(lambda t: (0.1, 0.0, 0.0))
    c = Cascade(Constant((7.5, -9.0, 1.0)), g, u_max=6.0)
    p = c.step(0.05, (1.0, 2.0, 0.5), (0.1, 0.2, 0.3))
    assert len(p.row) == len(COLUMNS)
    row = dict(zip(COLUMNS, p.row, strict=True))
    assert p.u == (6.0, -6.0, 1.0)  # clipped to +-u_max: what is logged is what is applied
    assert (row["u1"], row["u2"], row["u3"]) == p.u
    assert (row["x_m"], row["theta_rad"], row["vn"]) == (1.0, 0.5, 0.2)
    assert math.isnan(row["v_true"]) and row["vbar"] == pytest.approx(0.1)
    bad = Cascade(Constant((math.nan, 1.0, math.inf)), g, u_max=6.0)
    p = bad.step(0.0, (0, 0, 0), (0, 0, 0), NAN3)
    assert p.u == (0.0, 0.0, 0.0) and p.nonfinite and bad.nonfinite == 1
    shaped = Cascade(Constant((1.00049, 0.0, 0.0)), g, u_max=6.0,
                     shape=lambda u: [round(v, 3) for v in u])
    assert shaped.step(0.0, (0, 0, 0), (0, 0, 0)).u == (1.0, 0.0, 0.0)


def test_stop_rule_waits_the_settle_time():
    class Done:
        done = True

        def references(self, t, pose, H_p):
            return np.zeros((H_p, 3))

    c = Cascade(Constant((0, 0, 0)), Done(), u_max=6.0, settle_time=0.1)
    assert [c.finished(t) for t in (0.0, 0.05, 0.1)] == [False, False, True]
    assert not Cascade(Constant((0, 0, 0)), Done(), u_max=6, stop_when_done=False).finished(9)


def test_sample_time_has_one_owner():
    plant = SimPlant(TABLE_I)
    g = VelocityProfile(lambda t: (0.0, 0.0, 0.0), T_s=0.02)
    with pytest.raises(ParameterError, match="guidance T_s"):
        run_closed_loop(make_controller("MPC-COMP", TABLE_I), g, plant, 1.0)
    other = make_controller("MPC-COMP", TABLE_I.replace(T_s=0.02))
    with pytest.raises(ParameterError, match="controller T_s"):
        run_closed_loop(other, GoalGuidance(), plant, 1.0)


def test_schema_is_declared_once_with_units(tmp_path):
    for schema in (RUN_SCHEMA, SUPERVISOR_SCHEMA):
        names = [c.name for c in schema]
        assert len(set(names)) == len(names)
        assert all(c.doc for c in schema)
    units = {c.name: c.unit for c in RUN_SCHEMA}
    assert units["t_s"] == "s" and units["w"] == "rad/s" and units["u1"] == "V"
    with CsvLog(tmp_path / "a.csv") as log:
        log.write(tuple(range(len(COLUMNS))))
        with pytest.raises(ValueError, match="expected"):
            log.write((1, 2))
    back = read_log(tmp_path / "a.csv")
    assert list(back) == list(COLUMNS) and back["u3"][0] == COLUMNS.index("u3")


def test_plots_leave_the_matplotlib_backend_alone():
    code = ("import sys, matplotlib; matplotlib.use('svg'); import omnimpc.plots, "
            "omnimpc.experiments.fig5, omnimpc.identify.report; "
            "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend(); "
            "assert 'matplotlib.pyplot' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
