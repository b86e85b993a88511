"""The benchmark asserts correctness only (never a time)."""

import json
from pathlib import Path

import numpy as np
import pytest

import bench

ROOT = Path(__file__).resolve().parent.parent
C_BENCH = ROOT / "build" / "core" / "omnimpc_bench"


@pytest.fixture(scope="module")
def result():
    import bench_c_peers

    runners = [bench_c_peers.runner(rounds=1)]  # qpOASES and HPIPM from C (builds them)
    if C_BENCH.exists():
        runners.append(bench.c_bench_runner(C_BENCH, rounds=1))
    return bench.run_bench(n_random=150, rounds=1, c_bench=bench_c_peers.chain(*runners))


def test_every_solver_is_accurate(result):
    names = {r["solver"] for r in result["rows"]}
    assert {"omnimpc-python", "daqp", "proxsuite", "quadprog", "osqp", "piqp"} <= names
    for r in result["rows"]:
        assert r["max_err"] <= 1e-6, r
        assert r["median_us"] > 0 and r["p99_us"] >= r["median_us"]
    assert result["active_bound_instances"] > 0 and result["zero_sign_instances"] > 0


def test_c_rows_present(result):
    assert C_BENCH.exists(), "build the C benchmark first (make test-c or make bench)"
    rows = {r["solver"]: r for r in result["rows"] if r["from"] == "c"}
    assert {"omnimpc-c", "omnimpc-c (ipm)"} <= set(rows)
    assert any(n.startswith("qpoases") for n in rows) and any(n.startswith("hpipm") for n in rows)
    py = {r["solver"]: r for r in result["rows"] if r["from"] == "python"}
    # the C program and the binding run the same code on the same data (written with repr,
    # exact): the same iteration totals, exactly
    assert rows["omnimpc-c"]["iterations"] == py["omnimpc-python"]["iterations"]
    assert rows["omnimpc-c (ipm)"]["iterations"] == py["omnimpc-python (ipm)"]["iterations"]


def test_reference_is_the_qp_solution(result):
    # the reference against a KKT check of the 9-variable QP on a few instances
    from omnimpc.discretize import discretize
    from omnimpc.model import continuous_model
    from omnimpc.mpc import MPCComp
    from omnimpc.params import TABLE_I

    ctrl = MPCComp(discretize(continuous_model(TABLE_I)))
    inst = bench.make_instances(20)
    u_ref = bench.reference_solutions(ctrl, inst)
    checked = 0
    for k in range(0, len(inst), 7):
        g, lb, ub, u_f = bench.qp_data(ctrl, inst.x[k], inst.xbar[k])
        z = np.linalg.solve(ctrl.H, -g)
        if np.all(z[:3] >= lb[:3]) and np.all(z[:3] <= ub[:3]):
            # cond(H) = 432: the double solve is within 432 eps 6 V = 6e-13 (seen: 2e-14)
            np.testing.assert_allclose(u_ref[k], z[:3] + u_f, atol=1e-12)
            checked += 1
        else:  # a bound is active: the reference's u sits on +-6 V somewhere
            assert np.any(np.abs(np.abs(u_ref[k]) - 6.0) < 1e-9)
    assert checked > 10


def test_bench_cli_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main([ "--random", "20", "--rounds", "1", "--no-c", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert {"omnimpc-python"} <= {r["solver"] for r in rows}
    assert all(set(r) == {"solver", "median_us", "p99_us", "max_err"} for r in rows)
