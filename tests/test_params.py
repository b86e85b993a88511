import math

import pytest

from omnimpc import TABLE_I, ParameterError, RobotParams, dump_params, load_params


def test_table_i_defaults():
    p = TABLE_I
    assert (p.M, p.I_n, p.b, p.r, p.l) == (1.5, 0.025, 0.1, 0.035, 19.0)
    assert (p.B_v, p.B_vn, p.B_w, p.C_v, p.C_vn, p.C_w) == (2, 1.5, 0.024, 1.2, 0.8, 0.0035)
    assert (p.L_a, p.R_a, p.K_v, p.K_t) == (0.00011, 1.66, 0.0059, 0.0059)
    assert p.delta == pytest.approx(math.radians(30))
    assert p.T_s == 0.05 and p.u_max == 6.0


@pytest.mark.parametrize(
    "field,value",
    [("M", -1.0), ("M", 0.0), ("r", 0.0), ("b", -0.1), ("I_n", math.nan), ("R_a", math.inf),
     ("l", 0.0), ("T_s", 0.0), ("K_t", -1e-3), ("B_v", -0.1), ("C_w", -1.0), ("L_a", -1.0)],
)
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ParameterError) as info:
        RobotParams(**{field: value})
    assert info.value.field == field
    assert field in str(info.value) and repr(value) in str(info.value)
    assert isinstance(info.value, ValueError)


def test_static_below_coulomb_rejected():
    with pytest.raises(ParameterError, match="Cs_v"):
        RobotParams(Cs_v=1.0)  # C_v = 1.2


def test_rank_deficient_geometry_rejected():
    with pytest.raises(ParameterError, match="delta"):
        RobotParams(delta=math.pi / 2)


def test_non_number_rejected():
    with pytest.raises(ParameterError, match="M"):
        RobotParams(M="heavy")


def test_toml_round_trip(tmp_path):
    p = TABLE_I.replace(M=2.25, C_v=0.9, Cs_v=1.1)
    f = tmp_path / "robot.toml"
    f.write_text(dump_params(p))
    assert load_params(f) == p
    assert "# [kg]" in f.read_text()


def test_toml_unknown_key(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text(dump_params(TABLE_I) + "mass = 3.0\n")
    with pytest.raises(ParameterError, match="mass.*unknown"):
        load_params(f)


def test_toml_missing_key(tmp_path):
    f = tmp_path / "robot.toml"
    lines = dump_params(TABLE_I).splitlines()
    text = "\n".join(line for line in lines if not line.startswith("I_n"))
    f.write_text(text)
    with pytest.raises(ParameterError, match="I_n.*missing"):
        load_params(f)


def test_toml_bad_value(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text(dump_params(TABLE_I).replace("M     = 1.5", "M     = -1.5"))
    with pytest.raises(ParameterError, match="M = -1.5"):
        load_params(f)


def test_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_params(tmp_path / "nope.toml")
