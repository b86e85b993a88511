"""The binding omnimpc._core against the C headers it wraps, read here as text.

The headers (core/include/omnimpc/*.h) are the one definition of the status
codes, limits, defaults and the version; these tests parse them independently
of the binding and check that what ``_core`` exports, and what the Python
layer (mpc.py, params.py, the package version) uses, is the same.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import omnimpc
from omnimpc import TABLE_I, ParameterError
from omnimpc import _core as core
from omnimpc.discretize import discretize
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp, MPCTuning, Status, StepResult
from omnimpc.plant import Plant, PlantConfig

ROOT = Path(__file__).resolve().parents[1]
INCLUDE = ROOT / "core" / "include" / "omnimpc"
# the headers of the solver and the controller step; link.h belongs to the link binding
HEADERS = ("omnimpc.h", "boxqp.h", "mpc.h")


def _strip_comments(text: str) -> str:
    return re.sub(r"/\*.*?\*/", " ", text, flags=re.S)


def header_defines() -> dict[str, object]:
    """``#define NAME value`` with a number or a string literal as value."""
    out: dict[str, object] = {}
    for name in HEADERS:
        text = _strip_comments((INCLUDE / name).read_text())
        # the double build (what the binding is): drop the OMC_FLOAT branch
        text = re.sub(r"#ifdef OMC_FLOAT\n.*?#else\n", "", text, flags=re.S)
        for m in re.finditer(r"^[ \t]*#define[ \t]+(\w+)[ \t]+(\S[^\n]*?)[ \t]*$", text, re.M):
            key, val = m.group(1), m.group(2)
            val = re.sub(r"^OMC_R\((.*)\)$", r"\1", val)  # a typed constant: its number
            if re.fullmatch(r"[A-Za-z_]\w*", val):  # an alias (OMC_FABS, OMC_REAL_MAX)
                continue
            if val.startswith('"'):
                out[key] = val.strip('"')
            elif re.fullmatch(r"[-+]?\d+", val):
                out[key] = int(val)
            else:
                out[key] = float(val)
    return out


def header_enums() -> dict[str, dict[str, int]]:
    """``typedef enum { A = 0, B = 1 } name;`` -> {name: {A: 0, B: 1}} (values explicit)."""
    out: dict[str, dict[str, int]] = {}
    for name in HEADERS:
        text = _strip_comments((INCLUDE / name).read_text())
        for m in re.finditer(r"typedef\s+enum\s*\{(.*?)\}\s*(\w+)\s*;", text, re.S):
            body, tname = m.group(1), m.group(2)
            entries = {}
            for item in body.split(","):
                if item.strip():
                    k, v = (s.strip() for s in item.split("="))
                    entries[k] = int(v)
            out[tname] = entries
    return out


def test_header_parser_finds_what_it_should():
    # a guard that the regular expressions above did not silently match nothing
    defines, enums = header_defines(), header_enums()
    assert {"OMQ_NMAX", "OMC_HP_MAX", "OMC_INPUT_LIMIT", "OMNIMPC_VERSION"} <= set(defines)
    assert {"omc_status", "omq_status", "omc_error", "omq_error"} <= set(enums)
    assert enums["omc_status"]["OMC_STATUS_INVALID_INPUT"] == 4


def test_constants_and_enums_equal_the_headers():
    assert core.CONSTANTS == header_defines()
    assert core.ENUMS == header_enums()


def test_status_is_built_from_the_header_codes():
    codes = header_enums()["omc_status"]
    want = {k.removeprefix("OMC_STATUS_"): v for k, v in codes.items()}
    assert core.STATUS == want
    assert issubclass(Status, int) and Status.__module__ == "omnimpc.contracts"
    assert {s.name: s.value for s in Status} == want
    for name, code in want.items():
        assert core.status_string(code) == name.lower()


