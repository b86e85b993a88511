"""Robustness sweeps: a declared grid or random design over plant, tuning and controllers.

:mod:`.config` (TOML files, their checks, the run list), :mod:`.runner` (one point -> one
results row, through the fast C loop or the Python loop), :mod:`.metrics` (per-run
metrics), :mod:`.driver` (Dask, Parquet, resuming), :mod:`.plots`.  The command is
``omnimpc sweep CONFIG.toml --out DIR``.
"""
