"""Run logs: one row per control period, CSV written and flushed as it goes.

The columns (SI units; PlotJuggler reads the CSV as is):

    t_s, x_m, y_m, theta_rad, v, vn, w (measured), v_true, vn_true, w_true
    (simulation truth; NaN on a real robot), vbar, vnbar, wbar (xbar(k+1)),
    uc1..uc3, uf1..uf3, u1..u3 [V], status, iterations, fallback,
    step_time_s (controller call, wall), solve_time_s (as the controller reports)
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "CsvLog", "read_log"]

COLUMNS = (
    "t_s", "x_m", "y_m", "theta_rad", "v", "vn", "w", "v_true", "vn_true", "w_true",
    "vbar", "vnbar", "wbar",
    "uc1", "uc2", "uc3", "uf1", "uf2", "uf3", "u1", "u2", "u3",
    "status", "iterations", "fallback", "step_time_s", "solve_time_s",
)


class CsvLog:
    """Append rows to a CSV file, flushing each one (nothing is lost on a crash).

    Use as a context manager; ``path=None`` keeps rows in memory only.
    ``extra`` names further columns appended after :data:`COLUMNS`.
    """

    def __init__(self, path: str | Path | None, extra: tuple[str, ...] = ()) -> None:
        self.columns = COLUMNS + tuple(extra)
        self.rows: list[tuple] = []
        self._fh = None
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = path.open("w", newline="", encoding="utf-8")
            self._writer = csv.writer(self._fh)
            self._writer.writerow(self.columns)
            self._fh.flush()

    def write(self, row) -> None:
        """One row, in column order."""
        if len(row) != len(self.columns):
            raise ValueError(f"log row has {len(row)} values, expected {len(self.columns)}")
        self.rows.append(tuple(row))
        if self._fh is not None:
            self._writer.writerow(
                [f"{v:.10g}" if isinstance(v, float) else v for v in row]
            )
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def array(self) -> dict[str, np.ndarray]:
        """Columns as arrays (float; status/iterations/fallback as int)."""
        a = np.array(self.rows, dtype=float) if self.rows else np.zeros((0, len(self.columns)))
        return {name: a[:, i] for i, name in enumerate(self.columns)}


def read_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV log back as column name -> float array (empty cells -> NaN)."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [[float(v) if v not in ("", "nan") else math.nan for v in r] for r in reader if r]
    a = np.array(rows, dtype=float) if rows else np.zeros((0, len(header)))
    return {name: a[:, i] for i, name in enumerate(header)}