def test_module_constants_and_python_defaults_come_from_the_headers():
    h = header_defines()
    assert (core.HP_MAX, core.HU_MAX, core.NMAX) == (h["OMC_HP_MAX"], h["OMC_HU_MAX"],
                                                      h["OMQ_NMAX"])
    assert core.INPUT_LIMIT == h["OMC_INPUT_LIMIT"]
    assert core.MAX_ITER_LIMIT == h["OMQ_MAX_ITER_LIMIT"]
    t = MPCTuning()
    assert (t.H_p, t.H_u) == (h["OMC_DEFAULT_HP"], h["OMC_DEFAULT_HU"])
    assert (t.max_iter, t.tol, t.tau, t.polish) == (
        h["OMQ_DEFAULT_MAX_ITER"], h["OMQ_DEFAULT_TOL"], h["OMQ_DEFAULT_TAU"],
        h["OMQ_DEFAULT_POLISH"])
    assert tuple(t.sign_threshold) == (h["OMC_DEFAULT_SIGN_THRESHOLD_V"],
                                       h["OMC_DEFAULT_SIGN_THRESHOLD_VN"],
                                       h["OMC_DEFAULT_SIGN_THRESHOLD_W"])
    assert TABLE_I.u_max == h["OMC_DEFAULT_U_MAX"]
    # the Python checks reject exactly what the C limits reject
    MPCTuning(H_u=h["OMC_HU_MAX"], H_p=h["OMC_HP_MAX"], max_iter=h["OMQ_MAX_ITER_LIMIT"])
    for bad in ({"H_u": h["OMC_HU_MAX"] + 1, "H_p": h["OMC_HP_MAX"]},
                {"H_p": h["OMC_HP_MAX"] + 1}, {"max_iter": h["OMQ_MAX_ITER_LIMIT"] + 1}):
        with pytest.raises(ParameterError, match=next(iter(bad))):
            MPCTuning(**bad)


def test_version_is_the_headers_everywhere():
    h = header_defines()
    version = h["OMNIMPC_VERSION"]
    assert version == f"{h['OMNIMPC_VERSION_MAJOR']}.{h['OMNIMPC_VERSION_MINOR']}." \
                      f"{h['OMNIMPC_VERSION_PATCH']}"
    assert core.version() == core.VERSION == core.__version__ == version
    assert omnimpc.__version__ == version
    assert importlib.metadata.version("omnimpc") == version
    # pyproject.toml takes its version from that header line, nowhere else
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    prov = project["tool"]["scikit-build"]["metadata"]["version"]
    m = re.search(prov["regex"], (ROOT / prov["input"]).read_text())
    assert m and m.group("value") == version


# ---- Controller.__init__ called again ---------------------------------------

def _args(ctrl: MPCComp, **change):
    """The keyword arguments MPCComp gives the C controller, with changes."""
    t = ctrl.tuning

    def arr(a):
        return None if a is None else np.ascontiguousarray(a)

    kw = dict(hp=t.H_p, hu=t.H_u, bound_all=False, compensate=True, sign_mode=0,
              ubar_mode=0, sign_threshold=np.asarray(t.sign_threshold), u_max=ctrl.u_max,
              method=core.METHOD_IPM, max_iter=t.max_iter, tol=t.tol, tau=t.tau,
              F=arr(ctrl.F), Mss=arr(ctrl.Mss), Hr=arr(ctrl.Hr), Gr=arr(ctrl.Gr),
              Pz=arr(ctrl.Pz), Pp=arr(ctrl.Pp), polish=t.polish)
    kw.update(change)
    return kw


def test_failed_reinit_keeps_the_old_controller(dmodel):
    ctrl = MPCComp(dmodel)
    x, xbar = np.array([0.1, 0.0, 0.2]), np.tile([0.3, 0.3, 0.0], (3, 1))
    before = ctrl.step(x, xbar).u
    ctrl.reset()
    not_pd = -np.ascontiguousarray(ctrl.Hr)
    for bad, message in (({"hu": 0}, "horizons"), ({"hp": core.HP_MAX + 1}, "horizons"),
                         ({"u_max": -1.0}, "config rejected"),
                         ({"Hr": not_pd}, "setup rejected"),
                         ({"Gr": np.zeros(5)}, "Gr"), ({"F": None}, "F"),
                         ({"max_iter": core.MAX_ITER_LIMIT + 1}, "setup rejected")):
        with pytest.raises(ValueError, match=message):
            ctrl._ctrl.__init__(**_args(ctrl, **bad))
        # the first controller is untouched: same answer, no crash
        ctrl.reset()
        assert ctrl.step(x, xbar).u == before


