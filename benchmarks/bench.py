"""`make bench`: the controller step against the peer QP solvers, one run, interleaved.

Instances: one fixed, seeded set of realistic controller steps - the (x, xbar)
met in closed-loop runs of the four Fig. 4 references and the square, plus
random states and references (6 V bound active in some, sgn(x) = 0 in some).

Every solver answers the same QP: the paper's (19) with u_f eliminated,
9 variables U = [u_c(k); u_c(k+1); u_c(k+2)], bounds on the first 3
(-u_max - u_f <= u_c(k) <= u_max - u_f), H fixed, g = Gp p per step.  Peers
are used the way an MPC loop uses them: set up once, then per step update
the vectors and solve, warm-started where the API offers it.  Their timed
region is one Python call of a method doing update + solve (the gradient g
and the bounds are computed outside the timer, which favours the peers);
omnimpc's timed region is its whole step (sgn, u_f, gradient, bounds,
solve, u), one C call.  All solvers run single-threaded in one process.

Accuracy: max |u - u_ref| over the set, u_ref from quadprog's active set
re-solved as an equality-constrained KKT system in extended precision.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from omnimpc.controllers import make_controller
from omnimpc.discretize import discretize
from omnimpc.experiments import fig4
from omnimpc.experiments.setup import robot
from omnimpc.guidance import GoalGuidance, VelocityProfile
from omnimpc.loop import run_closed_loop
from omnimpc.model import continuous_model
from omnimpc.mpc import MPCComp, MPCTuning
from omnimpc.params import TABLE_I

__all__ = ["Instances", "make_instances", "reference_solutions", "run_bench", "format_table"]


@dataclass
class Instances:
    """Controller-step inputs: x (N, 3) and xbar (N, H_p, 3), with their origin."""

    x: np.ndarray
    xbar: np.ndarray
    origin: list = field(default_factory=list)

    def __len__(self) -> int:
        return self.x.shape[0]


def _closed_loop_inputs(params) -> tuple[list, list, list]:
    xs, xbars, origin = [], [], []
    runs = [("fig4ab", VelocityProfile(fig4.step_profile(*fig4.REFERENCES[:2]), params.T_s), 6.0),
            ("fig4cd", VelocityProfile(fig4.step_profile(*fig4.REFERENCES[2:]), params.T_s), 6.0),
            ("square", GoalGuidance(), 40.0)]
    for tag, guidance, duration in runs:
        ctrl = make_controller("MPC-COMP", params)
        recorded = []
        step = ctrl.step

        def spy(x, xbar, _step=step, _rec=recorded):
            _rec.append((np.array(x, dtype=float), np.array(xbar, dtype=float)))
            return _step(x, xbar)

        ctrl.step = spy
        run_closed_loop(ctrl, guidance, robot(params), duration, stop_when_done=True)
        for x, xbar in recorded:
            xs.append(x)
            xbars.append(xbar)
            origin.append(tag)
    return xs, xbars, origin


def make_instances(n_random: int = 1500, seed: int = 5, params=TABLE_I) -> Instances:
    """The fixed benchmark set: closed-loop steps plus ``n_random`` random ones."""
    xs, xbars, origin = _closed_loop_inputs(params)
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        x = rng.normal(size=3) * [0.4, 0.4, 1.5]
        x[rng.random(3) < 0.3] = 0.0  # sgn(x) = 0 on some axes
        scale = rng.choice([0.3, 1.0, 3.0])  # 3.0: beyond what 6 V reaches
        xbar = np.tile(rng.normal(size=3) * [0.5, 0.5, 2.0] * scale, (3, 1))
        xbar += rng.normal(size=(3, 3)) * 0.05
        xs.append(x)
        xbars.append(xbar)
        origin.append("random")
    return Instances(np.array(xs), np.array(xbars), origin)


def qp_data(ctrl: MPCComp, x: np.ndarray, xbar: np.ndarray):
    """(g, lb, ub, u_f) of the 9-variable QP for one step (bounds on the first 3)."""
    s = np.sign(x)
    u_f = ctrl.F @ s
    p = np.concatenate([x, u_f, xbar.reshape(-1), np.zeros(3 * ctrl.H_u)])
    g = ctrl.Gp @ p
    lb = np.full(g.size, -np.inf)
    ub = np.full(g.size, np.inf)
    lb[:3], ub[:3] = -ctrl.u_max - u_f, ctrl.u_max - u_f
    return g, lb, ub, u_f


def reference_solutions(ctrl: MPCComp, inst: Instances) -> np.ndarray:
    """u_ref (N, 3): quadprog's active set, then the KKT system in extended precision."""
    import quadprog

    H = ctrl.H
    n = H.shape[0]
    C = np.hstack([np.eye(n)[:, :3], -np.eye(n)[:, :3]])
    out = np.empty((len(inst), 3))
    for k in range(len(inst)):
        g, lb, ub, u_f = qp_data(ctrl, inst.x[k], inst.xbar[k])
        z = quadprog.solve_qp(H, -g, C, np.concatenate([lb[:3], -ub[:3]]))[0]
        fixed = {}
        for i in range(3):
            if abs(z[i] - lb[i]) < 1e-7:
                fixed[i] = lb[i]
            elif abs(z[i] - ub[i]) < 1e-7:
                fixed[i] = ub[i]
        free = [i for i in range(n) if i not in fixed]
        Hl = H.astype(np.longdouble)
        rhs = -g.astype(np.longdouble)
        zf = np.zeros(n, dtype=np.longdouble)
        for i, v in fixed.items():
            zf[i] = v
            rhs -= Hl[:, i] * np.longdouble(v)
        A = Hl[np.ix_(free, free)]
        b = rhs[free]
        # Gaussian elimination in long double (numpy's solvers are double only)
        zf[free] = _solve_longdouble(A, b)
        out[k] = np.asarray(zf[:3] + u_f.astype(np.longdouble), dtype=float)
    return out


