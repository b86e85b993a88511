"""Fig. 5's claim examined: a small sweep of the dead zone over noise x friction x seeds.

The paper says MPC-COMP's dead zone is "considerably smaller" than MPC-LMI's.
On the noise-free simulated robot it is not (``omnimpc reproduce fig5``).  The
compensation u_f = F sgn(x) (eq. 16) acts through the sign of a *measured*
speed, and a robot at rest measures exactly 0 without noise, so sgn(0) = 0
gives it no compensation until it has already broken away.  This sweep runs
the fast C loop (:mod:`omnimpc.fastloop`) for MPC-COMP, MPC-COMP-REF,
MPC-COMP-W, MPC-COMP-OF and MPC-NOCOMP over wheel-speed noise :data:`NOISE` x
break-away/Coulomb ratio :data:`CS_RATIO` x :data:`SEEDS` noise seeds (the demo's
robot otherwise) and judges the claim - width <= :data:`omnimpc.sweep.plots.CLAIM_MARGIN` x
MPC-LMI's, for every seed - against MPC-LMI's width from the Fig. 5 run
(noise-free, Cs/C = 1.25: an SDP per step is too slow to sweep in
``make demo``; ``omnimpc sweep --example`` sweeps MPC-LMI and PID over the
same grid).
"""

from __future__ import annotations

from pathlib import Path

from ..params import RobotParams

__all__ = ["run", "NOISE", "CS_RATIO", "SEEDS", "CONTROLLERS"]

NOISE = (0.0, 0.01, 0.02, 0.05, 0.1)
CS_RATIO = (1.0, 1.25, 1.5, 2.0)
SEEDS = 3
CONTROLLERS = ("MPC-COMP", "MPC-COMP-REF", "MPC-COMP-W", "MPC-COMP-OF", "MPC-NOCOMP")
FIG5_CS = 1.25  # the plant of Fig. 5 (omnimpc.params.TABLE_I: Cs = 1.25 C)


