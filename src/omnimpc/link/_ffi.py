"""cffi (ABI mode) over the link's shared library: the declarations of link.h, nothing else.

Why cffi in ABI mode (issue 11, item 6).  The link code is plain C99 with a
small, stable interface (omnimpc/link.h, omnimpc/sha256.h); the robot's
firmware compiles the same files.  With cffi:

* nothing is hand-written between Python and C: the declarations are read
  from the installed headers themselves (below), so the binding cannot drift
  from link.h, and no CPython C-API code is compiled at all (the former
  hand-written module omnimpc/_link.c was 776 lines and re-validated what
  codec.py validates; validation now happens once, in codec.py);
* the library is built by CMake from core/src/link.c and core/src/sha256.c
  with the core's warnings as errors (CMakeLists.txt), so the code the PC
  runs is exactly the code the firmware compiles, not a copy compiled with
  other flags;
* ABI mode needs no compiler at import time and no per-Python-version build:
  one shared library serves every interpreter.

Its cost is a call overhead of a few hundred ns, which at 20 Hz and a few
frames per period is far below anything measurable in the loop; the decoder
takes whole buffers (oml_decoder_feed) so a read costs one call per frame,
not one per byte.  Cython or nanobind would need a compiled module per
Python version and a second description of each function; a hand-written
C-API binding is kept only where the benchmark shows it pays (the MPC step,
omnimpc/_core.c).
"""

from __future__ import annotations

import re
from importlib import resources

from cffi import FFI

_HEADERS = ("sha256.h", "link.h")  # in dependency order
_LIBRARY = "libomnimpc_link.so"


def cdef_from_header(text: str) -> str:
    """The declarations of a C header in the subset cffi's cdef parses.

    Comments, include guards, ``#include`` and the ``extern "C"`` wrapper go;
    ``#define NAME <integer>`` stays (without its ``u``/``ull`` suffix), and
    array sizes given by such a name are replaced by its value.
    """
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    text = re.sub(r"#ifdef __cplusplus.*?#endif", " ", text, flags=re.S)
    consts: dict[str, str] = {}
    lines = []
    for line in text.splitlines():
        s = line.strip()
        if not s.startswith("#"):
            lines.append(line)
            continue
        m = re.fullmatch(r"#define\s+(\w+)\s+(0[xX][0-9A-Fa-f]+|\d+)[uUlL]*", s)
        if m:
            consts[m.group(1)] = m.group(2)
            lines.append(f"#define {m.group(1)} {m.group(2)}")
    out = "\n".join(lines)
    return re.sub(r"\[(\w+)\]", lambda m: f"[{consts.get(m.group(1), m.group(1))}]", out)


def _load():
    ffi = FFI()
    base = resources.files("omnimpc")
    ffi.cdef("\n".join(cdef_from_header(base.joinpath("_cdef", h).read_text(encoding="utf-8"))
                       for h in _HEADERS))
    with resources.as_file(base.joinpath(_LIBRARY)) as path:
        lib = ffi.dlopen(str(path))
    return ffi, lib


ffi, lib = _load()
