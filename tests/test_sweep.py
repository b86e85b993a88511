"""omnimpc sweep: config checks, the run list, rows against the Python loop, Dask, resuming."""

from __future__ import annotations

import math
import sys
import tomllib

import pytest

from omnimpc.cli import main
from omnimpc.errors import InputError
from omnimpc.experiments.fig5 import deadzone_metrics
from omnimpc.guidance import SineProfile, VelocityProfile
from omnimpc.loop import run_closed_loop
from omnimpc.params import TABLE_I
from omnimpc.plant import Plant
from omnimpc.sweep import plots as sweep_plots
from omnimpc.sweep.config import EXAMPLE, parse_config
from omnimpc.sweep.runner import build, controller_for, plant_config, plant_params, run_points

BASE = {"sweep": {"experiments": ["deadzone"], "controllers": ["MPC-COMP"]}}


def cfg(**sections):
    data = {"sweep": dict(BASE["sweep"])}
    for k, v in sections.items():
        if k == "sweep":
            data["sweep"].update(v)
        else:
            data[k] = v
    return parse_config(data)


@pytest.mark.parametrize(("sections", "message"), [
    ({"grid": {"noise_std": [-1.0]}}, r"grid\.noise_std = -1\.0: must be in \[0\.0, 10\.0\]"),
    ({"grid": {"cs_ratio": 2.0}}, r"grid\.cs_ratio = 2\.0: must be a non-empty list"),
    ({"grid": {"nois_std": [0.1]}}, r"nois_std = 0\.1: unknown axis"),
    ({"sweep": {"design": "latin"}}, r"sweep\.design = \"latin\": must be grid or random"),
    ({"sweep": {"controllers": ["MPC-X"]}}, r"sweep\.controllers = \"MPC-X\": must be one of"),
    ({"sweep": {"experiments": ["fig7"]}}, r"sweep\.experiments = \"fig7\": must be one of"),
    ({"sweep": {"seeds": 0}}, r"sweep\.seeds = 0: must be an integer in 1\.\.10000"),
    ({"sweep": {"design": "random"}}, r"sweep\.samples = null: random design"),
    ({"fixed": {"mismatch_M": 0.7}}, r"mismatch_M = 0\.7: must be in \[-0\.5, 0\.5\]"),
    ({"fixed": {"bound": "all"}}, r"bound = \"all\": must be one of first, horizon"),
    ({"grid": {"H_u": [4]}}, r"H_u = 4: must be <= H_p"),
    ({"sweep": {"design": "random", "samples": 3}, "random": {"Q": [10.0, 1.0]}},
     r"random\.Q = \[10\.0, 1\.0\]: needs low <= high"),
    ({"grid": {"Q": [1.0]}, "fixed": {"Q": 2.0}}, r"fixed\.Q = 2\.0: is also swept"),
    ({"grid": {"floor_friction": [0.5]}},
     r"grid\.floor_friction = \[0\.5\]: not an axis of plant = \"simulated\""),
    ({"grid": {"wheel_breakaway_V": [1.0]}},
     r"grid\.wheel_breakaway_V = \[1\.0\]: not an axis of plant = \"simulated\""),
    ({"fixed": {"friction_error_2": 1.5}}, r"friction_error_2 = 1\.5: must be in \[-0\.5, 1\.0\]"),
    ({"sweep": {"plant": "mujoco"}, "fixed": {"cs_ratio": 1.5}},
     r"fixed\.cs_ratio = 1\.5: not an axis of plant = \"mujoco\""),
])
def test_config_errors_name_key_value_rule(sections, message):
    with pytest.raises(InputError, match=message) as exc:
        cfg(**sections)
    assert "\n" not in str(exc.value)


def test_grid_points_and_random_design_are_deterministic():
    c = cfg(sweep={"seeds": 2, "controllers": ["MPC-COMP", "PID"]},
            grid={"noise_std": [0.0, 0.1], "cs_ratio": [1.0, 1.5, 2.0]})
    pts = c.points()
    assert len(pts) == 2 * 3 * 2 * 2
    assert len({p.run_id for p in pts}) == len(pts)
    assert [p.run_id for p in pts] == [p.run_id for p in c.points()]
    assert {p.seed for p in pts} == {0, 1}
    r = dict(sweep={"design": "random", "samples": 5, "seed": 4},
             random={"mismatch_M": [-0.5, 0.5], "H_p": [3, 6], "bound": ["first", "horizon"]})
    a, b = cfg(**r).points(), cfg(**r).points()
    assert [p.values for p in a] == [p.values for p in b]
    assert all(-0.5 <= p.values["mismatch_M"] <= 0.5 and 3 <= p.values["H_p"] <= 6
               for p in a)
    r["sweep"]["seed"] = 5
    assert [p.values for p in cfg(**r).points()] != [p.values for p in a]


