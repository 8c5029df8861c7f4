"""Adapter choice and the shared device.

A real GPU is preferred; when there is none, wgpu's Vulkan backend finds Mesa's
software rasterizer lavapipe (``llvmpipe``). ``EMBER_ADAPTER`` forces a choice:
``gpu`` (a non-CPU adapter, error if none), ``cpu`` / ``lavapipe`` (the
software adapter), or any other text, matched against the adapter's name.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

from ..errors import EmberError, InputError

log = logging.getLogger("ember")

__all__ = ["AdapterChoiceError", "GpuContext", "NoAdapterError", "get_context"]

#: Features ember uses when the adapter has them.
_WANTED_FEATURES = (
    "timestamp-query",
    "float32-filterable",
    "rg11b10ufloat-renderable",
    "shader-f16",
    "indirect-first-instance",
    "primitive-index",
    # MSAA's 2 and 8 samples, where the adapter offers them (WebGPU has 4).
    "texture-adapter-specific-format-features",
)


class NoAdapterError(EmberError):
    """No usable GPU adapter (not even the software one)."""


class AdapterChoiceError(NoAdapterError, InputError):
    """``EMBER_ADAPTER`` names no adapter there is: bad input (exit 2)."""


@dataclass
class GpuContext:
    """The adapter, the device and what they offer.

    Attributes
    ----------
    adapter, device
        The wgpu objects.
    info
        Adapter info dict (``device``, ``backend_type``, ``adapter_type``, ...).
    features
        Features enabled on the device.
    limits
        Device limits in force.
    """

    adapter: object
    device: object
    info: dict
    features: frozenset[str]
    limits: dict
    _caches: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Adapter name, e.g. ``llvmpipe (LLVM 15.0.6, 256 bits)``."""
        return str(self.info.get("device", "unknown"))

    @property
    def is_software(self) -> bool:
        """True on a CPU adapter such as lavapipe."""
        return str(self.info.get("adapter_type", "")).upper() == "CPU"

    @property
    def has_timestamps(self) -> bool:
        """Whether GPU timestamp queries are available."""
        return "timestamp-query" in self.features

    @property
    def max_texture_2d(self) -> int:
        """Largest 2D texture side."""
        return int(self.limits.get("max-texture-dimension-2d", 8192))

    def describe(self) -> dict:
        """Adapter, backend, limits and features, for ``ember info``."""
        keys = (
            "max-texture-dimension-2d",
            "max-texture-dimension-3d",
            "max-texture-array-layers",
            "max-bind-groups",
            "max-storage-buffer-binding-size",
            "max-uniform-buffer-binding-size",
            "max-storage-buffers-per-shader-stage",
            "max-storage-textures-per-shader-stage",
            "max-sampled-textures-per-shader-stage",
            "max-compute-invocations-per-workgroup",
            "max-compute-workgroup-storage-size",
            "max-color-attachments",
        )
        return {
            "adapter": self.name,
            "backend": self.info.get("backend_type"),
            "adapter_type": self.info.get("adapter_type"),
            "description": self.info.get("description"),
            "limits": {k: self.limits.get(k) for k in keys if k in self.limits},
            "features": sorted(self.features),
        }


_context: GpuContext | None = None


def _choose(adapters: list, want: str | None):
    def kind(a):
        return str(a.info.get("adapter_type", "")).upper()

    def backend_rank(a):
        # Vulkan/Metal/D3D12 before GL: GL lacks timestamps and compute limits.
        return 1 if str(a.info.get("backend_type", "")) == "OpenGL" else 0

    if want:
        w = want.lower()
        if w == "gpu":
            cand = [a for a in adapters if kind(a) in ("DISCRETEGPU", "INTEGRATEDGPU")]
        elif w in ("cpu", "lavapipe", "llvmpipe", "software"):
            cand = [a for a in adapters if kind(a) == "CPU"]
        else:
            cand = [a for a in adapters if w in str(a.info.get("device", "")).lower()]
        if not cand:
            names = (
                ", ".join(
                    f"{a.info.get('device')} ({a.info.get('backend_type')})"
                    for a in adapters
                )
                or "none"
            )
            raise AdapterChoiceError(
                f"EMBER_ADAPTER={want!r} matches no adapter; set it to gpu, cpu or "
                f"part of an adapter's name; available: {names}"
            )
        return sorted(cand, key=backend_rank)[0]

    def score(a):
        k = kind(a)
        order = {"DISCRETEGPU": 0, "INTEGRATEDGPU": 1, "VIRTUALGPU": 2, "CPU": 3}
        return (order.get(k, 4), backend_rank(a))

    return sorted(adapters, key=score)[0]


def get_context() -> GpuContext:
    """The process-wide GPU context, created on first use.

    Raises
    ------
    NoAdapterError
        When wgpu finds no adapter at all (on Debian: install
        ``mesa-vulkan-drivers`` for the software adapter).
    """
    global _context
    if _context is not None:
        return _context
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    import wgpu

    try:
        adapters = list(wgpu.gpu.enumerate_adapters_sync())
    except Exception as exc:  # wgpu-native raises plain exceptions here
        raise NoAdapterError(f"could not enumerate GPU adapters: {exc}") from exc
    if not adapters:
        raise NoAdapterError(
            "no GPU adapter found; on Debian/Ubuntu install the software Vulkan "
            "driver: apt-get install mesa-vulkan-drivers"
        )
    # wgpu's OpenGL backend lacks depth-texture copies and timestamp queries;
    # ember needs Vulkan, Metal or D3D12.
    usable = [a for a in adapters if str(a.info.get("backend_type")) != "OpenGL"]
    if not usable:
        names = ", ".join(str(a.info.get("device")) for a in adapters)
        raise NoAdapterError(
            f"only OpenGL adapters found ({names}); ember needs Vulkan, Metal or "
            "D3D12. On Debian/Ubuntu install the software Vulkan driver: "
            "apt-get install mesa-vulkan-drivers"
        )
    adapter = _choose(usable, os.environ.get("EMBER_ADAPTER") or None)
    features = [f for f in _WANTED_FEATURES if f in adapter.features]
    alimits = dict(adapter.limits)
    # Ask for the adapter's own limits where ember can use more than the defaults.
    wanted_limits = {}
    for key in (
        "max-storage-buffer-binding-size",
        "max-buffer-size",
        "max-texture-dimension-2d",
        "max-texture-dimension-3d",
        "max-texture-array-layers",
        "max-storage-buffers-per-shader-stage",
        "max-storage-textures-per-shader-stage",
        "max-sampled-textures-per-shader-stage",
        "max-compute-workgroup-storage-size",
        "max-compute-invocations-per-workgroup",
        "max-color-attachment-bytes-per-sample",
    ):
        if key in alimits:
            wanted_limits[key] = alimits[key]
    device = adapter.request_device_sync(
        label="ember", required_features=features, required_limits=wanted_limits
    )
    _context = GpuContext(
        adapter=adapter,
        device=device,
        info=dict(adapter.info),
        features=frozenset(device.features),
        limits=dict(device.limits),
    )
    log.debug(
        "ember: using adapter %s (%s)", _context.name, _context.info.get("backend_type")
    )
    return _context