def _solve_longdouble(A, b):
    A, b = A.copy(), b.copy()
    m = b.size
    for c in range(m):
        piv = c + int(np.argmax(np.abs(A[c:, c])))
        A[[c, piv]], b[[c, piv]] = A[[piv, c]], b[[piv, c]]
        f = A[c + 1 :, c] / A[c, c]
        A[c + 1 :] -= f[:, None] * A[c]
        b[c + 1 :] -= f * b[c]
    x = np.zeros(m, dtype=np.longdouble)
    for c in range(m - 1, -1, -1):
        x[c] = (b[c] - A[c, c + 1 :] @ x[c + 1 :]) / A[c, c]
    return x


# ---- the solvers ------------------------------------------------------------

class _Peer:
    """A solver timed on the 9-variable QP: ``prepare(k)`` untimed, ``solve()`` timed."""

    name = "peer"
    settings = ""
    noisy = False

    def __init__(self, ctrl: MPCComp, inst: Instances):
        self.ctrl, self.inst = ctrl, inst
        self.data = [qp_data(ctrl, inst.x[k], inst.xbar[k]) for k in range(len(inst))]

    def u(self, z, k):
        return np.asarray(z[:3]) + self.data[k][3]

    def call(self, k):
        """(callable, args) timed for instance k: the peer's update + solve."""
        self.prepare(k)
        return self.solve, ()


class _OmnimpcPython(_Peer):
    def __init__(self, ctrl, inst, name, solver):
        self.name = name
        self.settings = f"method={solver}, tol=1e-10, whole step in one C call"
        self.c = MPCComp(ctrl.model, MPCTuning(solver=solver))
        self.inst = inst
        self.out = np.zeros(3)
        self.x = [np.ascontiguousarray(v) for v in inst.x]
        self.xbar = [np.ascontiguousarray(v) for v in inst.xbar]

    def call(self, k):
        # what a control loop calls: the bound C method itself
        return self.c.step_into, (self.out, self.x[k], self.xbar[k])

    def result(self, k):
        return self.out.copy()


