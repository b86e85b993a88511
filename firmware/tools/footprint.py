"""The exported controllers on Cortex-M: checks, flash/RAM, stack, instructions per step.

    python firmware/tools/footprint.py [--check] [--out build/footprint]

Exports every controller that runs in the C core (omnimpc.export.EXPORTABLE:
MPC-COMP, -REF, -W, -OF, NOCOMP; Table I, the paper's tuning) with each QP
method (an export carries the one it was made with), then for the Cortex-M4F
in single precision (-DOMC_FLOAT, FPv4-SP) and the Cortex-M7 in double
(FPv5-D16):

* check: the exported source compiled freestanding with the firmware's
  warnings as errors; ``arm-none-eabi-nm -u`` of the object lists only
  memcpy/memset/memmove and sqrt/fabs (and, on the M4F, libgcc's
  double<->float conversions of the double API, ``__aeabi_d2f``/``__aeabi_f2d``).
  ``--check`` stops here, for MPC-COMP and MPC-COMP-OF (``make export-check``,
  part of ``make test``).
* flash / RAM: text, data, bss of an image that calls setup and one step,
  less those of the same image without the controller (so the controller
  with what it takes from libc and libgcc); RAM also with the step's stack.
* stack: GCC's -fstack-usage per function, through the call graph of the
  disassembly (firmware/tools/size_report.py's reading), from
  ``omnimpc_robot_step`` and ``omnimpc_robot_setup``.
* instructions per step: firmware/footprint/bench_main.c on QEMU (mps2-an386,
  mps2-an500) with -icount over a closed-loop sequence of the controller
  (omnimpc.sil.closed_loop_sequence: the square of Table II and figure eights
  on the simulated robot, 1216-count encoders, 0.02 rad/s noise; the first
  SEQUENCE_STEPS steps), median and max; the u it returns against MPCComp.step
  in double in that loop (max |u_target - u_double|).

The square of Table II is also run in process with MPC-COMP-OF (active set)
exported and compiled for the host (omnimpc.sil), in double and in float,
beside MPCComp.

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


CONTROLLERS = ("MPC-COMP", "MPC-COMP-REF", "MPC-COMP-W", "MPC-COMP-OF", "MPC-NOCOMP")
CHECKED = ("MPC-COMP", "MPC-COMP-OF")  # --check: the paper's and the one with every option
SOLVERS = ("active_set", "ipm")
SENSOR = {"encoder_cpr": 1216, "noise_std": 0.02}
SEQUENCE_STEPS = 2000  # 2 000 x 12 doubles: 188 KiB of the bench image's 256 KiB flash
# targets of issue 22 for MPC-COMP-OF with the active set on the M4F (float)
BUDGET = {"flash": 16 * 1024, "ram_with_stack": 4 * 1024, "insn_median": 2500}


def export(out: Path, name: str, solver: str):
    from omnimpc import TABLE_I
    from omnimpc.export import design_for, export_controller

    d = design_for(name, TABLE_I, {"solver": solver}, sensor=SENSOR)
    return export_controller(out, d, name, summary=f"{name}, Table I, solver {solver}",
                             params=TABLE_I)


def sequence(name: str, solver: str):
    """The controller's own closed loop (in process, double): x, xbar, u per step."""
    from omnimpc import TABLE_I
    from omnimpc.controllers import mpc_variant
    from omnimpc.discretize import discretize
    from omnimpc.model import continuous_model
    from omnimpc.mpc import MPCComp
    from omnimpc.plant import PlantConfig
    from omnimpc.sil import closed_loop_sequence

    t, comp = mpc_variant(name, TABLE_I, SENSOR, {"solver": solver})
    ctrl = MPCComp(discretize(continuous_model(TABLE_I)), t, u_max=TABLE_I.u_max,
                   compensation=comp, name=name, params=TABLE_I)
    plant = PlantConfig(dt=0.005, encoder_cpr=SENSOR["encoder_cpr"],
                        noise_std=SENSOR["noise_std"], seed=3)
    return closed_loop_sequence(ctrl, TABLE_I, plant)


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


def instances_c(path: Path, xs, xbars) -> None:
    rows_x = ",\n".join("{" + ", ".join(repr(float(v)) for v in x) + "}" for x in xs)
    rows_b = ",\n".join("{" + ", ".join(repr(float(v)) for v in xb) + "}" for xb in xbars)
    path.write_text(f"const long bench_n = {len(xs)};\n"
                    f"const double bench_x[][3] = {{\n{rows_x}\n}};\n"
                    f"const double bench_xbar[][{len(xbars[0])}] = {{\n{rows_b}\n}};\n")


