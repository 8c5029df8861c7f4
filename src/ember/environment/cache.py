"""The disk cache of prefiltered environments.

One ``.npz`` file per map and settings, named by :func:`array_key` (a SHA-256
of the map's pixels, the face size and :data:`ALGORITHM_VERSION`), holding
every radiance mip and the irradiance cube as half floats, the texels exactly
as the GPU wrote them. The folder is ``$EMBER_CACHE_DIR/environment``, else
``$XDG_CACHE_HOME/ember/environment``, else ``~/.cache/ember/environment``.
Files are written atomically; a file that cannot be read back (truncated,
corrupt, another layout) is deleted with a warning and the map filtered
again; a folder that cannot be written only costs a warning.
"""

from __future__ import annotations

import io
import json
import logging
import os
import zipfile
from pathlib import Path

import numpy as np
import wgpu

from ..errors import EmberError
from ..io import write_atomic
from .prefilter import (
    ALGORITHM_VERSION,
    IRRADIANCE_SIZE,
    EnvironmentMaps,
    _new_maps,
    mip_count_for,
    stats,
)

log = logging.getLogger("ember")

__all__ = ["cache_dir", "cache_path", "load", "read_layers", "store"]


def cache_dir() -> Path:
    """The folder of the environment cache (see the module docstring)."""
    root = os.environ.get("EMBER_CACHE_DIR")
    if root:
        return Path(root) / "environment"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "ember" / "environment"


def cache_path(key: str) -> Path:
    """The cache file of ``key``."""
    return cache_dir() / f"{key}.npz"


def read_layers(ctx, texture, mip: int, size: int) -> np.ndarray:
    """All 6 layers of one mip of an rgba16float texture, ``(6, s, s, 4)``."""
    row = size * 8
    padded = (row + 255) // 256 * 256
    buf = ctx.device.create_buffer(
        size=padded * size * 6,
        usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ,
    )
    enc = ctx.device.create_command_encoder(label="environment-readback")
    enc.copy_texture_to_buffer(
        {"texture": texture, "mip_level": mip, "origin": (0, 0, 0)},
        {"buffer": buf, "offset": 0, "bytes_per_row": padded, "rows_per_image": size},
        (size, size, 6),
    )
    ctx.device.queue.submit([enc.finish()])
    buf.map_sync(wgpu.MapMode.READ)
    try:
        raw = np.frombuffer(buf.read_mapped(), np.uint8).reshape(6, size, padded)
        out = np.ascontiguousarray(raw[:, :, :row]).view(np.float16)
    finally:
        buf.unmap()
        buf.destroy()
    return out.reshape(6, size, size, 4)


def _write_layers(ctx, texture, mip: int, data: np.ndarray) -> None:
    size = data.shape[1]
    ctx.device.queue.write_texture(
        {"texture": texture, "mip_level": mip, "origin": (0, 0, 0)},
        np.ascontiguousarray(data),
        {"offset": 0, "bytes_per_row": size * 8, "rows_per_image": size},
        (size, size, 6),
    )


def store(ctx, key: str, maps: EnvironmentMaps) -> None:
    """Write ``maps`` to the cache; a failure only logs a warning."""
    arrays = {
        f"radiance_{m}": read_layers(ctx, maps.radiance, m, maps.size >> m)
        for m in range(maps.mip_count)
    }
    arrays["irradiance"] = read_layers(ctx, maps.irradiance, 0, IRRADIANCE_SIZE)
    meta = {"key": key, "size": maps.size, "version": ALGORITHM_VERSION}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    out = io.BytesIO()
    np.savez(out, **arrays)
    path = cache_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, out.getvalue())
    except (OSError, EmberError) as exc:
        log.warning(
            "environment cache: cannot write %s (%s); the map will be filtered "
            "again next time",
            path,
            exc,
        )
        return
    stats.cache_writes += 1


def _read(path: Path, key: str, size: int) -> dict[str, np.ndarray]:
    """The arrays of a cache file, checked against what ``key`` must hold
    (zipfile checks each member's CRC-32 as it is read)."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {name: z[name] for name in z.files}
    meta = json.loads(bytes(arrays.pop("meta")).decode())
    if meta != {"key": key, "size": size, "version": ALGORITHM_VERSION}:
        raise ValueError(f"it holds {meta}")
    shapes = {
        f"radiance_{m}": (6, size >> m, size >> m, 4)
        for m in range(mip_count_for(size))
    }
    shapes["irradiance"] = (6, IRRADIANCE_SIZE, IRRADIANCE_SIZE, 4)
    if set(arrays) != set(shapes):
        raise ValueError(f"it holds {sorted(arrays)}")
    for name, shape in shapes.items():
        a = arrays[name]
        if a.shape != shape or a.dtype != np.float16:
            raise ValueError(f"{name} is {a.dtype} {a.shape}, not float16 {shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} holds non-finite values")
    return arrays


def load(ctx, key: str, size: int, maps: EnvironmentMaps | None = None):
    """The cached maps of ``key`` uploaded to the GPU, or None on a miss."""
    path = cache_path(key)
    if not path.is_file():
        return None
    try:
        arrays = _read(path, key, size)
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        log.warning(
            "environment cache: %s is unreadable (%s); discarded, filtering again",
            path,
            str(exc).splitlines()[0] if str(exc) else type(exc).__name__,
        )
        stats.cache_discards += 1
        try:
            path.unlink()
        except OSError:
            pass
        return None
    if maps is None:
        maps = _new_maps(ctx, size, key)
    else:
        maps.source_key = key
    for m in range(maps.mip_count):
        _write_layers(ctx, maps.radiance, m, arrays[f"radiance_{m}"])
    _write_layers(ctx, maps.irradiance, 0, arrays["irradiance"])
    return maps