def test_reinit_with_a_good_config_replaces_the_controller(dmodel):
    small = MPCComp(dmodel, MPCTuning(H_p=1, H_u=1))
    ctrl = MPCComp(dmodel)
    x, xbar = np.array([0.1, 0.0, 0.2]), np.tile([0.3, 0.3, 0.0], (3, 1))
    ctrl._ctrl.__init__(**_args(small))
    assert ctrl._ctrl.step(x, xbar[:1]).u == small.step(x, xbar[:1]).u
    assert len(ctrl._ctrl.plan()) == 3


# ---- the step and its result ------------------------------------------------

def test_step_is_a_documented_method(dmodel):
    assert "step" in vars(MPCComp) and "step_into" in vars(MPCComp)
    for meth in (MPCComp.step, MPCComp.step_into):
        doc = inspect.getdoc(meth)
        assert "Parameters\n----------" in doc and "Returns\n-------" in doc
    assert list(inspect.signature(MPCComp.step).parameters) == ["self", "x", "xbar", "ubar"]
    ctrl = MPCComp(dmodel)
    assert "step" not in vars(ctrl)  # not assigned per instance


def test_step_result_fields(dmodel):
    ctrl = MPCComp(dmodel)
    r = ctrl.step(np.array([0.1, -0.1, 0.0]), np.tile([0.3, 0.3, 0.0], (3, 1)))
    assert type(r) is StepResult
    for name in ("u", "u_c", "u_f", "sgn"):
        v = getattr(r, name)
        assert type(v) is tuple and len(v) == 3 and all(type(e) is float for e in v)
    assert r.sgn == (1.0, -1.0, 0.0)
    assert type(r.status) is int and Status(r.status) is Status.SOLVED
    assert type(r.iterations) is int and r.iterations >= 1
    assert r.fallback is False
    assert math.isfinite(r.solve_time) and r.solve_time >= 0.0
    # exact: the C step's u is the same one IEEE addition u_c + u_f (the clip is inactive)
    np.testing.assert_array_equal(np.asarray(r.u), np.array(r.u_c) + np.array(r.u_f))
    d = r._asdict()
    assert list(d)[:7] == ["u", "u_c", "u_f", "status", "iterations", "fallback", "solve_time"]
    assert d["u"] == r.u and d["gap"] == r.gap
    assert repr(r).startswith("StepResult(u=(")
    with pytest.raises(AttributeError):
        r.status = 1
    with pytest.raises(TypeError):
        StepResult()


def test_step_into_writes_what_step_returns(dmodel):
    a, b = MPCComp(dmodel), MPCComp(dmodel)
    out = np.empty(3)
    rng = np.random.default_rng(11)
    for _ in range(50):
        x, xbar = rng.normal(size=3) * 0.3, rng.normal(size=(3, 3))
        status = a.step_into(out, x, xbar)
        r = b.step(x, xbar)
        assert status == r.status
        assert tuple(out) == r.u


# ---- the sample time --------------------------------------------------------

def test_sample_time_is_checked_against_the_robot():
    d = discretize(continuous_model(TABLE_I), 0.02)
    with pytest.raises(ParameterError, match=r"model\.T_s = 0\.02.*RobotParams\.T_s = 0\.05"):
        MPCComp(d, params=TABLE_I)
    MPCComp(discretize(continuous_model(TABLE_I)), params=TABLE_I)
    with pytest.raises(ParameterError, match=r"dt = 0\.06.*RobotParams\.T_s = 0\.05"):
        Plant(TABLE_I, PlantConfig(dt=0.06))
    Plant(TABLE_I.replace(T_s=0.1), PlantConfig(dt=0.06))


def test_type_stub_names_what_the_module_exports():
    import ast

    tree = ast.parse((ROOT / "src" / "omnimpc" / "_core.pyi").read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, ast.AnnAssign):
            names.add(node.target.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
    exported = {n for n in dir(core) if not n.startswith("_")} | {"__version__"}
    assert names == exported
    stub_fields = {f.name for c in tree.body if isinstance(c, ast.ClassDef)
                   and c.name == "StepResult" for f in c.body if isinstance(f, ast.FunctionDef)}
    assert stub_fields == {n for n in dir(core.StepResult) if not n.startswith("__")}
