"""Image output that never overwrites a user's file unless asked."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image

from .errors import InputError

__all__ = ["check_writable", "save_png"]


def check_writable(path, *, overwrite: bool, what: str = "output") -> Path:
    """Refuse an existing file unless ``overwrite``; refuse a missing folder."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise InputError(f"{p}: {what} file exists (use --force to overwrite it)")
    if p.is_dir():
        raise InputError(f"{p}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{p}: folder {parent} does not exist")
    return p


def save_png(image: np.ndarray, path, *, overwrite: bool = False) -> None:
    """Write an ``(H, W, 3|4)`` uint8 image as PNG, atomically."""
    p = check_writable(path, overwrite=overwrite, what="image")
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.dtype != np.uint8:
        raise InputError(
            f"{p}: image must be (H, W, 3|4) uint8, got {arr.shape} {arr.dtype}"
        )
    if arr.shape[2] == 4 and np.all(arr[..., 3] == 255):
        arr = arr[..., :3]
    tmp = p.with_name(p.name + ".tmp")
    Image.fromarray(np.ascontiguousarray(arr)).save(tmp, format="PNG")
    os.replace(tmp, p)
