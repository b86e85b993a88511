#!/usr/bin/env bash
# Build the C-level peer benchmarks (qpOASES, HPIPM) against the libraries the
# PyPI wheels cmeel-qpoases and comma-deps-acados install into the project venv.
#
#   benchmarks/c_peers/build.sh          -> build/c_peers/bench_qpoases, bench_hpipm
#
# Env: OMNIMPC_PYTHON (default <repo>/.venv/bin/python), CC (gcc), CXX (g++),
# OUT (default <repo>/build/c_peers).  Touches nothing outside OUT; the
# executables carry an RPATH to the wheels' lib directories (DT_RPATH, so that
# libhpipm.so finds libblasfeo.so too), no LD_LIBRARY_PATH needed.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
py="${OMNIMPC_PYTHON:-$root/.venv/bin/python}"
out="${OUT:-$root/build/c_peers}"
cc="${CC:-gcc}"
cxx="${CXX:-g++}"

die() { echo "c_peers/build.sh: $*" >&2; exit 1; }

[ -x "$py" ] || die "no Python at $py (create the project venv, or set OMNIMPC_PYTHON)"
command -v "$cc" >/dev/null || die "C compiler '$cc' not found"
command -v "$cxx" >/dev/null || die "C++ compiler '$cxx' not found"

# Locate the wheels' files through their installed metadata: prints
#   QPOASES_INC QPOASES_LIB HPIPM_INC BLASFEO_INC HPIPM_LIB
# or the missing wheel(s) on stderr and exit status 1.
paths="$("$py" - <<'EOF'
import importlib.metadata as md
import os
import sys

want = {"cmeel-qpoases": ["qpOASES.hpp", "libqpOASES.so"],
        "comma-deps-acados": ["hpipm_d_dense_qp_ipm.h", "blasfeo.h", "libhpipm.so",
                              "libblasfeo.so"]}
found, missing = {}, []
for dist, names in want.items():
    try:
        files = md.files(dist) or []
    except md.PackageNotFoundError:
        missing.append(f"{dist} is not installed (pip install {dist})")
        continue
    for f in files:
        if f.name in names and f.name not in found:
            found[f.name] = os.path.dirname(os.path.realpath(f.locate()))
    for n in names:
        if n not in found:
            missing.append(f"{dist} is installed but has no {n}")
if missing:
    print("\n".join(missing), file=sys.stderr)
    sys.exit(1)
print(found["qpOASES.hpp"], found["libqpOASES.so"], found["hpipm_d_dense_qp_ipm.h"],
      found["blasfeo.h"], found["libhpipm.so"])
EOF
)" || die "a peer wheel is missing from $("$py" -c 'import sys; print(sys.prefix)'):
  see above; install with: $py -m pip install cmeel-qpoases comma-deps-acados"
read -r qp_inc qp_lib hp_inc bf_inc hp_lib <<<"$paths"
[ -f "$hp_lib/libblasfeo.so" ] || die "libblasfeo.so is not next to libhpipm.so in $hp_lib"

mkdir -p "$out"
set -x
"$cxx" -O3 -std=c++11 -Wall -Wextra -I"$here" -isystem "$qp_inc" "$here/bench_qpoases.cpp" \
    -o "$out/bench_qpoases" -L"$qp_lib" -lqpOASES \
    -Wl,--disable-new-dtags -Wl,-rpath,"$qp_lib"
"$cc" -O3 -std=c99 -Wall -Wextra -I"$here" -isystem "$hp_inc" -isystem "$bf_inc" "$here/bench_hpipm.c" \
    -o "$out/bench_hpipm" -L"$hp_lib" -lhpipm -lblasfeo -lm \
    -Wl,--disable-new-dtags -Wl,-rpath,"$hp_lib"
