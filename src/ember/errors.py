"""Error types. Bad input raises :class:`InputError` (the CLI exits 2);
anything else that goes wrong inside ember raises :class:`EmberError` (exit 1)."""

from __future__ import annotations


class EmberError(Exception):
    """Something went wrong inside ember."""


class InputError(EmberError, ValueError):
    """Bad input from the user: a file, a field, a setting or a flag.

    The message names the thing (file, glTF node or material, setting, flag) and
    what is wrong with it, on one line.
    """
