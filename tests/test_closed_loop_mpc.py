"""MPC-COMP on the simulated plant: the Fig. 4 references are reached and held."""

import numpy as np
import pytest

from omnimpc import TABLE_I
from omnimpc.mpc import MPCComp, Status
from omnimpc.plant import Plant, PlantConfig

FIG4 = [[0.3, 0.3, 0.0], [0.6, 0.6, 0.0], [0.5, 0.0, 1.0], [0.7, 0.0, 2.0]]


@pytest.mark.parametrize("ref", FIG4)
@pytest.mark.parametrize("solver", ["ipm", "active_set"])
def test_fig4_references_reached_and_held(dmodel, ref, solver):
    from omnimpc.mpc import MPCTuning

    ctrl = MPCComp(dmodel, MPCTuning(solver=solver))
    plant = Plant(TABLE_I, PlantConfig(encoder_cpr=512 * 4 * 19))
    xbar = np.tile(ref, (3, 1))
    x = np.zeros(3)
    xs = []
    for _ in range(60):  # 3 s
        r = ctrl.step(x, xbar)
        assert r.status == Status.SOLVED
        assert max(abs(v) for v in r.u) <= 6.0
        x = plant.step(r.u).x
        xs.append(x)
    xs = np.array(xs)
    # reached within 1 s and held: the last 2 s stay within 2 % (+ encoder resolution)
    err = np.abs(xs[20:] - ref)
    assert np.all(err <= 0.02 * np.abs(ref) + 0.01), err.max(axis=0)
