"""SSAO+: SSAO's kernel on the normal-oriented hemisphere (``ssao.wgsl``'s
``HEMISPHERE`` variant); see :mod:`ember.ao.ssao`."""

from __future__ import annotations

from .ssao import add

__all__ = ["add"]
