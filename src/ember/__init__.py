"""ember: a real-time rendering pipeline and post-processing stack on WebGPU."""

from __future__ import annotations

__version__ = "0.1.0"
