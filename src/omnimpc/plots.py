"""Plot helpers: one style for every figure (labelled axes with units, references dashed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["new_axes", "save", "REF_STYLE", "AXIS_LABELS", "COLORS"]

REF_STYLE = {"linestyle": "--", "linewidth": 1.2}
AXIS_LABELS = ("v [m/s]", "v_n [m/s]", "w [rad/s]")
COLORS = ("tab:blue", "tab:orange", "tab:green")


def new_axes(title: str, xlabel: str, ylabel: str, size=(6.4, 3.6)):
    """A figure with one labelled axes; returns ``(fig, ax)``."""
    fig, ax = plt.subplots(figsize=size, constrained_layout=True)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG (120 dpi) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
