"""Writing an experiment's outputs: CSV tables, metrics.json, report.md."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np

__all__ = ["write_csv", "write_metrics", "jsonable", "file_label"]


def file_label(name: str) -> str:
    """A controller's name as part of a file name (``exported:DIR`` holds a path)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "controller"


def write_csv(path: str | Path, header: list[str], rows) -> Path:
    """Write ``rows`` (an iterable of sequences or a 2-D array) under ``header``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in rows:
            writer.writerow([f"{v:.9g}" if isinstance(v, float) else v for v in row])
    return path


def jsonable(value):
    """Numbers, arrays and nested dicts as plain JSON values (NaN -> null)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_metrics(path: str | Path, metrics: dict) -> Path:
    """Merge ``metrics`` into the JSON file at ``path`` (created if absent)."""
    path = Path(path)
    data = json.loads(path.read_text()) if path.exists() else {}
    data.update(jsonable(metrics))
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return path
