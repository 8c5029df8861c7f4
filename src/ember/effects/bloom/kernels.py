"""Convolution kernels for the FFT bloom: the Airy disk and user kernel images.

The Airy pattern is the far-field diffraction of a circular aperture (G. B. Airy,
"On the Diffraction of an Object-glass with Circular Aperture", 1835; see also
Born & Wolf, "Principles of Optics", section 8.5.2): the intensity at radius ``r``
on the focal plane of a lens of focal length ``f`` and aperture diameter ``D`` is
``I(r) = (2 J1(x) / x)^2`` with ``x = pi D r / (lambda f)``; its first zero lies
at ``r = 1.22 lambda f / D``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.special import j1

from ...errors import InputError

__all__ = ["airy_kernel", "airy_psf", "load_kernel_image", "normalize_kernel"]

#: Supersampling per pixel axis when integrating the PSF over a pixel.
_SUBSAMPLES = 5


def airy_psf(r_m: np.ndarray, wavelength_m: float, aperture_m: float, focal_m: float):
    """Airy intensity ``(2 J1(x)/x)^2`` at focal-plane radii ``r_m`` (metres).

    Returns
    -------
    numpy.ndarray
        Intensity relative to the centre (1 at ``r = 0``).
    """
    x = np.pi * aperture_m * np.asarray(r_m, np.float64) / (wavelength_m * focal_m)
    safe = np.where(x == 0.0, 1.0, x)
    amp = np.where(x == 0.0, 1.0, 2.0 * j1(safe) / safe)
    return amp * amp


def airy_kernel(
    size: int,
    *,
    aperture_mm: float,
    focal_mm: float,
    pixel_pitch_um: float,
    wavelengths_nm: tuple[float, float, float] = (650.0, 550.0, 450.0),
) -> np.ndarray:
    """An RGB Airy-disk kernel, each channel at its own wavelength, unit sum.

    Parameters
    ----------
    size
        Width and height in pixels; odd, so the peak sits on the centre pixel.
    aperture_mm
        Aperture diameter ``D`` in millimetres.
    focal_mm
        Focal length ``f`` in millimetres.
    pixel_pitch_um
        Size of one kernel pixel on the focal plane in micrometres.
    wavelengths_nm
        Wavelengths of the R, G and B channels in nanometres; longer waves give
        wider rings, hence the chromatic fringes.

    Returns
    -------
    numpy.ndarray
        ``(size, size, 3)`` float32, each channel summing to 1. Each pixel is the
        PSF averaged over the pixel's area (``5 x 5`` subsamples).
    """
    if size < 1 or size % 2 == 0:
        raise InputError(f"airy_kernel size must be a positive odd int, got {size}")
    n = _SUBSAMPLES
    sub = (np.arange(n) + 0.5) / n - 0.5
    centre = size // 2
    pix = np.arange(size) - centre
    coords = (pix[:, None] + sub[None, :]).reshape(-1) * pixel_pitch_um * 1e-6
    rr = np.hypot(coords[:, None], coords[None, :])
    out = np.empty((size, size, 3), np.float64)
    for c, lam in enumerate(wavelengths_nm):
        psf = airy_psf(rr, lam * 1e-9, aperture_mm * 1e-3, focal_mm * 1e-3)
        out[..., c] = psf.reshape(size, n, size, n).mean(axis=(1, 3))
    return normalize_kernel(out, "airy kernel")


def normalize_kernel(kernel: np.ndarray, what: str) -> np.ndarray:
    """Validate an ``(H, W, 1|3|4)`` or ``(H, W)`` kernel; return RGB, unit sum.

    Raises
    ------
    InputError
        Naming ``what`` when the kernel is empty, not finite, negative or sums to 0.
    """
    k = np.asarray(kernel, np.float64)
    if k.ndim == 2:
        k = k[..., None]
    if k.ndim != 3 or k.shape[2] not in (1, 3, 4) or min(k.shape[:2]) < 1:
        raise InputError(f"{what}: expected an (H, W[, 1|3|4]) kernel, got {k.shape}")
    k = k[..., :3] if k.shape[2] >= 3 else np.repeat(k, 3, axis=2)
    if not np.isfinite(k).all():
        raise InputError(f"{what}: the kernel has NaN or infinite values")
    if (k < 0).any():
        raise InputError(f"{what}: the kernel has negative values")
    sums = k.sum(axis=(0, 1))
    if (sums <= 0).any():
        raise InputError(f"{what}: a kernel channel sums to zero")
    return (k / sums).astype(np.float32)


def load_kernel_image(path: str | Path) -> np.ndarray:
    """Read a kernel image (PNG, 8 or 16 bit, values taken as linear; or EXR).

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` float32 with unit sum per channel.

    Raises
    ------
    InputError
        Naming the file when it is missing, unreadable or not a valid kernel.
    """
    from ...io import check_readable

    p = check_readable(path, "bloom kernel")
    suffix = p.suffix.lower()
    if suffix == ".exr":
        try:
            import OpenEXR

            channels = OpenEXR.File(str(p)).channels()
            if "RGB" in channels:
                data = np.asarray(channels["RGB"].pixels, np.float64)
            elif "RGBA" in channels:
                data = np.asarray(channels["RGBA"].pixels, np.float64)
            elif all(c in channels for c in "RGB"):
                data = np.stack(
                    [np.asarray(channels[c].pixels, np.float64) for c in "RGB"], -1
                )
            elif "Y" in channels:
                data = np.asarray(channels["Y"].pixels, np.float64)
            else:
                raise InputError(
                    f"bloom kernel {p}: no RGB or Y channels (has {sorted(channels)})"
                )
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"bloom kernel {p}: cannot read EXR ({exc})") from exc
    elif suffix == ".png":
        from PIL import Image

        try:
            with Image.open(p) as im:
                arr = np.asarray(im)
        except Exception as exc:
            raise InputError(f"bloom kernel {p}: cannot read PNG ({exc})") from exc
        data = arr.astype(np.float64)
    else:
        raise InputError(f"bloom kernel {p}: use a .png or .exr file")
    return normalize_kernel(data, f"bloom kernel {p}")
