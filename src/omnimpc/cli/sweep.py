"""``omnimpc sweep``: robustness sweeps on Dask (omnimpc.sweep)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..params import load_params
from ._common import EXIT_OK, add_params, dumps, info, positive_int, write_text

__all__ = ["add_parsers"]


def _cmd_sweep(args) -> int:
    from ..errors import UsageError
    from ..sweep.config import EXAMPLE, load_config

    if args.example:
        sys.stdout.write(EXAMPLE)
        return EXIT_OK
    if not args.config or not args.out:
        raise UsageError("CONFIG.toml and --out DIR are both needed (or --example)")
    from ..sweep import driver, plots

    driver.need_extra()
    cfg = load_config(args.config)
    params = load_params(args.params)
    out = Path(args.out)
    res = driver.run_sweep(cfg, out, params, workers=args.workers, scheduler=args.scheduler,
                           limit=args.limit, progress=not args.quiet)
    rows = res["rows"]
    summary, md = driver.summarise(rows, cfg.swept, res["subset"])
    summary["_run"] = {"runs": len(rows), "computed": res["computed"],
                       "skipped": res["skipped"], "wall_s": res["wall_s"],
                       "workers": args.workers, "scheduler": args.scheduler,
                       "subset": res["subset"]}
    if res["subset"]:
        info(res["subset"])
    figs = out / "plots"
    written = []
    if len(cfg.swept) >= 2:
        written += plots.heat_maps(rows, cfg.swept[:2], figs)
    if cfg.swept:
        written += plots.box_plots(rows, cfg.swept[0], figs)
    cmap = plots.compensation_map(rows, figs) \
        if {"noise_std", "cs_ratio"} <= set(cfg.swept) else None
    if cmap:
        written.append(cmap)
    write_text(out / "summary.json", dumps(summary, indent=2) + "\n")
    write_text(out / "summary.md", md + "\n")
    info(f"{len(rows)} runs ({res['computed']} computed, {res['skipped']} already in {out}) "
         f"in {res['wall_s']:.1f} s; wrote {out}/results.parquet, summary.md, "
         f"{len(written)} plots")
    return EXIT_OK


def add_parsers(sub) -> None:
    p = sub.add_parser("sweep", help="robustness sweep over plant, tuning and controllers "
                                     "(Dask; results as Parquet)")
    p.add_argument("config", nargs="?", metavar="CONFIG.toml")
    p.add_argument("--out", metavar="DIR", help="results.parquet, summary, plots/")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="local Dask workers (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:8786) instead of a local one")
    p.add_argument("--limit", type=positive_int, default=None,
                   help="run about N runs: whole design points (every experiment, "
                        "controller and seed), a stratified shuffle seeded by sweep.seed "
                        "spanning the swept axes (stated in summary.md)")
    p.add_argument("--example", action="store_true",
                   help="print a ready config (where compensation pays off) and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_params(p, "the controller's (nominal) robot parameters (default: Table I)")
    p.set_defaults(func=_cmd_sweep)