def test_example_is_a_valid_config():
    c = parse_config(tomllib.loads(EXAMPLE))
    assert set(c.swept) == {"noise_std", "cs_ratio"}
    assert "MPC-LMI" in c.controllers and "PID" in c.controllers
    assert "MPC-COMP-W" in c.controllers and "MPC-COMP-OF" in c.controllers


def test_friction_study_config_is_valid():
    from pathlib import Path

    from omnimpc.sweep.config import load_config

    c = load_config(Path(__file__).parent.parent / "benchmarks" / "sweep_friction.toml")
    assert {"friction_error_1", "friction_error_2", "friction_error_3", "encoder_cpr",
            "noise_std", "input_delay"} <= set(c.swept)
    assert c.seeds == 3 and len(c.controllers) == 5


def test_mujoco_study_reaches_the_physics_robot(monkeypatch):
    """benchmarks/sweep_mujoco.toml is valid, and a point's break-away and floor friction and
    encoder reach omnimpc.mujoco_robot.MuJoCoConfig (the run itself is the Python loop,
    tested with that robot in test_mujoco_control.py)."""
    from pathlib import Path

    import omnimpc.mujoco_robot as mj
    from omnimpc.sweep import runner
    from omnimpc.sweep.config import load_config

    c = load_config(Path(__file__).parent.parent / "benchmarks" / "sweep_mujoco.toml")
    assert c.plant == "mujoco" and set(c.swept) == {"wheel_breakaway_V", "floor_friction"}
    seen = []

    class Stop(Exception):
        pass

    def plant(params, config):
        seen.append(config)
        raise Stop

    monkeypatch.setattr(mj, "MuJoCoPlant", plant)
    p = [q for q in c.points() if q.values["wheel_breakaway_V"] == 2.0
         and q.values["floor_friction"] == 0.5][0]
    with pytest.raises(Stop):
        runner.run_points([(0, p)], TABLE_I)
    assert seen[0].wheel_breakaway_V == (2.0, 2.0, 2.0) and seen[0].floor_friction == 0.5
    assert seen[0].encoder_cpr == 1216


def test_friction_error_scales_the_identified_compensation_per_wheel():
    """friction_error_i = e scales row i of u_f = F sgn (the voltage the compensation puts on
    wheel i) by 1 + e, and nothing else of the controller; the sensor axes set the robust
    sign's thresholds as omnimpc.controllers does for that encoder and noise."""
    from omnimpc.controllers import make_controller

    for name in ("MPC-COMP", "MPC-COMP-W", "MPC-COMP-OF"):
        fixed = {"friction_error_1": -0.5, "friction_error_3": 1.0, "encoder_cpr": 1216,
                 "noise_std": 0.02}
        ctrl = controller_for(cfg(sweep={"controllers": [name]}, fixed=fixed).points()[0],
                              TABLE_I)
        ref = make_controller(name, TABLE_I, encoder_cpr=1216, noise_std=0.02)
        assert ctrl.F.tolist() == [[0.5 * v for v in ref.F[0]], list(ref.F[1]),
                                   [2.0 * v for v in ref.F[2]]]
        assert (ctrl.Hr == ref.Hr).all() and (ctrl.Gr == ref.Gr).all()
        assert repr(ctrl.sign_on) == repr(ref.sign_on)
        assert ctrl.tuning.offset_free == ref.tuning.offset_free
        if ref.L is not None:
            assert (ctrl.L == ref.L).all()
    pid = controller_for(cfg(sweep={"controllers": ["PID"]},
                             fixed={"friction_error_1": 1.0}).points()[0], TABLE_I)
    assert not pid.tuning.friction_feedforward  # no friction model: the axis does nothing


