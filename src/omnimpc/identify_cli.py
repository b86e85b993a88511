"""CLI commands of identification (identify plan, identify fit)."""

from __future__ import annotations


def add_parsers(sub) -> None:
    """Add ``identify`` to the ``omnimpc`` parser's ``sub``."""
