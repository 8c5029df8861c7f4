"""Numeric ground truth of the fog's closed forms: the optical depth along each
ray summed step by step, so that :func:`ember.effects.fog.height_fog_amount`
can be checked against an integral that makes no algebra of its own."""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["numeric_height_fog_amount", "numeric_height_fog_optical_depth"]


def _density(h: np.ndarray, fog) -> np.ndarray:
    total = np.zeros(h.shape)
    for density, falloff, height in fog.layers:
        total += density * np.exp(-falloff * np.maximum(h - height, 0.0))
    return total


def numeric_height_fog_optical_depth(
    camera_pos, directions, distances, fog, *, steps: int = 10_000
) -> np.ndarray:
    """The integral of ``fog``'s density along each ray over ``[fog.start,
    distance]`` by Simpson's rule with ``steps`` equal steps in all (the ray
    is split where it crosses each layer's ``H_s``, so the kink of ``max()``
    falls between steps). +Y is up."""
    c = np.asarray(camera_pos, np.float64).reshape(3)
    d = np.asarray(directions, np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    t = np.broadcast_to(np.asarray(distances, np.float64), d.shape[:-1])
    d = np.broadcast_to(d, (*t.shape, 3))
    flat_d = d.reshape(-1, 3)
    flat_t = t.reshape(-1)
    out = np.empty(flat_t.shape)
    for i in range(flat_t.size):
        t0 = min(fog.start, flat_t[i])
        t1 = flat_t[i]
        dy = flat_d[i, 1]
        # Split the ray where it crosses each layer's H_s.
        cuts = [t0, t1]
        for _, _, height in fog.layers:
            if dy != 0.0:
                ts = (height - c[1]) / dy
                if t0 < ts < t1:
                    cuts.append(ts)
        cuts = sorted(cuts)
        total = 0.0
        for a, b in itertools.pairwise(cuts):
            # Composite Simpson over an even number of this piece's share of
            # the steps.
            n = max(2, 2 * round(steps * (b - a) / max(t1 - t0, 1e-300) / 2))
            h = c[1] + np.linspace(a, b, n + 1) * dy
            w = np.ones(n + 1)
            w[1:-1:2] = 4.0
            w[2:-1:2] = 2.0
            total += float((w * _density(h, fog)).sum()) * (b - a) / (3.0 * n)
        out[i] = total
    return out.reshape(t.shape)


def numeric_height_fog_amount(camera_pos, directions, distances, fog, *, steps=10_000):
    """``1 - exp(-optical depth)`` of :func:`numeric_height_fog_optical_depth`,
    after ``fog``'s cutoff and most opacity (as the closed form applies them)."""
    tau = numeric_height_fog_optical_depth(
        camera_pos, directions, distances, fog, steps=steps
    )
    t = np.broadcast_to(np.asarray(distances, np.float64), tau.shape)
    return fog._finish(-np.expm1(-tau), t)
