"""Post-process any HDR image: exposure, bloom, grading, tone mapping, output.

The chain runs in the order the engines that got it right use: exposure and
bloom on scene-linear HDR, grading in ACEScct before tone mapping (or on the
display-referred image after it, for a ``display`` grade), then the tone map and
the output encoding. Images need not come from ember: EXR, Radiance .hdr and
PNG files go through :func:`ember.imageio.read_image`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["INPUT_SPACES", "OUTPUT_SPACES", "post", "post_file"]

INPUT_SPACES = ("linear", "srgb")
OUTPUT_SPACES = ("srgb", "pq1000", "linear")


def _srgb_decode(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def post(
    image: np.ndarray,
    *,
    exposure: float = 0.0,
    ev100: float | None = None,
    auto_exposure=None,
    bloom=None,
    tonemap: str | None = None,
    lut=None,
    grading=None,
    output_space: str = "srgb",
    input_space: str = "linear",
    bits: int = 8,
    stats: dict | None = None,
) -> np.ndarray:
    """Post-process an HDR image.

    Parameters
    ----------
    image
        ``(H, W, 3|4)`` float array (or uint8 for ``input_space="srgb"``).
    exposure
        Exposure compensation in EV (stops); 0 changes nothing. Default 0.
    ev100
        A manual exposure value at ISO 100: the image is scaled by
        ``1 / (1.2 * 2**ev100)`` (for radiance in physical units); None
        (default) leaves it unscaled.
    auto_exposure
        An :class:`~ember.effects.exposure.AutoExposure` to expose the image
        from its histogram first (the compensation then adds to it); None
        (default) keeps the image's own exposure.
    bloom
        A :class:`~ember.effects.bloom.Bloom`, or None for no bloom.
    tonemap
        Operator name (see ``ember.effects.tonemap.OPERATORS``). Default
        :data:`~ember.effects.tonemap.DEFAULT_OPERATOR` (``"aces_hill"``), as
        everywhere in ember; ``"aces"`` is the ACES 1.x reference transform.
    lut
        A :class:`~ember.effects.grading.Lut3D` or a path to a ``.cube``,
        ``.3dl`` or strip ``.png``; None for no grading.
    grading
        How the LUT applies (:class:`~ember.effects.grading.Grading`); default
        in the space the LUT records (ACEScct before tone mapping for a LUT
        that records none).
    output_space
        ``"srgb"`` (display-referred sRGB), ``"pq1000"`` (PQ, Rec.2020, 1000
        nits) or ``"linear"`` (exposed scene-linear, no tone map).
    input_space
        ``"linear"`` (scene-linear Rec.709, default) or ``"srgb"``.
    bits
        8 or 16: the precision the result is meant for; 8-bit sRGB is rendered
        straight to an 8-bit target, everything else in float.
    stats
        A dict that receives ``nonfinite_pixels`` (sanitized by bloom) and
        ``exposure_ev100`` (when automatic).

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` float32: display code values in [0, 1] for ``srgb`` and
        ``pq1000``, scene-linear radiance for ``linear``.
    """
    from .effects.image import run_on_image
    from .effects.tonemap import Tonemap
    from .frame.builder import build_post
    from .frame.post import Post
    from .renderer import Renderer

    if output_space not in OUTPUT_SPACES:
        raise InputError(
            f"output space {output_space!r}: use one of {', '.join(OUTPUT_SPACES)}"
        )
    if input_space not in INPUT_SPACES:
        raise InputError(
            f"input space {input_space!r}: use one of {', '.join(INPUT_SPACES)}"
        )
    if bits not in (8, 16):
        raise InputError(f"bits must be 8 or 16, got {bits}")
    if (
        isinstance(exposure, bool)
        or not isinstance(exposure, (int, float))
        or not (math.isfinite(exposure) and -20 <= exposure <= 20)
    ):
        raise InputError(f"exposure must be an EV in [-20, 20], got {exposure!r}")
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"image must be (H, W, 3|4), got shape {a.shape}")
    rgb = a[..., :3]
    if input_space == "srgb":
        rgb = rgb.astype(np.float64)
        if a.dtype == np.uint8:
            rgb = rgb / 255.0
        elif a.dtype == np.uint16:
            rgb = rgb / 65535.0
        rgb = _srgb_decode(np.clip(rgb, 0.0, 1.0))
    rgb = np.asarray(rgb, np.float32)
    h, w = rgb.shape[:2]
    rc = Renderer(w, h)
    stats = stats if stats is not None else {}
    if tonemap is None:
        from .effects.tonemap import DEFAULT_OPERATOR

        tonemap = DEFAULT_OPERATOR

    ev = float(exposure)
    if ev100 is not None and auto_exposure is not None:
        raise InputError("give ev100 or auto_exposure, not both")
    if ev100 is not None:
        from .effects.exposure import Exposure, exposure_scale

        Exposure(ev100=ev100)  # validates the range, naming the field
        ev += math.log2(exposure_scale(ev100))

    if lut is not None and not hasattr(lut, "apply_cpu"):
        from .effects.grading import read_lut

        lut = read_lut(lut)
    if lut is not None and grading is None:
        from .effects.grading import Grading

        grading = Grading()
    if lut is not None:
        grading = grading.for_lut(lut)  # "auto": the space the LUT records
    if lut is not None and output_space == "linear" and grading.space == "display":
        raise InputError("a display-space LUT needs a tone-mapped output (srgb/pq1000)")

    linear_out = output_space == "linear"
    display_grade = lut is not None and grading.space == "display"
    eight_bit = output_space == "srgb" and bits == 8 and not display_grade
    chain = Post(
        exposure_ev=ev,
        auto_exposure=auto_exposure,
        bloom=bloom,
        lut=lut,
        grading=grading,
        tonemap=Tonemap(
            operator="linear" if linear_out else tonemap, output=output_space
        ),
        display_format="rgba8unorm" if eight_bit else "rgba32float",
        working_format="rgba32float",
    )
    result = run_on_image(
        rgb,
        lambda f, hh: build_post(f, chain, hh),
        rc=rc,
        output_format=chain.display_format,
    )
    if "bloom_stats" in chain.stats:
        stats["nonfinite_pixels"] = chain.stats["bloom_stats"].nonfinite_pixels
    if auto_exposure is not None:
        stats["exposure_ev100"] = rc.exposure_state["ev100"]
    result = result[..., :3]
    if result.dtype == np.uint8:
        return result.astype(np.float32) / 255.0
    return result.astype(np.float32)


def post_file(
    src,
    dst,
    *,
    overwrite: bool = False,
    bits: int | None = None,
    output_space: str = "srgb",
    **kwargs,
) -> dict:
    """Read ``src`` (EXR, .hdr, PNG), :func:`post` it and write ``dst``.

    ``dst`` is a PNG (8-bit sRGB by default; 16-bit with a cICP chunk for
    ``bits=16`` or the PQ output) or an EXR (float: scene-linear for the
    ``linear`` output, code values otherwise). Returns the stats.
    """
    from .imageio import (
        CICP_PQ_REC2020,
        CICP_SRGB,
        read_image,
        write_exr,
        write_png16,
    )
    from .io import check_writable, save_png

    dst = Path(dst)
    suffix = dst.suffix.lower()
    check_writable(dst, overwrite=overwrite, what="image", suffixes=(".png", ".exr"))
    if output_space == "pq1000" and suffix == ".png" and bits == 8:
        raise InputError(f"{dst}: PQ output needs 16 bits (--bits 16)")
    if output_space == "linear" and suffix == ".png":
        raise InputError(f"{dst}: scene-linear output goes to .exr")
    bits = bits or (16 if output_space == "pq1000" or suffix == ".exr" else 8)
    image = read_image(src)
    stats: dict = {}
    out = post(image, output_space=output_space, bits=bits, stats=stats, **kwargs)
    if suffix == ".exr":
        write_exr(dst, out, overwrite=overwrite)
    elif bits == 16:
        cicp = CICP_PQ_REC2020 if output_space == "pq1000" else CICP_SRGB
        write_png16(dst, out, cicp=cicp, overwrite=overwrite)
    else:
        save_png(
            np.clip(np.round(out * 255.0), 0, 255).astype(np.uint8),
            dst,
            overwrite=overwrite,
        )
    return stats