class _DAQP(_Peer):
    name = "daqp"

    def __init__(self, ctrl, inst, reduced=False):
        import daqp

        super().__init__(ctrl, inst)
        self.reduced = reduced
        H = ctrl.Hr if reduced else ctrl.H
        n = H.shape[0]
        self.name = "daqp (3-var condensed)" if reduced else "daqp"
        self.settings = "daqp.Model, setup once, update(f, bounds), default tolerances"
        if reduced:
            self.data = [self._reduced(k) for k in range(len(inst))]
        self.m = daqp.Model()
        g, lb, ub = self.data[0][:3]
        self.m.setup(np.ascontiguousarray(H), g, np.zeros((0, n)), ub.copy(), lb.copy())

    def _reduced(self, k):
        x, xbar = self.inst.x[k], self.inst.xbar[k]
        u_f = self.ctrl.F @ np.sign(x)
        p = np.concatenate([x, u_f, xbar.reshape(-1), np.zeros(3 * self.ctrl.H_u)])
        return self.ctrl.Gr @ p, -self.ctrl.u_max - u_f, self.ctrl.u_max - u_f, u_f

    def prepare(self, k):
        self.k = k

    def solve(self):
        g, lb, ub, _ = self.data[self.k]
        self.m.update(f=g, bupper=ub, blower=lb)
        self.z = self.m.solve()[0]

    def result(self, k):
        return self.u(self.z, k)


class _Quadprog(_Peer):
    name = "quadprog"
    settings = "quadprog.solve_qp (Goldfarb-Idnani, no warm start in its API)"

    def __init__(self, ctrl, inst):
        super().__init__(ctrl, inst)
        n = ctrl.H.shape[0]
        self.C = np.hstack([np.eye(n)[:, :3], -np.eye(n)[:, :3]])
        self.b = [np.concatenate([d[1][:3], -d[2][:3]]) for d in self.data]
        self.mg = [-d[0] for d in self.data]

    def prepare(self, k):
        self.k = k

    def solve(self):
        import quadprog

        self.z = quadprog.solve_qp(self.ctrl.H, self.mg[self.k], self.C, self.b[self.k])[0]

    def result(self, k):
        return self.u(self.z, k)


class _OSQP(_Peer):
    name = "osqp"
    noisy = True  # osqp's C code prints "Polishing not needed" on some solves
    settings = "eps_abs = eps_rel = 1e-9, polishing on, warm start, setup once"

    def __init__(self, ctrl, inst):
        import osqp
        import scipy.sparse as sp

        super().__init__(ctrl, inst)
        n = ctrl.H.shape[0]
        A = sp.csc_matrix(np.eye(n)[:3])
        g, lb, ub, _ = self.data[0]
        self.s = osqp.OSQP()
        self.s.setup(sp.csc_matrix(np.triu(ctrl.H)), g, A, lb[:3], ub[:3], verbose=False,
                     eps_abs=1e-9, eps_rel=1e-9, polishing=True, warm_starting=True,
                     max_iter=20000)

    def prepare(self, k):
        self.k = k

    def solve(self):
        g, lb, ub, _ = self.data[self.k]
        self.s.update(q=g, l=lb[:3], u=ub[:3])
        self.z = self.s.solve(raise_error=False).x

    def result(self, k):
        return self.u(self.z, k)


