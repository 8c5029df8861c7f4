"""Command-line parsing shared by the ``ember`` command and the benchmarks."""

from __future__ import annotations

import argparse
import re

from .errors import InputError

__all__ = ["ArgumentParser", "parse_size"]

_NEGATIVE_NUMBER = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-inf(inity)?$", re.I
)


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are :class:`InputError` (one line, exit 2).

    A value that reads as a negative number (``-2``, ``-0.5``, ``-1e3``,
    ``-inf``) is an option's value, never taken for an option itself.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse's own pattern misses exponents and inf; no ember option
        # name looks like a number, so every such token can be a value.
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str):
        # The CLI prefixes "ember: error:"; the bare top-level prog would repeat it.
        raise InputError(message if self.prog == "ember" else f"{self.prog}: {message}")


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