def float_square(out: Path) -> dict:
    """Table II's square with MPCComp and MPC-COMP-OF exported (active set), double and
    float, compiled for the host (omnimpc.sil): the float build's metrics."""
    from omnimpc import TABLE_I
    from omnimpc.controllers import make_controller
    from omnimpc.experiments.fig6 import square_metrics
    from omnimpc.experiments.setup import robot
    from omnimpc.guidance import TABLE_II, GoalGuidance
    from omnimpc.loop import run_closed_loop
    from omnimpc.sil import ExportedController

    src = out / "MPC-COMP-OF" / "active_set" / "src"
    ctrls = {"MPC-COMP-OF, MPCComp (Python, double)": make_controller("MPC-COMP-OF", TABLE_I,
                                                                       **SENSOR),
             "MPC-COMP-OF exported, double": ExportedController(src),
             "MPC-COMP-OF exported, float": ExportedController(src, single=True)}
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
    names = CHECKED if args.check else CONTROLLERS
    bad = 0
    for name in names:
        for s in SOLVERS:
            export(out / name / s / "src", name, s)
            for target, (_, cpu, defs, _) in TARGETS.items():
                extra, undef = check(out / name / s / "src", out / name / s / target.split()[0],
                                     cpu, defs, "M4F" in target)
                print(f"{name}, {target}, {s}: freestanding -Werror ok; undefined: "
                      f"{' '.join(undef)}" + (f"  NOT ALLOWED: {' '.join(extra)}" if extra else ""))
                bad += bool(extra)
    if args.check or bad:
        return 1 if bad else 0

    import numpy as np

    report = {}
    for name in CONTROLLERS:
        for s in SOLVERS:
            rec = sequence(name, s)
            n = min(SEQUENCE_STEPS, len(rec.x))
            inst_c = out / name / s / "sequence.c"
            instances_c(inst_c, rec.x[:n], rec.xbar[:n])
            u_py = np.array(rec.u[:n])
            for target, (board, _, _, hz) in TARGETS.items():
                key = f"{name}, {target}, {s}"
                tdir = out / name / s / target.split()[0]
                elves = build(target, out / name / s / "src", tdir, inst_c)
                a, b = sizes(elves["minimal"]), sizes(elves["empty"])
                fp = {k: a[k] - b[k] for k in a}
                st = stack_depth(elves["minimal"], tdir,
                                 ["omnimpc_robot_step", "omnimpc_robot_setup"])
                status, insns, u, per_insn = qemu_steps(board, elves["bench"])
                err = float(np.max(np.abs(np.array(u) - u_py))) if len(u) == n else None
                med, mx = statistics.median(insns), max(insns)
                ram = fp["data"] + fp["bss"]
                report[key] = {
                    "controller": name, "target": target, "solver": s,
                    "board": board, "flash": fp["text"] + fp["data"], "ram": ram,
                    "ram_with_stack": ram + st["omnimpc_robot_step"][0],
                    **fp, "stack_step": st["omnimpc_robot_step"][0],
                    "stack_step_path": " > ".join(st["omnimpc_robot_step"][1]),
                    "stack_setup": st["omnimpc_robot_setup"][0], "steps": len(insns),
                    "status_nonzero": sum(1 for v in status if v != 0),
                    "insn_median": med, "insn_max": mx, "ticks_per_insn": per_insn,
                    "clock_hz": hz, "us_median_at_1_ipc": med / hz * 1e6,
                    "us_max_at_1_ipc": mx / hz * 1e6, "max_err_vs_double": err}
                print(f"{key}: flash {report[key]['flash']} B, RAM {ram} B (+ stack "
                      f"{st['omnimpc_robot_step'][0]} B), median {med:.0f} instructions",
                      flush=True)
    print()
    print("| controller | target | solver | flash (text+data) | RAM (data+bss) / with the "
          "step's stack | stack step / setup | instructions median / max | at 1 instr/cycle, "
          "median / max | max abs(u - u_double) [V] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in report.values():
        print(f"| {r['controller']} | {r['target']} ({r['board']}) | {r['solver']} | "
              f"{r['flash']} | {r['ram']} / {r['ram_with_stack']} | {r['stack_step']} / "
              f"{r['stack_setup']} | {r['insn_median']:.0f} / {r['insn_max']:.0f} | "
              f"{r['us_median_at_1_ipc']:.2f} / {r['us_max_at_1_ipc']:.2f} µs at "
              f"{r['clock_hz'] / 1e6:.0f} MHz | {r['max_err_vs_double']:.2e} |")
    for key, r in report.items():
        print(f"{key}: stack path {r['stack_step_path']}; {r['steps']} steps, "
              f"{r['status_nonzero']} not solved; {r['ticks_per_insn']:.2f} SysTick ticks "
              f"per instruction")
    target = report["MPC-COMP-OF, Cortex-M4F float, active_set"]
    verdict = {k: target[k] <= v for k, v in BUDGET.items()}
    print(f"MPC-COMP-OF, active set, M4F float against the budget {BUDGET}: {verdict}")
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
    report["budget"] = {"limits": BUDGET, "met": verdict}
    (out / "footprint.json").write_text(json.dumps(report, indent=2) + "\n")
    return 0 if all(verdict.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