@pytest.mark.parametrize("name", ["MPC-COMP-OF", "PID"])
def test_square_row_of_the_c_loop_matches_the_python_loop(name):
    """A square point of the study (coarse encoder, noise, delay, friction off per wheel)
    through run_points (the C loop) against the same run in omnimpc.loop."""
    from omnimpc.experiments.fig6 import square_metrics

    fixed = {"friction_error_1": -0.5, "friction_error_2": 1.0, "encoder_cpr": 1216,
             "noise_std": 0.02, "input_delay": 1}
    p = cfg(sweep={"controllers": [name], "experiments": ["square"]}, fixed=fixed).points()[0]
    (row,) = run_points([(0, p)], TABLE_I)
    assert row["engine"] == "c"
    ctrl, g, pp, pc, duration, pose0, stop, _, _ = build(p, TABLE_I)
    plant = Plant(pp, pc)
    plant.reset(pose=pose0)
    ctrl.reset()
    res = run_closed_loop(ctrl, g, plant, duration, stop_when_done=stop)
    assert bool(row["completed"]) == res.completed
    m = square_metrics(res)
    # the C plant agrees with omnimpc.plant to ~1e-14 per sample; goal arrivals are
    # whole periods, so equal (the row's times are per leg), and the peak error agrees
    # far inside 1e-6 m
    legs = [b - a for a, b in zip([0.0, *res.arrivals], res.arrivals, strict=False)]
    for i, t in enumerate(legs):
        assert row[f"time_to_goal_G{i + 1}_s"] == pytest.approx(t, abs=1e-9)
    assert row["peak_position_error_m"] == pytest.approx(m["peak_position_error_m"], abs=1e-6)


def test_defaults_are_the_demo_robot_and_controller():
    from omnimpc.controllers import make_controller
    from omnimpc.experiments.setup import ROBOT

    p = cfg().points()[0]
    assert plant_config(p) == ROBOT
    pp = plant_params(p, TABLE_I)
    for f in ("M", "I_n", "B_v", "C_v", "C_w"):
        assert getattr(pp, f) == getattr(TABLE_I, f)
    assert pp.Cs_v == pytest.approx(TABLE_I.Cs_v, rel=1e-15)
    a, b = controller_for(p, TABLE_I), make_controller("MPC-COMP", TABLE_I)
    # exact: the same design code on the same parameters in one process (same kernels)
    assert (a.Hr == b.Hr).all() and (a.Gr == b.Gr).all() and a.name == b.name


def test_mismatch_and_friction_ratio_reach_the_plant_only():
    c = cfg(fixed={"mismatch_M": -0.5, "mismatch_C": 0.5, "cs_ratio": 2.0})
    p = c.points()[0]
    pp = plant_params(p, TABLE_I)
    assert pp.M == pytest.approx(0.75) and pp.C_v == pytest.approx(1.8)
    assert pp.Cs_vn == pytest.approx(2.0 * 1.2)
    assert controller_for(p, TABLE_I).model.Ad.tolist() == \
        controller_for(cfg().points()[0], TABLE_I).model.Ad.tolist()


def test_row_of_the_c_loop_matches_the_python_loop():
    """A deadzone point through run_points (C) against the same run in omnimpc.loop."""
    c = cfg(sweep={"controllers": ["MPC-NOCOMP"]}, fixed={"noise_std": 0.02, "cs_ratio": 1.5})
    p = c.points()[0]
    (row,) = run_points([(0, p)], TABLE_I)
    assert row["engine"] == "c"
    ctrl, g, pp, pc, duration, pose0, stop, _, _ = build(p, TABLE_I)
    plant = Plant(pp, pc)
    plant.reset(pose=pose0)
    res = run_closed_loop(ctrl, VelocityProfile(SineProfile(0.3, 16.0), TABLE_I.T_s), plant,
                          duration, stop_when_done=False)
    vbar = [SineProfile(0.3, 16.0)(t)[0] for t in res["t_s"]]
    import numpy as np

    width, span = deadzone_metrics(res["v_true"], np.array(vbar))
    assert row["deadzone_width_mps"] == pytest.approx(width, abs=1e-12)
    assert row["deadzone_span_mps"] == pytest.approx(span, abs=1e-12)
    assert math.isnan(row["peak_position_error_m"])