class _ProxSuite(_Peer):
    name = "proxsuite"
    settings = "proxqp.dense, box constraints, eps_abs 1e-9, warm start from previous"

    def __init__(self, ctrl, inst):
        import proxsuite

        super().__init__(ctrl, inst)
        n = ctrl.H.shape[0]
        self.qp = proxsuite.proxqp.dense.QP(n, 0, 3)
        g, lb, ub, _ = self.data[0]
        self.qp.settings.eps_abs = 1e-9
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.initial_guess = (
            proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
        self.qp.init(ctrl.H, g, None, None, np.eye(n)[:3], lb[:3], ub[:3])
        self.qp.solve()  # proxsuite 0.8 segfaults if it warm-starts before any solve

    def prepare(self, k):
        self.k = k

    def solve(self):
        g, lb, ub, _ = self.data[self.k]
        self.qp.update(g=g, l=lb[:3], u=ub[:3])
        self.qp.solve()

    def result(self, k):
        return self.u(self.qp.results.x, k)


class _PIQP(_Peer):
    name = "piqp"
    settings = "piqp.DenseSolver, eps_abs/gap 1e-10, eps_rel 1e-12, setup once, update c/bounds"

    def __init__(self, ctrl, inst):
        import piqp

        super().__init__(ctrl, inst)
        g, lb, ub, _ = self.data[0]
        self.s = piqp.DenseSolver()
        self.s.settings.eps_abs = 1e-10
        self.s.settings.eps_rel = 1e-12
        self.s.settings.eps_duality_gap_abs = 1e-10
        self.s.settings.eps_duality_gap_rel = 1e-12
        self.s.settings.preconditioner_reuse_on_update = True
        self.s.setup(np.asfortranarray(ctrl.H), g, x_l=lb.copy(), x_u=ub.copy())

    def prepare(self, k):
        self.k = k

    def solve(self):
        g, lb, ub, _ = self.data[self.k]
        self.s.update(c=g, x_l=lb, x_u=ub)
        self.s.solve()

    def result(self, k):
        return self.u(self.s.result.x, k)


PEERS = {"daqp": _DAQP, "daqp (3-var condensed)": lambda c, i: _DAQP(c, i, reduced=True),
         "proxsuite": _ProxSuite, "quadprog": _Quadprog, "osqp": _OSQP, "piqp": _PIQP}


class _quiet:
    """Silence C-level stdout (file descriptor 1) while a noisy peer runs."""

    def __init__(self, on: bool):
        self.on = on

    def __enter__(self):
        if self.on:
            sys.stdout.flush()
            self.saved = os.dup(1)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.close(devnull)

    def __exit__(self, *exc):
        if self.on:
            os.dup2(self.saved, 1)
            os.close(self.saved)


def _timer_overhead() -> float:
    t = []
    for _ in range(2000):
        a = time.perf_counter_ns()
        b = time.perf_counter_ns()
        t.append(b - a)
    return float(np.median(t))


def run_bench(n_random: int = 1500, rounds: int = 5, seed: int = 5, peers=None,
              c_bench=None) -> dict:
    """Build the set, time every solver (interleaved rounds), return the table as a dict.

    ``c_bench`` is an optional callable(ctrl, inst, u_ref) -> list of rows
    from the C benchmark program.
    """
    params = TABLE_I
    d = discretize(continuous_model(params))
    ctrl = MPCComp(d)
    inst = make_instances(n_random, seed, params)
    u_ref = reference_solutions(ctrl, inst)
    solvers = [_OmnimpcPython(ctrl, inst, "omnimpc-python", "active_set"),
               _OmnimpcPython(ctrl, inst, "omnimpc-python (ipm)", "ipm")]
    for name in peers or PEERS:
        try:
            solvers.append(PEERS[name](ctrl, inst))
        except ImportError as exc:  # a peer that does not install here is reported, not hidden
            print(f"bench: skipping {name}: {exc}")
    overhead = _timer_overhead()
    times = {s.name: [] for s in solvers}
    err = {s.name: 0.0 for s in solvers}
    order = list(range(len(inst)))
    for r in range(rounds):
        seq = solvers if r % 2 == 0 else solvers[::-1]
        for s in seq:
            ts = times[s.name]
            with _quiet(s.noisy):
                for k in order:
                    fn, args = s.call(k)
                    a = time.perf_counter_ns()
                    fn(*args)
                    b = time.perf_counter_ns()
                    ts.append(b - a - overhead)
                    if r == 0:
                        e = float(np.max(np.abs(s.result(k) - u_ref[k])))
                        err[s.name] = max(err[s.name], e)
    rows = []
    for s in solvers:
        t = np.array(times[s.name]) * 1e-3
        rows.append({"solver": s.name, "median_us": float(np.median(t)),
                     "p99_us": float(np.percentile(t, 99)), "max_err": err[s.name],
                     "settings": s.settings, "from": "python"})
    for s in solvers:
        if isinstance(s, _OmnimpcPython):  # exact regression measure, untimed pass
            s.c.reset()
            row = next(r for r in rows if r["solver"] == s.name)
            row["iterations"] = int(sum(s.c.step(inst.x[k], inst.xbar[k]).iterations
                                        for k in range(len(inst))))
    if c_bench is not None:
        rows.extend(c_bench(ctrl, inst, u_ref))
    base = next(r["median_us"] for r in rows if r["solver"] == "omnimpc-python")
    for r in rows:
        r["ratio_to_omnimpc_python"] = r["median_us"] / base
    throughput = closed_loop_throughput(params)
    n_active = int(sum(np.any(np.abs(np.abs(u) - 6.0) < 1e-9) for u in u_ref))
    return {
        "instances": len(inst), "rounds": rounds, "active_bound_instances": n_active,
        "zero_sign_instances": int(np.sum(np.any(inst.x == 0.0, axis=1))),
        "timer_overhead_ns": overhead,
        "machine": f"{platform.machine()} {platform.processor() or ''} python "
                   f"{platform.python_version()}".strip(),
        "rows": rows,
        "closed_loop": throughput,
    }


def closed_loop_throughput(params=TABLE_I) -> dict:
    """Control steps per second for the square with the plant in the loop."""
    ctrl = make_controller("MPC-COMP", params)
    t0 = time.perf_counter()
    res = run_closed_loop(ctrl, GoalGuidance(), robot(params), 40.0)
    wall = time.perf_counter() - t0
    steps = len(res["t_s"])
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall,
            "real_time_factor": steps * params.T_s / wall,
            "plant": "omnimpc.plant (Python, 1 ms Heun steps, armature dynamics, encoders)"}


