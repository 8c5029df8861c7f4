"""Command-line parsing shared by the ``ember`` command and the benchmarks."""

from __future__ import annotations

import argparse

from .errors import InputError

__all__ = ["ArgumentParser", "parse_size"]


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are :class:`InputError` (one line, exit 2)."""

    def error(self, message: str):
        raise InputError(f"{self.prog}: {message}")


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> ``(1280, 720)``."""
    parts = text.lower().split("x")
    try:
        if len(parts) != 2 or not all(p.strip().lstrip("-").isdecimal() for p in parts):
            raise ValueError(text)
        w, h = (int(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720"
        ) from None
    if w < 1 or h < 1:
        raise InputError(f"--size {text}: width and height must be >= 1")
    return w, h
