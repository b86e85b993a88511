"""The robot link: framing, emulator, supervisor (issue 7)."""