def format_table(result: dict) -> str:
    """The result as a Markdown table with settings."""
    lines = [f"{result['instances']} instances ({result['active_bound_instances']} with the 6 V "
             f"bound active, {result['zero_sign_instances']} with sgn(x) = 0 somewhere), "
             f"{result['rounds']} interleaved rounds; timer overhead "
             f"{result['timer_overhead_ns']:.0f} ns subtracted.", "",
             "| solver | from | median [us] | p99 [us] | max abs(u - u_ref) [V] | "
             "median / omnimpc-python | settings |", "|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        lines.append(f"| {r['solver']} | {r['from']} | {r['median_us']:.3f} | "
                     f"{r['p99_us']:.3f} | {r['max_err']:.1e} | "
                     f"{r['ratio_to_omnimpc_python']:.2f} | {r['settings']} |")
    c = result["closed_loop"]
    lines += ["", f"Closed loop (square, MPC-COMP, {c['plant']}): {c['steps']} control steps in "
              f"{c['wall_s']:.2f} s = {c['steps_per_s']:.0f} steps/s, real-time factor "
              f"{c['real_time_factor']:.0f}."]
    its = {r["solver"]: r["iterations"] for r in result["rows"] if "iterations" in r}
    if its:
        lines += ["", "Total solver iterations over the set (exact regression measure): "
                  + ", ".join(f"{k} {v}" for k, v in its.items()) + "."]
    return "\n".join(lines)


def to_json(result: dict) -> str:
    """The rows as the JSON list ``benchmarks/bench.py --json`` writes."""
    keep = ("solver", "median_us", "p99_us", "max_err")
    return json.dumps([{k: (None if isinstance(r[k], float) and not math.isfinite(r[k])
                            else r[k]) for k in keep} for r in result["rows"]], indent=2)