def run(out: Path, params: RobotParams, lmi_width: float | None) -> tuple[dict, list[str]]:
    """The sweep, its map ``fig5_claim_map.png`` in ``out``, metrics and report lines."""
    from ..sweep.config import parse_config
    from ..sweep.plots import CLAIM_MARGIN, claim_cells, compensation_map
    from ..sweep.runner import run_points

    cfg = parse_config({"sweep": {"experiments": ["deadzone"], "controllers": list(CONTROLLERS),
                                  "seeds": SEEDS},
                        "grid": {"noise_std": list(NOISE), "cs_ratio": list(CS_RATIO)}})
    rows = run_points(list(enumerate(cfg.points())), params)
    width: dict = {}
    for r in rows:
        width.setdefault(r["controller"], {}).setdefault(
            (r["noise_std"], r["cs_ratio"]), []).append(r["deadzone_width_mps"])
    ref = {(n, FIG5_CS): lmi_width for n in NOISE} if lmi_width else None
    holds = {c: claim_cells(rows, c, ref_widths=ref) for c in CONTROLLERS} if ref else {}
    map_path = compensation_map(rows, out, "fig5_claim_map.png", ref_widths=ref,
                                ref_label="MPC-LMI's (Fig. 5 run)")
    metrics = {
        "runs": len(rows), "seeds": SEEDS, "noise_std": list(NOISE), "cs_ratio": list(CS_RATIO),
        "claim_margin": CLAIM_MARGIN, "lmi_width_mps": lmi_width,
        "deadzone_width_mps": {c: {f"noise={n:g},cs={cs:g}": v for (n, cs), v in d.items()}
                               for c, d in width.items()},
        "claim_holds_at_fig5_friction": {
            c: {f"noise={n:g}": bool(h[(n, FIG5_CS)][0]) for n in NOISE if (n, FIG5_CS) in h}
            for c, h in holds.items()},
    }

    def cell(c, n, cs):
        v = width[c][(n, cs)]
        lo, hi = min(v), max(v)
        return f"{lo:.3f}" if hi - lo < 5e-4 else f"{lo:.3f}-{hi:.3f}"

    lines = ["### Where the claim holds: a small sweep (reproduce fig5)", "",
             f"{len(rows)} dead-zone runs of the fast C loop (`omnimpc.fastloop`): "
             f"{', '.join(CONTROLLERS)} x wheel-speed noise std "
             f"{', '.join(f'{n:g}' for n in NOISE)} rad/s x Cs/C "
             f"{', '.join(f'{c:g}' for c in CS_RATIO)} x {SEEDS} noise seeds, "
             "the demo's robot otherwise (38 912-count encoders, armature).  Width = the "
             "largest abs(vbar) at which the robot is stuck; min-max over the seeds.", ""]
    for c in CONTROLLERS:
        lines += [f"{c}:", "", "| noise std [rad/s] | " + " | ".join(
            f"Cs/C = {cs:g}" for cs in CS_RATIO) + " |", "|---|" + "---|" * len(CS_RATIO)]
        for n in NOISE:
            lines.append(f"| {n:g} | " + " | ".join(cell(c, n, cs) for cs in CS_RATIO) + " |")
        lines.append("")
    if ref:
        per = []
        for n in NOISE:
            good = sum(w <= CLAIM_MARGIN * lmi_width for w in width["MPC-COMP"][(n, FIG5_CS)])
            per.append(f"{n:g} rad/s: {good} of {SEEDS} seeds")
        ok = [n for n in NOISE if holds["MPC-COMP"].get((n, FIG5_CS), (False, 0))[0]]
        metrics["claim_seeds_at_fig5_friction"] = per
        lines += [
            f"The paper's claim, MPC-COMP's width <= {CLAIM_MARGIN:.0%} of MPC-LMI's "
            f"({lmi_width:.4f} m/s in the Fig. 5 run, Cs/C = {FIG5_CS:g}), holds at "
            f"Cs/C = {FIG5_CS:g} for every seed at noise std "
            f"{', '.join(f'{n:g}' for n in ok) or 'none'} rad/s; per noise level: "
            f"{'; '.join(per)}.  Without noise it fails (MPC-COMP is then MPC-NOCOMP at rest).",
        ]
    lines += [
        "",
        "Why: with sgn(0) = 0 (the paper) a robot at rest is measured at exactly 0 (the "
        "encoder counts nothing), so MPC-COMP gets no compensation until it has broken away: "
        "it is MPC-NOCOMP at rest, and both stick at the same reference.  With noise the "
        "measured speed at rest is the noise, its sign is +-1, and u_f = F sgn(x) (eq. 16) "
        "pushes a good part of the time the way the reference asks, so the robot breaks away "
        "earlier.  Only the sign matters at rest: with the same seed every noise level gives "
        "the same signs, hence the same widths (the rows above from 0.01 to 0.05 rad/s are "
        "identical); the seeds differ by where the helpful signs fall.  MPC-NOCOMP takes no "
        "sign and does not change with noise; MPC-COMP-REF (the reference's sign at rest) "
        "needs no noise, nor do MPC-COMP-W and MPC-COMP-OF (the robust sign of docs/mpc.md "
        "sec. 11: at rest the sign of the reference's wheel speeds; a measured speed inside "
        "its thresholds, noise included, is rest); MPC-COMP-OF's disturbance estimate also "
        "takes up part of the break-away excess, which keeps its dead zone the narrowest at "
        "large Cs/C.  More static friction (larger Cs/C) widens every dead zone: the "
        "compensation cancels Coulomb friction C, not the break-away level Cs.  MPC-LMI "
        "takes no sign: its integral action raises the voltage until the robot breaks away, "
        "whatever the measured speed's sign.",
        "",
        f"Map: `{map_path.name if map_path else '-'}` (boxed cells: the claim holds against "
        "the Fig. 5 run's MPC-LMI).  The full map with MPC-LMI and PID swept at every cell: "
        "`omnimpc sweep --example > fig5.toml; omnimpc sweep fig5.toml --out sweep-fig5/`.",
        ""]
    return {"claim_sweep": metrics}, lines
