"""``omnimpc export``: a controller as one self-contained C99 header + source pair.

The source holds the C core (``core/include/omnimpc/{boxqp,mpc}.h`` and
``core/src/{boxqp,mpc}.c``, verbatim, their external names prefixed by
macros so that two exported controllers, or one and the core, link side by
side), the data of :func:`omnimpc.design.controller_data` as ``const``
arrays (flash on a microcontroller; the controller reads them in place,
``omc_config.data_in_place``), a static buffer of exactly
``omc_calculate_size`` bytes, and two functions::

    int PREFIX_setup(void);    /* omc_error: 0 ok */
    int PREFIX_step(const double x[3], const double xbar[], double u[3]);   /* omc_status */
    int PREFIX_step_again(const double x[3], const double xbar[], double u[3]);  /* same period */

Compile it as C99 with ``-DOMC_FLOAT`` for single precision (the same file;
constants are typed by ``OMC_R``).  The text depends only on the inputs: no
time stamps, no paths, numbers with 17 significant digits, so a re-export is
byte-identical.  README "Export" and docs/mpc.md describe the data.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _core
from .controllers import CONTROLLERS, MPC_VARIANTS, mpc_variant
from .design import ControllerData, controller_data
from .discretize import discretize
from .errors import ParameterError
from .model import continuous_model
from .params import RobotParams

__all__ = ["EXPORTABLE", "ExportedFiles", "design_for", "export_controller", "render",
           "core_sources"]

# Controllers of omnimpc.controllers that run in the C core: the MPC-COMP family,
# each with its own options (omnimpc.controllers.MPC_VARIANTS); the robust sign's
# memory and the observer's estimate live in the exported controller's buffer.
EXPORTABLE = tuple(MPC_VARIANTS)

# the define of core/src/boxqp.c that keeps one method only, by omq_method
_ONLY_METHOD = {_core.METHOD_IPM: "OMQ_ONLY_IPM", _core.METHOD_ACTIVE_SET: "OMQ_ONLY_ACTIVE_SET"}
_CORE_FILES = ("include/omnimpc/boxqp.h", "include/omnimpc/mpc.h", "src/boxqp.c", "src/mpc.c")
_PREFIX_RULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,40}\Z")


def core_sources() -> dict:
    """The C core's text by path: the repository's core/ (editable install) or the
    copy CMake installs next to the extension (``omnimpc/csrc``)."""
    here = Path(__file__).resolve().parent
    for root in (here.parents[1] / "core", Path(_core.__file__).resolve().parent / "csrc"):
        if all((root / f).is_file() for f in _CORE_FILES):
            return {f: (root / f).read_text(encoding="utf-8") for f in _CORE_FILES}
    raise ParameterError("core sources", str(here), "not found: reinstall omnimpc")


def design_for(name: str, params: RobotParams, tuning: dict | None = None,
               compensation: bool = True, sensor: dict | None = None) -> ControllerData:
    """The C data of controller ``name`` for ``params``: ``tuning`` holds MPCTuning
    fields (the command line's), the controller's own options win
    (:func:`omnimpc.controllers.mpc_variant`); ``sensor`` (encoder_cpr, noise_std) sets
    the robust sign's thresholds of MPC-COMP-W / -OF; ``compensation`` False exports
    the controller with u_f = 0."""
    if name not in CONTROLLERS:
        raise ParameterError("controller", name, f"must be one of {', '.join(CONTROLLERS)}")
    t, comp = mpc_variant(name, params, sensor, tuning)
    if t.ubar == "given":
        raise ParameterError("ubar", t.ubar, "the exported step takes no ubar: use zero or steady")
    return controller_data(discretize(continuous_model(params)), t, u_max=params.u_max,
                           compensation=comp and compensation, params=params)


def _num(v: float) -> str:
    v = float(v)
    if not np.isfinite(v):
        raise ParameterError("data", v, "must be finite")
    text = repr(v) if v != 0.0 else "0.0"
    if "e" not in text and "." not in text:
        text += ".0"
    # repr is the shortest round-trip text; OMC_R adds f for single precision
    return f"OMC_R({text})"


def _array(prefix: str, name: str, a) -> str:
    flat = np.ravel(np.asarray(a, dtype=float))
    rows = []
    line = "   "
    for v in flat:
        item = f" {_num(v)},"
        if len(line) + len(item) > 96:
            rows.append(line)
            line = "   "
        line += item
    rows.append(line)
    body = "\n".join(rows)
    return f"static const omc_real {prefix}_{name}[{flat.size}] = {{\n{body}\n}};\n"


def _public_names(headers: str) -> list:
    names = sorted(set(re.findall(r"\b(om[cq]_[a-z_]+)\s*\(", headers)))
    return names


def _strip_includes(text: str) -> str:
    return re.sub(r'^#include "omnimpc/[a-z_]+\.h"\n', "", text, flags=re.M)


def check_prefix(prefix: str) -> str:
    """``prefix`` if it makes C identifiers (and file names), else ParameterError."""
    if not isinstance(prefix, str) or not _PREFIX_RULE.match(prefix):
        raise ParameterError("prefix", prefix, "must be a C identifier of at most 41 characters")
    return prefix


def _qp_reals(n: int) -> int:
    """Reals omq_calculate_size(n) reserves after the solver struct (boxqp.c layout())."""
    nn = n * n
    return 4 * nn + ((1 << n) * nn if n <= 4 else 0) + 27 * n


def render(d: ControllerData, name: str, prefix: str = "omnimpc_robot",
           summary: str = "", wheel_to_body=None, T_s: float | None = None) -> tuple[str, str]:
    """(header, source) text for the controller data ``d``; ``wheel_to_body`` (3x3,
    x = W omega: eq. 3 inverted, :func:`omnimpc.model.body_twist`) adds
    ``PREFIX_body_twist`` for firmware that measures wheel speeds, ``T_s`` [s] the
    define ``PREFIX_T_S``.  The source carries one QP method, ``d.method``'s
    (``OMQ_ONLY_*`` of core/src/boxqp.c)."""
    P, U = check_prefix(prefix), prefix.upper()
    src = core_sources()
    headers = src["include/omnimpc/boxqp.h"] + src["include/omnimpc/mpc.h"]
    nb, nz, np_ = d.nb, d.nz, d.np_
    version = _core.VERSION
    head_comment = (f"/*\n * {P} - {name} for one robot, exported by `omnimpc export` "
                    f"(omnimpc {version}).\n"
                    + "".join(f" * {line}\n" for line in summary.splitlines())
                    + " * Generated file: re-export instead of editing it.\n */\n")
    guard = f"{U}_H"
    header = (
        head_comment
        + f"#ifndef {guard}\n#define {guard}\n\n"
        + "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
        + f"#define {U}_HP {d.hp}          /* prediction horizon H_p [samples] */\n"
        + f"#define {U}_HU {d.hu}          /* control horizon H_u [samples] */\n"
        + f"#define {U}_XBAR_LEN {3 * d.hp}   /* xbar: H_p rows of [v, v_n, w] */\n"
        + f"#define {U}_U_MAX {d.u_max!r}  /* [V] */\n"
        + (f"#define {U}_T_S {T_s!r}  /* sample time T_s [s]: step once per T_s */\n"
           if T_s is not None else "")
        + f"#define {U}_CONTROLLER \"{name}\"\n\n"
        + "/* Once, before the first step: 0 (OMC_OK) or an omc_error of\n"
        + " * omnimpc/mpc.h (1 dimension, 2 memory, 3 data, 4 solver).  The controller's\n"
        + " * state (plan, the robust sign's memory, the observer's estimate) lives in\n"
        + " * this file's static buffer from step to step; setup starts it afresh. */\n"
        + f"int {P}_setup(void);\n\n"
        + "/* One control step (Barreto S. et al. 2014, eqs. 16-23): x = [v, v_n, w]\n"
        + " * measured [m/s, m/s, rad/s], xbar = x(k+1..k+H_p) row by row; u [V] is\n"
        + " * always finite and within +-U_MAX.  Returns the omc_status: 0 solved,\n"
        + " * 1 max_iter (u from the last iterate), 2..4 fallback (the previous plan\n"
        + " * shifted, or 0 V).  No allocation, no I/O. */\n"
        + f"int {P}_step(const double x[3], const double xbar[], double u[3]);\n\n"
        + "/* The step of the same period again, with newer references (onboard mode: a\n"
        + " * REFERENCE after the tick's step): the sign's memory and the observer's\n"
        + " * estimate as they were before the last step, so the period counts once. */\n"
        + f"int {P}_step_again(const double x[3], const double xbar[], double u[3]);\n\n"
        + "/* Forget the stored plan, the sign's memory and the observer's estimate\n"
        + " * (after the robot was stopped). */\n"
        + f"void {P}_reset(void);\n\n"
        + ("/* Body twist x = [v, v_n, w] from the wheel speeds omega [rad/s] (eq. 3\n"
           " * inverted, the robot's r, b, delta). */\n"
           f"void {P}_body_twist(const double omega[3], double x[3]);\n\n"
           if wheel_to_body is not None else "")
        + "#ifdef __cplusplus\n}\n#endif\n\n"
        + f"#endif /* {guard} */\n"
    )
    renames = "".join(f"#define {n} {P}_{n}\n" for n in _public_names(headers))
    core = "".join(f"/* ---- core/{f} ---- */\n{_strip_includes(src[f])}\n" for f in _CORE_FILES)
    arrays = "".join(_array(P, k, v) for k, v in d.arrays().items() if v is not None)
    data_ptrs = "".join(f"\n            .{k} = {P}_{k}," if v is not None
                        else f"\n            .{k} = NULL," for k, v in d.arrays().items())
    cfg_lines = []
    for member, value in d.config().items():  # every omc_config member the design sets
        if member == "qp.tol":
            cfg_lines.append(f"    c.qp.tol = {U}_TOL;")
        elif isinstance(value, (tuple, list, np.ndarray)):
            cfg_lines += [f"    c.{member}[{i}] = {_num(v)};" for i, v in enumerate(value)]
        elif isinstance(value, (bool, int, np.integer)):
            cfg_lines.append(f"    c.{member} = {int(value)};")
        else:
            cfg_lines.append(f"    c.{member} = {_num(value)};")
    cfg_lines.append("    c.data_in_place = 1;")
    # the KKT tolerance of the interior point: single precision cannot reach 1e-10
    # (its rounding is ~1e-7); the polish still makes the answer exact to rounding
    tol_float = max(d.tol, 1e-5)
    # the work vectors and the state of the robust sign and the observer (s_prev, xhat,
    # dhat, d_last, and the first three before the last step; mpc.c keeps them with
    # data_in_place too)
    ctrl_reals = (np_ + 5 * nb) + (np_ + nb) + nz + 21
    source = (
        head_comment
        + f'#include "{P}.h"\n\n#include <float.h>\n#include <math.h>\n#include <stddef.h>\n'
        + "#include <string.h>\n\n"
        + "/* One QP method: the one this controller was exported with. */\n"
        + f"#define {_ONLY_METHOD[d.method]}\n\n"
        + "/* The core's external names, prefixed (this file links beside the core). */\n"
        + renames + "\n" + core
        + "/* ---- the controller's data (omnimpc.design.controller_data) ---- */\n"
        + f"#ifdef OMC_FLOAT\n#define {U}_TOL {_num(tol_float)}\n#else\n"
        + f"#define {U}_TOL {_num(d.tol)}\n#endif\n\n"
        + arrays + "\n"
        + "/* omc_calculate_size of this configuration (mpc.c, boxqp.c layout()) as a\n"
        + " * constant: the controller struct, its work vectors, the solver. */\n"
        + f"#define {U}_A8(x) (((x) + 7u) & ~(size_t)7u)\n"
        + f"#define {U}_MEM_BYTES ({U}_A8(sizeof(struct omc_controller)) + "
        + f"{U}_A8({ctrl_reals}u * sizeof(omc_real)) + \\\n"
        + f"    {U}_A8(sizeof(struct omq_solver)) + {_qp_reals(nb)}u * sizeof(omc_real) + "
        + f"6u * {U}_A8({nb}u * sizeof(int)))\n\n"
        + "static union {\n    double align;\n"
        + f"    unsigned char bytes[{U}_MEM_BYTES];\n}} {P}_mem;\n"
        + f"static omc_controller *{P}_ctrl;\n\n"
        + f"int {P}_setup(void)\n{{\n"
        + "    omc_config c;\n    omc_data d;\n    int err;\n"
        + f"    {P}_ctrl = NULL;\n    omc_default_config(&c);\n"
        + "\n".join(cfg_lines) + "\n"
        + f"    err = omc_assign(&c, {P}_mem.bytes, sizeof {P}_mem.bytes, &{P}_ctrl);\n"
        + "    if (err != OMC_OK) return err;\n"
        + "    {\n"
        + f"        static const omc_data data = {{{data_ptrs}\n        }};\n"
        + "        d = data;\n    }\n"
        + f"    err = omc_setup({P}_ctrl, &d);\n"
        + f"    if (err != OMC_OK) {P}_ctrl = NULL;\n    return err;\n}}\n\n"
        + "/* omc_step, or omc_step_again for the period of the last step */\n"
        + f"static int {P}_run(int again, const double x[3], const double xbar[], double u[3])"
        + "\n{\n"
        + "    omc_result r;\n    int i, status;\n"
        + f"    if (!{P}_ctrl || !x || !xbar) {{\n"
        + "        if (u) u[0] = u[1] = u[2] = 0.0;\n"
        + "        return OMC_STATUS_INVALID_INPUT;\n    }\n"
        + "#ifdef OMC_FLOAT\n    {\n"
        + f"        omc_real xr[3], xb[{3 * d.hp}];\n"
        + "        for (i = 0; i < 3; ++i) xr[i] = (omc_real)x[i];\n"
        + f"        for (i = 0; i < {3 * d.hp}; ++i) xb[i] = (omc_real)xbar[i];\n"
        + f"        status = again ? omc_step_again({P}_ctrl, xr, xb, NULL, &r)\n"
        + f"                       : omc_step({P}_ctrl, xr, xb, NULL, &r);\n"
        + "    }\n#else\n"
        + f"    status = again ? omc_step_again({P}_ctrl, x, xbar, NULL, &r)\n"
        + f"                   : omc_step({P}_ctrl, x, xbar, NULL, &r);\n"
        + "#endif\n"
        + "    for (i = 0; i < 3; ++i) u[i] = (double)r.u[i];\n"
        + "    return status;\n}\n\n"
        + f"int {P}_step(const double x[3], const double xbar[], double u[3])\n{{\n"
        + f"    return {P}_run(0, x, xbar, u);\n}}\n\n"
        + f"int {P}_step_again(const double x[3], const double xbar[], double u[3])\n{{\n"
        + f"    return {P}_run(1, x, xbar, u);\n}}\n\n"
        + f"void {P}_reset(void)\n{{\n    if ({P}_ctrl) omc_reset({P}_ctrl);\n}}\n"
        + (_body_twist(P, wheel_to_body) if wheel_to_body is not None else "")
    )
    return header, source


def _body_twist(P: str, W) -> str:
    return ("\n" + _array(P, "W2B", W)
            + f"\nvoid {P}_body_twist(const double omega[3], double x[3])\n{{\n"
            + "    int i;\n    omc_real w[3];\n"
            + "    for (i = 0; i < 3; ++i) w[i] = (omc_real)omega[i];\n"
            + "    for (i = 0; i < 3; ++i)\n"
            + f"        x[i] = (double)({P}_W2B[3 * i] * w[0] + {P}_W2B[3 * i + 1] * w[1] +\n"
            + f"                        {P}_W2B[3 * i + 2] * w[2]);\n}}\n")


def wheel_to_body(params: RobotParams) -> np.ndarray:
    """W with body_twist(params, omega) = W omega (omnimpc.model.body_twist)."""
    from .model import body_twist

    return np.column_stack([body_twist(params, e) for e in np.eye(3)])


@dataclass(frozen=True)
class ExportedFiles:
    header: Path
    source: Path
    header_bytes: int
    source_bytes: int


def export_controller(out_dir, d: ControllerData, name: str, prefix: str = "omnimpc_robot",
                      summary: str = "", write=None, params: RobotParams | None = None
                      ) -> ExportedFiles:
    """Write ``PREFIX.h`` and ``PREFIX.c`` into ``out_dir`` (atomically, via ``write``);
    with ``params`` also ``PREFIX_body_twist`` (the robot's wheel geometry)."""
    from .cli._common import write_text

    write = write or write_text
    header, source = render(d, name, prefix, summary,
                            wheel_to_body(params) if params is not None else None,
                            params.T_s if params is not None else None)
    out = Path(out_dir)
    h, c = out / f"{prefix}.h", out / f"{prefix}.c"
    write(h, header)
    write(c, source)
    for f in (h, c):  # sources, not secrets (the atomic writer's temporary file is 0600)
        f.chmod(0o644)
    return ExportedFiles(h, c, len(header.encode()), len(source.encode()))
