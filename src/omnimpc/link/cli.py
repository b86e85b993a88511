"""CLI commands of the robot link (robot-sim, run, link-test)."""

from __future__ import annotations


def add_parsers(sub) -> None:
    """Add the link's subcommands to the ``omnimpc`` parser's ``sub``."""