def write_c_data(path, ctrl: MPCComp, inst: Instances, u_ref: np.ndarray) -> None:
    """The text file core/bench/bench_step.c reads (same controller, same instances)."""
    t = ctrl.tuning
    nb = ctrl.Hr.shape[0]
    nz = 3 * ctrl.H_u
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(f"{t.H_p} {t.H_u} {int(nb == nz)} {int(ctrl.compensation)} "
                 f"{['zero', 'reference'].index(t.sign_at_rest)} "
                 f"{['zero', 'steady', 'given'].index(t.ubar)}\n")
        fh.write(" ".join(repr(float(v)) for v in [ctrl.u_max, *t.sign_threshold]) + "\n")
        mats = [ctrl.F, ctrl.Mss, ctrl.Hr, ctrl.Gr]
        if nb < nz:
            mats += [ctrl.Pz, ctrl.Pp]
        for a in mats:
            fh.write(" ".join(repr(float(v)) for v in np.ravel(a)) + "\n")
        fh.write(f"{len(inst)}\n")
        for k in range(len(inst)):
            row = [*inst.x[k], *inst.xbar[k].ravel(), *u_ref[k]]
            fh.write(" ".join(repr(float(v)) for v in row) + "\n")


def c_bench_runner(executable, rounds: int = 5):
    """A ``c_bench`` callable for :func:`run_bench` running ``executable``."""
    import subprocess
    import tempfile

    def run(ctrl, inst, u_ref):
        with tempfile.TemporaryDirectory() as tmp:
            data = os.path.join(tmp, "instances.txt")
            write_c_data(data, ctrl, inst, u_ref)
            out = subprocess.run([str(executable), data, str(rounds)], check=True,
                                 capture_output=True, text=True).stdout
        rows = []
        for line in out.splitlines():
            r = json.loads(line)
            rows.append({"solver": r["solver"], "median_us": r["median_ns"] * 1e-3,
                         "p99_us": r["p99_ns"] * 1e-3, "max_err": r["max_err"], "from": "c",
                         "settings": f"one omc_step per instance, mean over whole passes "
                                     f"{r['mean_pass_ns']:.1f} ns, {r['iterations']} iterations "
                                     f"in total",
                         "iterations": r["iterations"]})
        return rows

    return run


def main(argv=None) -> int:
    """``python benchmarks/bench.py [--json FILE] [--rounds N] [--c-bench PATH]``."""
    import argparse
    from pathlib import Path

    import bench_c_peers

    p = argparse.ArgumentParser(prog="benchmarks/bench.py", description=__doc__.splitlines()[0])
    p.add_argument("--json", metavar="FILE", help="write the rows as JSON ('-': stdout)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds (default 5)")
    p.add_argument("--random", type=int, default=1500, help="random instances beside the "
                   "closed-loop ones (default 1500)")
    p.add_argument("--c-bench", metavar="PATH", help="C benchmark program "
                   "(default build/core/omnimpc_bench)")
    p.add_argument("--no-c", action="store_true", help="leave out the C rows")
    args = p.parse_args(argv)
    exe = Path(args.c_bench) if args.c_bench else Path("build/core/omnimpc_bench")
    c_bench = None
    if not args.no_c:
        runners = []
        if exe.exists():
            runners.append(c_bench_runner(exe.resolve(), rounds=args.rounds))
        else:
            print(f"bench: no C benchmark at {exe} (build it: make bench); "
                  "omnimpc-c rows left out", file=sys.stderr)
        try:
            bench_c_peers.build()
            runners.append(bench_c_peers.runner(args.rounds))
        except RuntimeError as exc:  # reported, never silently dropped
            print(f"bench: C peers (qpOASES, HPIPM) left out: {exc}", file=sys.stderr)
        c_bench = bench_c_peers.chain(*runners) if runners else None
    result = run_bench(n_random=args.random, rounds=args.rounds, c_bench=c_bench)
    print(format_table(result))
    if args.json:
        text = to_json(result)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(text + "\n", encoding="utf-8")
            Path(args.json).with_suffix(".full.json").write_text(
                json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
