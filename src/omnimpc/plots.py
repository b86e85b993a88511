"""Plot helpers: one style for every figure (labelled axes with units, references dashed)."""

from __future__ import annotations

from pathlib import Path

# Figures are made with the object API and saved through the Agg canvas, so importing this
# module never touches pyplot or the user's matplotlib backend.
from matplotlib.figure import Figure

from .atomic import atomic_path

__all__ = ["new_figure", "new_axes", "save", "REF_STYLE", "AXIS_LABELS", "COLORS"]

REF_STYLE = {"linestyle": "--", "linewidth": 1.2}
AXIS_LABELS = ("v [m/s]", "v_n [m/s]", "w [rad/s]")
COLORS = ("tab:blue", "tab:orange", "tab:green")


def new_figure(nrows: int = 1, ncols: int = 1, size=(6.4, 3.6), **subplots):
    """``(fig, axes)`` like ``pyplot.subplots``, without pyplot's global state."""
    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **subplots)


def new_axes(title: str, xlabel: str, ylabel: str, size=(6.4, 3.6)):
    """A figure with one labelled axes; returns ``(fig, ax)``."""
    fig, ax = new_figure(size=size)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as PNG (120 dpi), atomically (a temporary file, then rename)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    return path
