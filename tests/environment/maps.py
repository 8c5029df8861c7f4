"""Environment maps written by the tests themselves."""

from __future__ import annotations

import numpy as np

from ember.environment import equirect_direction


def synthetic_sky(width: int = 256, sun=(0.6, 0.5, -0.62)) -> np.ndarray:
    """A 2:1 map: a blue-to-white sky gradient, a dark ground and a soft,
    bright sun (a Gaussian blob of about 4 degrees) toward ``sun``."""
    h = width // 2
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(h) + 0.5) / h
    d = equirect_direction(u[None, :], v[:, None])
    up = d[..., 1:2]
    sky = np.where(
        up > 0,
        (1 - up) * np.array([1.0, 0.9, 0.8]) + up * np.array([0.2, 0.4, 1.0]),
        np.array([0.15, 0.12, 0.1]),
    )
    s = np.asarray(sun, np.float64)
    s /= np.linalg.norm(s)
    c = d @ s
    blob = np.exp((c - 1.0) / (1.0 - np.cos(np.radians(4.0))))
    return (sky + 40.0 * blob[..., None] * np.array([1.0, 0.9, 0.7])).astype(np.float32)
