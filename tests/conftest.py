"""The shared fixtures live in the repository's top-level conftest.py (so that
effects' own folders can hold their tests too); this re-exports what test
modules import from here."""

from conftest import (
    ASSETS,
    FAILURES,
    GOLDENS,
    MAX_DIFF,
    MAX_FRACTION,
    ROOT,
    asset,
    one_error,
)

__all__ = [
    "ASSETS",
    "FAILURES",
    "GOLDENS",
    "MAX_DIFF",
    "MAX_FRACTION",
    "ROOT",
    "asset",
    "one_error",
]
