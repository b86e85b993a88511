"""The exported controller on Cortex-M: checks, flash/RAM, stack, instructions per step.

    python firmware/tools/footprint.py [--check] [--out build/footprint]

Exports MPC-COMP (Table I, the paper's tuning) with both solvers (omnimpc
export), then for the Cortex-M4F in single precision (-DOMC_FLOAT,
FPv4-SP) and the Cortex-M7 in double (FPv5-D16):

* check: the exported source compiled freestanding with the firmware's
  warnings as errors; ``arm-none-eabi-nm -u`` of the object lists only
  memcpy/memset/memmove and sqrt/fabs (and, on the M4F, libgcc's
  double<->float conversions of the double API, ``__aeabi_d2f``/``__aeabi_f2d``).
  ``--check`` stops here (``make export-check``, part of ``make test``).
* flash / RAM: text, data, bss of an image that calls setup and one step,
  less those of the same image without the controller (so the controller
  with what it takes from libc and libgcc).
* stack: GCC's -fstack-usage per function, through the call graph of the
  disassembly (firmware/tools/size_report.py's reading), from
  ``omnimpc_robot_step`` and ``omnimpc_robot_setup``.
* instructions per step: firmware/footprint/bench_main.c on QEMU (mps2-an386,
  mps2-an500) with -icount, over the benchmark's 2 039 instances
  (benchmarks/bench.py make_instances), median and max; the u it returns
  against MPCComp.step in double (max |u_target - u_double|).

The square of Table II (fig. 6, simulated robot) is also run in-process with
the exported controller compiled for the host as a shared library, in double
and in float (-DOMC_FLOAT), beside MPCComp: the float build's metrics.

Prints a table and writes OUT/footprint.json.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import struct
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import size_report  # noqa: E402

CC, NM, SIZE, OBJDUMP = ("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-size",
                         "arm-none-eabi-objdump")
WARN = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wshadow", "-Wconversion",
        "-Wno-sign-conversion"]
TARGETS = {
    # name: (board, CPU flags, extra defines, clock [Hz] for the conversion)
    "Cortex-M4F float": ("mps2-an386", ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                                        "-mfpu=fpv4-sp-d16"], ["-DOMC_FLOAT", "-Wdouble-promotion"],
                         168e6),
    "Cortex-M7 double": ("mps2-an500", ["-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard",
                                        "-mfpu=fpv5-d16"], [], 216e6),
}
ALLOWED = {"memcpy", "memset", "memmove", "sqrt", "fabs"}
ALLOWED_M4F = {"__aeabi_d2f", "__aeabi_f2d"}
OPT = ["-O2", "-ffunction-sections", "-fdata-sections"]
LD = ["-nostartfiles", "--specs=nano.specs", f"-T{ROOT}/firmware/boards/mps2/mps2.ld",
      "-Wl,--gc-sections"]
STARTUP = ROOT / "firmware/boards/mps2/startup.c"
BENCH = ROOT / "firmware/footprint/bench_main.c"


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], check=True, capture_output=True, text=True, **kw)


def export(out: Path, solver: str):
    from omnimpc import TABLE_I
    from omnimpc.export import design_for, export_controller

    d = design_for("MPC-COMP", TABLE_I, {"solver": solver})
    return export_controller(out, d, "MPC-COMP", summary=f"MPC-COMP, Table I, solver {solver}")


def check(src_dir: Path, obj_dir: Path, cpu, defs, m4f: bool) -> list:
    """Freestanding -Werror compile; the undefined symbols outside the allowed set."""
    obj_dir.mkdir(parents=True, exist_ok=True)
    obj = obj_dir / "freestanding.o"
    run([CC, *cpu, *WARN, *defs, *OPT, "-ffreestanding", "-c", src_dir / "omnimpc_robot.c",
         "-o", obj])
    undef = run([NM, "-u", obj]).stdout.split()
    undef = [s for s in undef if s != "U"]
    allowed = ALLOWED | (ALLOWED_M4F if m4f else set())
    return sorted(set(undef) - allowed), sorted(set(undef))


def sizes(elf: Path) -> dict:
    out = run([SIZE, "-A", elf]).stdout
    sec = {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out, re.M)}
    return {"text": sec.get(".text", 0) + sec.get(".ARM.exidx", 0), "data": sec.get(".data", 0),
            "bss": sec.get(".bss", 0)}


def stack_depth(elf: Path, su_dir: Path, roots) -> dict:
    su = {}
    for f in su_dir.glob("*.su"):
        for line in f.read_text().splitlines():
            loc, n, _ = line.split("\t")
            su[loc.rsplit(":", 1)[-1]] = int(n)
    dis = run([OBJDUMP, "-d", "--no-show-raw-insn", elf]).stdout
    frames, calls, cur = {}, {}, None
    for line in dis.splitlines():
        m = size_report.FUNC.match(line)
        if m:
            cur = m.group(2)
            frames[cur], calls[cur] = 0, set()
            continue
        if cur is None:
            continue
        if (p := size_report.PUSH.search(line)):
            frames[cur] += 4 * size_report.regs(p.group(2))
        elif (p := size_report.VPUSH.search(line)):
            frames[cur] += 8 * size_report.regs(p.group(1))
        elif (p := size_report.SUBSP.search(line)):
            frames[cur] += int(p.group(1))
        if (c := size_report.CALL.search(line)) and c.group(2) != cur:
            calls[cur].add(c.group(2))
        if size_report.INDIRECT.search(line):
            raise SystemExit(f"footprint: indirect call in {cur}: the stack bound needs none")
    frame = {f: su.get(f, frames[f]) for f in frames}

    def depth(f, seen=()):
        if f in seen:
            raise SystemExit(f"footprint: recursion through {f}")
        best, via = 0, []
        for c in calls.get(f, ()):
            if c in frames:
                d, p = depth(c, seen + (f,))
                if d > best:
                    best, via = d, p
        return frame.get(f, 0) + best, [f, *via]

    return {r: depth(r) for r in roots}


def build(target: str, src_dir: Path, out: Path, bench_c: Path | None):
    board, cpu, defs, _ = TARGETS[target]
    out.mkdir(parents=True, exist_ok=True)
    flags = [*cpu, *WARN, *defs, *OPT, "-fstack-usage", "-I", src_dir]
    ctrl_o = out / "omnimpc_robot.o"
    run([CC, *flags, "-c", src_dir / "omnimpc_robot.c", "-o", ctrl_o])
    elves = {}
    # the image with the controller (setup + one step), and the same without it
    empty = out / "empty_main.c"
    empty.write_text("int main(void);\nvoid SysTick_Handler(void);\nvoid UART0RX_Handler(void);\n"
                     "void SysTick_Handler(void) {}\nvoid UART0RX_Handler(void) {}\n"
                     "int main(void) { return 0; }\n")
    for name, srcs, extra in (("minimal", [BENCH, ctrl_o], ["-DFOOTPRINT_MINIMAL"]),
                              ("empty", [empty], [])):
        elf = out / f"{name}.elf"
        run([CC, *flags, *extra, STARTUP, *srcs, *LD, f"-Wl,-Map={out / name}.map", "-o", elf,
             "-lm"])
        elves[name] = elf
    if bench_c is not None:
        elf = out / "bench.elf"
        run([CC, *flags, STARTUP, BENCH, bench_c, ctrl_o, *LD, "-o", elf, "-lm"])
        elves["bench"] = elf
    return elves


def qemu_steps(board: str, elf: Path):
    res = subprocess.run(["qemu-system-arm", "-M", board, "-display", "none", "-monitor",
                          "none", "-serial", "stdio", "-semihosting-config",
                          "enable=on,target=native", "-icount", "shift=10", "-kernel", str(elf)],
                         capture_output=True, text=True, timeout=600, check=False)
    lines = res.stdout.splitlines()
    calib = next(ln for ln in lines if ln.startswith("calib")).split()
    empty, nops1, nops2 = int(calib[1]), int(calib[2]), int(calib[3])
    per_insn = (nops2 - nops1) / 1000.0
    setup = next(ln for ln in lines if ln.startswith("setup")).split()
    if setup[1] != "0":
        raise SystemExit(f"footprint: setup failed on {board}: {setup[1]}")
    status, insns, u = [], [], []
    for ln in lines:
        parts = ln.split()
        if len(parts) == 5 and ln[0].isdigit():
            status.append(int(parts[0]))
            insns.append((int(parts[1]) - empty) / per_insn)
            u.append([struct.unpack("<d", bytes.fromhex(h)[::-1])[0] for h in parts[2:]])
    return status, insns, u, per_insn


def instances_c(path: Path, inst) -> None:
    rows_x = ",\n".join("{" + ", ".join(repr(float(v)) for v in x) + "}" for x in inst.x)
    rows_b = ",\n".join("{" + ", ".join(repr(float(v)) for v in xb.ravel()) + "}"
                        for xb in inst.xbar)
    path.write_text(f"const long bench_n = {len(inst)};\n"
                    f"const double bench_x[][3] = {{\n{rows_x}\n}};\n"
                    f"const double bench_xbar[][{inst.xbar.shape[1] * 3}] = {{\n{rows_b}\n}};\n")


class HostExported:
    """An exported controller compiled for the host (ctypes), as an omnimpc Controller."""

    def __init__(self, src_dir: Path, out: Path, single: bool, name: str, H_p: int = 3):
        import ctypes

        import numpy as np

        lib = out / f"libctrl_{'f' if single else 'd'}.so"
        run(["cc", "-std=c99", "-O2", "-fPIC", "-shared", *(["-DOMC_FLOAT"] if single else []),
             "-I", src_dir, src_dir / "omnimpc_robot.c", "-o", lib, "-lm"])
        self._lib = ctypes.CDLL(str(lib))
        dp = ctypes.POINTER(ctypes.c_double)
        self._lib.omnimpc_robot_step.argtypes = [dp, dp, dp]
        self._np, self._dp = np, dp
        self.name, self.H_p, self.T_s = name, H_p, None
        self.reset()

    def reset(self) -> None:
        if self._lib.omnimpc_robot_setup() != 0:
            raise SystemExit("footprint: setup of the host build failed")

    def step(self, x, xbar):
        from omnimpc.contracts import ControlResult

        np = self._np
        xa = np.ascontiguousarray(x, dtype=float)
        xb = np.ascontiguousarray(xbar, dtype=float).ravel()
        u = np.zeros(3)
        st = self._lib.omnimpc_robot_step(xa.ctypes.data_as(self._dp),
                                          xb.ctypes.data_as(self._dp), u.ctypes.data_as(self._dp))
        return ControlResult(u=tuple(u), u_c=tuple(u), status=int(st), fallback=st > 1)


def float_square(out: Path) -> dict:
    """fig. 6's square with MPCComp, the exported double and the exported float build."""
    from omnimpc import TABLE_I
    from omnimpc.controllers import make_controller
    from omnimpc.experiments.fig6 import square_metrics
    from omnimpc.experiments.setup import robot
    from omnimpc.guidance import TABLE_II, GoalGuidance
    from omnimpc.loop import run_closed_loop

    ctrls = {"MPCComp (Python, double)": make_controller("MPC-COMP", TABLE_I),
             "exported, double": HostExported(out / "ipm" / "src", out, False, "MPC-COMP"),
             "exported, float": HostExported(out / "ipm" / "src", out, True, "MPC-COMP")}
    res = {}
    for key, c in ctrls.items():
        r = run_closed_loop(c, GoalGuidance(TABLE_II), robot(TABLE_I), 40.0)
        res[key] = square_metrics(r)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "build" / "footprint"))
    ap.add_argument("--check", action="store_true", help="only the freestanding and nm checks")
    args = ap.parse_args(argv)
    out = Path(args.out)
    solvers = ("active_set", "ipm")
    for s in solvers:
        export(out / s / "src", s)
    bad = 0
    for target, (_, cpu, defs, _) in TARGETS.items():
        for s in solvers:
            extra, undef = check(out / s / "src", out / s / target.split()[0], cpu, defs,
                                 "M4F" in target)
            print(f"{target}, {s}: freestanding -Werror ok; undefined: {' '.join(undef)}"
                  + (f"  NOT ALLOWED: {' '.join(extra)}" if extra else ""))
            bad += bool(extra)
    if args.check or bad:
        return 1 if bad else 0

    import numpy as np

    import bench
    from omnimpc import TABLE_I
    from omnimpc.discretize import discretize
    from omnimpc.model import continuous_model
    from omnimpc.mpc import MPCComp, MPCTuning

    inst = bench.make_instances()
    instances_c(out / "instances.c", inst)
    report = {}
    for target, (board, _, _, hz) in TARGETS.items():
        for s in solvers:
            key = f"{target}, {s}"
            elves = build(target, out / s / "src", out / s / target.split()[0],
                          out / "instances.c")
            a, b = sizes(elves["minimal"]), sizes(elves["empty"])
            fp = {k: a[k] - b[k] for k in a}
            st = stack_depth(elves["minimal"], out / s / target.split()[0],
                             ["omnimpc_robot_step", "omnimpc_robot_setup"])
            status, insns, u, per_insn = qemu_steps(board, elves["bench"])
            ctrl = MPCComp(discretize(continuous_model(TABLE_I)), MPCTuning(solver=s))
            u_py = np.array([ctrl.step(inst.x[k], inst.xbar[k]).u for k in range(len(inst))])
            err = float(np.max(np.abs(np.array(u) - u_py))) if len(u) == len(inst) else None
            med, mx = statistics.median(insns), max(insns)
            report[key] = {
                "board": board, "flash": fp["text"] + fp["data"], "ram": fp["data"] + fp["bss"],
                **fp, "stack_step": st["omnimpc_robot_step"][0],
                "stack_step_path": " > ".join(st["omnimpc_robot_step"][1]),
                "stack_setup": st["omnimpc_robot_setup"][0], "steps": len(insns),
                "status_nonzero": sum(1 for v in status if v != 0),
                "insn_median": med, "insn_max": mx, "ticks_per_insn": per_insn,
                "clock_hz": hz, "us_median_at_1_ipc": med / hz * 1e6,
                "us_max_at_1_ipc": mx / hz * 1e6, "max_err_vs_double": err}
    print()
    print("| target | solver | flash (text+data) | RAM (data+bss) | text / data / bss | "
          "stack step / setup | instructions median / max | at 1 instr/cycle, median / max | "
          "max abs(u - u_double) [V] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key, r in report.items():
        target, s = key.split(", ")
        print(f"| {target} ({r['board']}) | {s} | {r['flash']} | {r['ram']} | {r['text']} / "
              f"{r['data']} / {r['bss']} | {r['stack_step']} / {r['stack_setup']} | "
              f"{r['insn_median']:.0f} / {r['insn_max']:.0f} | {r['us_median_at_1_ipc']:.2f} / "
              f"{r['us_max_at_1_ipc']:.2f} µs at {r['clock_hz'] / 1e6:.0f} MHz | "
              f"{r['max_err_vs_double']:.2e} |")
    for key, r in report.items():
        print(f"{key}: stack path {r['stack_step_path']}; {r['steps']} steps, "
              f"{r['status_nonzero']} not solved; {r['ticks_per_insn']:.2f} SysTick ticks "
              f"per instruction")
    sq = float_square(out)
    print()
    print("| the square (Table II), in process | time to goal G1..G4 [s] | peak position error "
          "| max orientation error after transition | max abs(u) |")
    print("|---|---|---|---|---|")
    for key, m in sq.items():
        print(f"| {key} | {', '.join(f'{v:.2f}' for v in m['time_to_goal_s'])} | "
              f"{m['peak_position_error_m'] * 1000:.3f} mm | "
              f"{m['max_orientation_error_deg']:.2f}° | {m['max_abs_u_V']:.2f} V |")
    report["square"] = sq
    (out / "footprint.json").write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