def test_claim_cells():
    rows = []
    for seed, (comp, lmi) in enumerate([(0.01, 0.03), (0.02, 0.03)]):
        for c, w in (("MPC-COMP", comp), ("MPC-LMI", lmi)):
            rows.append({"experiment": "deadzone", "controller": c, "noise_std": 0.05,
                         "cs_ratio": 1.25, "seed": seed, "deadzone_width_mps": w})
    assert sweep_plots.claim_cells(rows) == {(0.05, 1.25): (True, 2)}
    rows[2]["deadzone_width_mps"] = 0.025  # 0.025 > 0.75 x 0.03 for seed 1
    assert sweep_plots.claim_cells(rows) == {(0.05, 1.25): (False, 2)}


@pytest.fixture(scope="module")
def small_config(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweepcfg")
    path = d / "c.toml"
    path.write_text(
        '[sweep]\nexperiments = ["fig4ab", "deadzone"]\n'
        'controllers = ["MPC-COMP", "MPC-NOCOMP", "MPC-LMI"]\nseeds = 2\n'
        '[grid]\nnoise_std = [0.0, 0.05]\ncs_ratio = [1.0, 1.5]\n')
    return path


def _read(path):
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def test_sweep_cli_runs_resumes_and_is_deterministic(small_config, tmp_path, capsys):
    out = tmp_path / "a"
    # MPC-LMI runs in the Python loop (an SDP per step): keep them few with --limit
    # (--limit takes whole cells, axis values and seed: 2 of 6 runs, every controller)
    assert main(["sweep", str(small_config), "--out", str(out), "--limit", "12",
                 "--workers", "2", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "12 computed" in err and "--limit 12: 2 of 8 cells (axis values and seed; 12 " in err
    rows = _read(out / "results.parquet")
    assert len(rows) == 12
    cells = {(r["noise_std"], r["cs_ratio"], r["seed"]) for r in rows}
    assert len(cells) == 2 and len({c[0] for c in cells}) == 2  # both noise levels
    assert "A subset: --limit 12" in (out / "summary.md").read_text()
    assert {r["engine"] for r in rows} == {"c", "python"}
    assert (out / "summary.md").exists() and (out / "summary.json").exists()
    assert (out / "plots" / "compensation_map.png").exists()
    assert "NaN" not in (out / "summary.json").read_text()
    # a rerun computes nothing
    assert main(["sweep", str(small_config), "--out", str(out), "--limit", "12",
                 "--workers", "1", "--quiet"]) == 0
    assert "0 computed, 12 already" in capsys.readouterr().err
    # the same config into another directory gives the same numbers (wall time aside)
    out2 = tmp_path / "b"
    assert main(["sweep", str(small_config), "--out", str(out2), "--limit", "12",
                 "--workers", "1", "--quiet"]) == 0
    capsys.readouterr()
    again = _read(out2 / "results.parquet")
    for a, b in zip(rows, again, strict=True):  # the same cells: the draw is seeded
        a, b = dict(a), dict(b)
        a.pop("wall_s"), b.pop("wall_s")
        assert repr(a) == repr(b)


def test_sweep_cli_errors(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nexperiments = ["deadzone"]\n[grid]\ncs_ratio = [0.5]\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cs_ratio = 0.5: must be in [1.0, 10.0]" in err
    assert main(["sweep", "--example"]) == 0
    assert "[sweep]" in capsys.readouterr().out
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if the extra were missing
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'omnimpc[sweep]'" in err


# ---- issue 25 item 5: subsets that span the design, like-for-like summaries, plots --
def test_limit_takes_whole_cells_spanning_the_grid():
    from collections import Counter

    from omnimpc.sweep.driver import limited

    c = cfg(sweep={"controllers": ["MPC-COMP", "MPC-NOCOMP"], "seeds": 2},
            grid={"noise_std": [0.0, 0.05, 0.1], "cs_ratio": [1.0, 1.5, 2.0]})
    points = c.points()  # 9 axis combinations x 2 seeds = 18 cells of 2 controllers
    picked, how = limited(points, 12, c.seed)
    assert len(picked) == 12 and all(points[i] is p for i, p in picked)
    cells = {}
    for _, p in picked:
        cells.setdefault((p.axes, p.seed), set()).add(p.controller)
    # 6 whole cells (both controllers in each) ...
    assert len(cells) == 6 and all(v == {"MPC-COMP", "MPC-NOCOMP"} for v in cells.values())
    # ... that take each noise level, each Cs/C twice and each seed three times (the first
    # 12 runs in grid order are noise 0 only)
    for name, n in (("noise_std", 2), ("cs_ratio", 2)):
        assert set(Counter(dict(a)[name] for a, _ in cells).values()) == {n}, name
    assert set(Counter(s for _, s in cells).values()) == {3}
    assert {dict(p.axes)["noise_std"] for p in points[:12]} == {0.0}
    assert "6 of 18 cells (axis values and seed; 12 runs" in how and "(seed 0)" in how
    assert limited(points, 12, c.seed) == (picked, how)  # seeded: the same again
    one, _ = limited(points, 1, c.seed)  # fewer runs than a cell has: one whole cell
    assert len(one) == 2


def _row(ctrl, noise, seed, width, **kw):
    from omnimpc.sweep.metrics import METRIC_COLUMNS

    base = {m: None for m in METRIC_COLUMNS}
    base.update({"experiment": "deadzone", "controller": ctrl, "noise_std": noise,
                 "cs_ratio": 1.25, "seed": seed, "completed": True, "stalled": False,
                 "spin": False, "deadzone_width_mps": width})
    base.update(kw)
    return base


def test_summary_compares_controllers_on_the_cells_all_ran_and_zero_is_zero():
    from omnimpc.sweep.driver import summarise

    rows = [_row("MPC-COMP", 0.0, 0, 0.01), _row("MPC-COMP", 0.1, 0, 0.05),
            _row("MPC-NOCOMP", 0.0, 0, 0.03),
            # round-off of an exact zero (2^-53 of a 0.75 m/s span)
            _row("MPC-COMP", 0.0, 1, 7.35e-17), _row("MPC-NOCOMP", 0.0, 1, 0.04)]
    summary, md = summarise(rows, ["noise_std"])
    # MPC-COMP's run at noise 0.1 has no MPC-NOCOMP beside it: left out of both
    assert summary["_compared"]["deadzone"] == {"cells": 2, "runs_left_out": 1}
    comp, nocomp = summary["deadzone"]["MPC-COMP"], summary["deadzone"]["MPC-NOCOMP"]
    assert comp["runs"] == nocomp["runs"] == 2
    assert comp["deadzone_width_mps_median"] == pytest.approx(0.5 * (0.0 + 0.01), abs=1e-15)
    assert nocomp["deadzone_width_mps_median"] == pytest.approx(0.035, abs=1e-15)
    assert "same 2 cells" in md and "1 runs outside them left out" in md
    one = summarise([_row("MPC-COMP", 0.0, 0, 7.35e-17)], ["noise_std"])
    assert one[0]["deadzone"]["MPC-COMP"]["deadzone_width_mps_median"] == 0.0
    assert "e-17" not in one[1] and "| MPC-COMP | 1 | 100% | 0% | 0% | 0 |" in one[1]


def test_random_designs_are_binned_and_box_plots_stay_narrow(tmp_path):
    import numpy as np
    from PIL import Image

    rng = np.random.default_rng(3)
    rows = [_row(c, float(rng.uniform(0, 0.1)), 0, float(rng.uniform(0.01, 0.05)),
                 cs_ratio=float(rng.uniform(1, 2)), max_abs_u_V=1.0, deadzone_span_mps=0.1)
            for c in ("MPC-COMP", "MPC-NOCOMP", "MPC-LMI") for _ in range(20)]
    labels, index_of = sweep_plots._categories([r["noise_std"] for r in rows])
    assert len(labels) == sweep_plots.BINS
    lo = min(r["noise_std"] for r in rows)
    hi = max(r["noise_std"] for r in rows)
    for r in rows:  # each value in the bin whose bounds hold it
        k = index_of(r["noise_std"])
        a = lo + k * (hi - lo) / sweep_plots.BINS
        assert a - 1e-12 <= r["noise_std"] <= a + (hi - lo) / sweep_plots.BINS + 1e-12
    few, _ = sweep_plots._categories([0.0, 0.05, 0.05, 0.1])  # a grid's values stay
    assert few == ["0", "0.05", "0.1"]
    (path,) = [p for p in sweep_plots.box_plots(rows, "noise_std", tmp_path)
               if p.name == "box_deadzone_deadzone_width_mps.png"]
    assert Image.open(path).size[0] <= sweep_plots.BOX_MAX_WIDTH * 120  # plots.save: 120 dpi
    assert sweep_plots.heat_maps(rows, ["noise_std", "cs_ratio"], tmp_path)
    assert sweep_plots.compensation_map(rows, tmp_path) is not None
