import json
import subprocess
import sys

import numpy as np

from omnimpc import TABLE_I, load_params
from omnimpc.cli import main
from omnimpc.model import continuous_model


def test_params_prints_loadable_toml(tmp_path, capsys):
    assert main(["params"]) == 0
    f = tmp_path / "robot.toml"
    f.write_text(capsys.readouterr().out)
    assert load_params(f) == TABLE_I
    assert main(["params", "--params", str(f)]) == 0
    assert capsys.readouterr().out == f.read_text()


def test_model_json(capsys):
    assert main(["model", "--json", "--ts", "0.02"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"A", "B", "K", "Ad", "Bd", "Kd"} <= set(out)
    np.testing.assert_allclose(out["A"], continuous_model(TABLE_I).A)
    assert out["T_s"] == 0.02


def test_bad_params_file_exit_code(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("M = 1.0\n")
    assert main(["model", "--json", "--params", str(f)]) == 1  # bad input: exit status 1
    assert "missing" in capsys.readouterr().err


def test_console_script_and_extension():
    # the version against the header: tests/test_core_binding.py
    out = subprocess.run([sys.executable, "-m", "omnimpc.cli", "params"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.startswith("# omnimpc robot parameters")


def test_reproduce_fig2(tmp_path):
    assert main(["reproduce", "fig2", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())["fig2"]
    assert abs(metrics["steady_v_model_mps"] - 0.78) < 0.01
    assert abs(metrics["steady_v_robot_mps"] - metrics["steady_v_model_mps"]) < 0.01
    # plant dead zone set by static friction, model's by Coulomb friction (2 cos(d) k_u U = C)
    assert metrics["deadzone_model_V"] < metrics["deadzone_plant_V"]
    assert metrics["deadzone_plant_V"] <= metrics["breakaway_theory_V"]
    assert metrics["breakaway_theory_V"] < metrics["first_moving_plant_V"]
    for name in ("fig2a_open_loop.png", "fig2b_dead_zone.png", "fig2a_open_loop.csv",
                 "fig2b_dead_zone.csv", "report.md"):
        assert (tmp_path / name).stat().st_size > 0


def test_solve_jsonl(tmp_path, capsys, dmodel):
    from reference_qp import reference_u

    lines = [
        json.dumps({"x": [0.1, 0.0, 0.2], "ref": [[0.3, 0.3, 0.0]] * 3}),
        "{not json",
        json.dumps({"x": [0.1, 0.0], "ref": [[0.3, 0.3, 0.0]] * 3}),
        json.dumps({"x": [0.0, 0.0, 0.0], "ref": [[0.6, 0.6, 0.0]] * 3, "ubar": [[1, 1, 1]] * 3}),
        json.dumps({"x": [0.0, 0.0, 0.0], "reff": []}),
    ]
    f = tmp_path / "in.jsonl"
    f.write_text("\n".join(lines) + "\n")
    assert main(["solve", "--input", str(f)]) == 1
    cap = capsys.readouterr()
    out = [json.loads(line) for line in cap.out.splitlines()]
    assert len(out) == 5
    u_ref, _, _ = reference_u(dmodel, np.array([0.1, 0.0, 0.2]), [[0.3, 0.3, 0.0]] * 3)
    np.testing.assert_allclose(out[0]["u"], u_ref, atol=1e-6)
    assert out[0]["status"] == "solved" and out[3]["status"] == "solved"
    u_ref, _, _ = reference_u(dmodel, np.zeros(3), [[0.6, 0.6, 0.0]] * 3, ubar=np.ones((3, 3)))
    np.testing.assert_allclose(out[3]["u"], u_ref, atol=1e-6)
    assert out[1]["line"] == 2 and out[2]["line"] == 3 and out[4]["line"] == 5
    for n in (2, 3, 5):
        assert f"in.jsonl:{n}:" in cap.err
    assert "shape [2]" in cap.err and "unknown key" in cap.err


def test_solve_flags(tmp_path, capsys, dmodel):
    from reference_qp import reference_u

    f = tmp_path / "in.jsonl"
    f.write_text(json.dumps({"x": [0.0, 0.2, 0.0], "ref": [[2.0, 0.0, 3.0]] * 5}) + "\n")
    args = ["solve", "--input", str(f), "--hp", "5", "--hu", "2", "--q", "50", "--r", "0.1",
            "--umax", "4"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    u_ref, _, _ = reference_u(dmodel, np.array([0.0, 0.2, 0.0]), [[2.0, 0.0, 3.0]] * 5,
                              Q=50.0, R=0.1, H_p=5, H_u=2, u_max=4.0)
    np.testing.assert_allclose(out["u"], u_ref, atol=1e-6)
    assert max(abs(v) for v in out["u"]) <= 4.0 + 1e-12


def test_a_directory_of_another_run_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["reproduce", "fig2", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    capsys.readouterr()
    args = ["compare", "--controllers", "PID", "--experiment", "square", "--out", str(out)]
    assert main(args) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "holds the results of another run (reproduce, plant model)" \
        in err and "--force" in err
    assert (out / "report.md").read_text() == report  # untouched
    assert main(["reproduce", "fig2", "--out", str(out)]) == 0  # the same run again: fine
    assert main([*args, "--force"]) == 0
    assert "Fig. 2" in report and "Fig. 6 / Table II" in (out / "report.md").read_text()


def test_sweep_without_its_arguments_is_a_usage_error(capsys):
    assert main(["sweep"]) == 2  # the documented exit status of a usage error
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("omnimpc: error: sweep: ") and \
        "omnimpc: error: omnimpc" not in err
