"""3D colour lookup tables: the model, CPU interpolation and file formats.

A :class:`Lut3D` holds an ``(N, N, N, 3)`` float32 table indexed
``table[r, g, b]`` (the order colour-science and OpenColorIO use), an input
domain per channel, and an optional per-channel 1D shaper applied first.

File formats:

- ``.cube`` -- Adobe "Cube LUT Specification" 1.0 (2013) with the DaVinci
  Resolve extensions (``LUT_1D_INPUT_RANGE``/``LUT_3D_INPUT_RANGE``; a 1D table
  followed by a 3D table is a shaper). Red varies fastest in the data.
- ``.3dl`` -- Autodesk Lustre/Flame 3D LUT: a line of input mesh values, then
  integer outputs scaled by the output bit depth (10, 12 or 16 bit); blue
  varies fastest.
- strip images -- a row of ``N`` slices of ``N x N`` pixels, red across a
  slice, green down it, blue across slices: Unreal Engine's 256x16 colour
  grading texture (``layout="unreal"``) and the 1024x32 layout
  (``layout="1024"``), stored as sRGB-encoded PNG.

The space a LUT expects its input in travels with it (:attr:`Lut3D.space`):
ember writes a ``# ember: space = acescct|display`` comment line in the
``.cube`` and ``.3dl`` files it makes and reads it back; other programs skip
it as a comment. A file without the line has ``space = None`` and is applied
in :data:`UNMARKED_SPACE`; strip PNGs are display looks by nature.

Interpolation: trilinear, and tetrahedral after Kasson, Nin and Plouffe,
"Performing color space conversions with three-dimensional linear
interpolation", Journal of Electronic Imaging 4(3), 1995 (the decomposition of
the unit cube into six tetrahedra sharing the black-white diagonal).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ...errors import InputError
from ...io import check_writable, write_atomic

__all__ = [
    "LUT_SIZE_MAX",
    "LUT_SIZE_MIN",
    "LUT_SPACES",
    "STRIP_LAYOUTS",
    "UNMARKED_SPACE",
    "Lut3D",
    "format_cube",
    "identity_table",
    "lut_from_strip",
    "parse_3dl",
    "parse_cube",
    "read_3dl",
    "read_cube",
    "read_lut",
    "strip_image",
    "write_3dl",
    "write_lut",
    "write_neutral_strip",
    "write_strip",
]

LUT_SIZE_MIN = 16
LUT_SIZE_MAX = 65
#: Strip layouts: name -> slice size N (image is N*N wide, N high).
STRIP_LAYOUTS = {"unreal": 16, "1024": 32}
_INTERPOLATIONS = ("trilinear", "tetrahedral")
#: Spaces a LUT's input can be in: ACEScct (AP1) before tone mapping, or the
#: display-referred (sRGB-encoded) image after it.
LUT_SPACES = ("acescct", "display")
#: Where a ``.cube``/``.3dl`` without ember's space line applies.
UNMARKED_SPACE = "acescct"
# ``# ember: space = display``; the value is checked against LUT_SPACES.
_SPACE_LINE = re.compile(r"^#\s*ember:\s*space\s*=\s*(\S*)\s*$")


def identity_table(size: int) -> np.ndarray:
    """The ``(size, size, size, 3)`` identity table on [0, 1], indexed [r, g, b]."""
    x = np.linspace(0.0, 1.0, size)
    r, g, b = np.meshgrid(x, x, x, indexing="ij")
    return np.stack([r, g, b], axis=-1)


def _vec3(value, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"Lut3D: {name} must be 3 finite numbers, got {value!r}")
    return a


class Lut3D:
    """A 3D colour lookup table with an optional 1D shaper.

    Parameters
    ----------
    table
        ``(N, N, N, 3)`` output colours indexed ``[r, g, b]``; N in 16..65.
        Stored as read-only float32.
    domain_min, domain_max
        Input value mapped to the first and the last lattice point, per
        channel (default 0 and 1). Inputs outside the domain are clamped.
    shaper
        Optional ``(M, 3)`` 1D table (M >= 2) applied per channel before the
        3D table; its outputs are the 3D table's inputs.
    shaper_min, shaper_max
        Input domain of the shaper per channel (default 0 and 1).
    title
        Free text, written as the ``.cube`` TITLE.
    space
        The space the table's input is in: ``"acescct"``, ``"display"``, or
        None (not recorded: a third-party file). Written to and read from
        ``.cube`` and ``.3dl`` files; :class:`~ember.effects.grading.Grading`
        applies the LUT there unless told otherwise.

    Notes
    -----
    Instances are immutable (the arrays are read-only), so a GPU copy can be
    cached per instance.
    """

    def __init__(
        self,
        table,
        *,
        domain_min=0.0,
        domain_max=1.0,
        shaper=None,
        shaper_min=0.0,
        shaper_max=1.0,
        title: str = "",
        space: str | None = None,
    ) -> None:
        if space is not None and space not in LUT_SPACES:
            raise InputError(f"Lut3D: space {space!r}: use one of {LUT_SPACES} or None")
        self.space = space
        t = np.array(table, dtype=np.float32)
        if (
            t.ndim != 4
            or t.shape[3] != 3
            or not (t.shape[0] == t.shape[1] == t.shape[2])
        ):
            raise InputError(f"Lut3D: table must be (N, N, N, 3), got {t.shape}")
        n = t.shape[0]
        if not LUT_SIZE_MIN <= n <= LUT_SIZE_MAX:
            raise InputError(
                f"Lut3D: size {n} is outside {LUT_SIZE_MIN}..{LUT_SIZE_MAX}"
            )
        if not np.all(np.isfinite(t)):
            raise InputError("Lut3D: table holds NaN or Inf values")
        self.domain_min = _vec3(domain_min, "domain_min")
        self.domain_max = _vec3(domain_max, "domain_max")
        if np.any(self.domain_max <= self.domain_min):
            raise InputError(
                f"Lut3D: domain_max {self.domain_max.tolist()} must exceed "
                f"domain_min {self.domain_min.tolist()}"
            )
        self.shaper = None
        self.shaper_min = _vec3(shaper_min, "shaper_min")
        self.shaper_max = _vec3(shaper_max, "shaper_max")
        if shaper is not None:
            s = np.array(shaper, dtype=np.float32)
            if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] < 2:
                raise InputError(f"Lut3D: shaper must be (M >= 2, 3), got {s.shape}")
            if not np.all(np.isfinite(s)):
                raise InputError("Lut3D: shaper holds NaN or Inf values")
            if np.any(self.shaper_max <= self.shaper_min):
                raise InputError("Lut3D: shaper_max must exceed shaper_min")
            s.flags.writeable = False
            self.shaper = s
        for a in (self.domain_min, self.domain_max, self.shaper_min, self.shaper_max):
            a.flags.writeable = False
        t.flags.writeable = False
        self.table = t
        self.title = str(title).replace("\n", " ").replace('"', "'")

    @property
    def size(self) -> int:
        """Lattice points per axis."""
        return int(self.table.shape[0])

    @classmethod
    def identity(
        cls, size: int = 33, *, title: str = "identity", space: str | None = None
    ) -> Lut3D:
        """The identity LUT on [0, 1]."""
        return cls(identity_table(size), title=title, space=space)

    def __repr__(self) -> str:
        shaper = f", shaper={self.shaper.shape[0]}" if self.shaper is not None else ""
        return (
            f"Lut3D(size={self.size}{shaper}, title={self.title!r}, "
            f"space={self.space!r})"
        )

    # -- CPU application --------------------------------------------------------

    def apply_shaper(self, rgb: np.ndarray) -> np.ndarray:
        """Apply the 1D shaper (identity when there is none)."""
        rgb = np.asarray(rgb, dtype=np.float64)
        if self.shaper is None:
            return rgb
        m = self.shaper.shape[0]
        out = np.empty_like(rgb)
        for c in range(3):
            lo, hi = self.shaper_min[c], self.shaper_max[c]
            x = np.clip((rgb[..., c] - lo) / (hi - lo), 0.0, 1.0) * (m - 1)
            i = np.minimum(np.floor(x).astype(np.int64), m - 2)
            f = x - i
            col = self.shaper[:, c].astype(np.float64)
            out[..., c] = col[i] * (1.0 - f) + col[i + 1] * f
        return out

    def apply_cpu(
        self, rgb: np.ndarray, interpolation: str = "trilinear"
    ) -> np.ndarray:
        """Apply the LUT to ``(..., 3)`` colours in float64.

        Parameters
        ----------
        rgb
            Input colours, any leading shape.
        interpolation
            ``"trilinear"`` or ``"tetrahedral"``.

        Returns
        -------
        numpy.ndarray
            ``(..., 3)`` float64 output colours.
        """
        if interpolation not in _INTERPOLATIONS:
            raise InputError(
                f"interpolation {interpolation!r}: use one of {_INTERPOLATIONS}"
            )
        rgb = np.asarray(rgb, dtype=np.float64)
        if rgb.shape[-1:] != (3,):
            raise InputError(f"apply_cpu: expected (..., 3) colours, got {rgb.shape}")
        shape = rgb.shape
        v = self.apply_shaper(rgb).reshape(-1, 3)
        n = self.size
        x = np.clip((v - self.domain_min) / (self.domain_max - self.domain_min), 0, 1)
        x = x * (n - 1)
        i0 = np.minimum(np.floor(x).astype(np.int64), n - 2)
        f = x - i0
        t = self.table.astype(np.float64)

        def corner(dr, dg, db):
            return t[i0[:, 0] + dr, i0[:, 1] + dg, i0[:, 2] + db]

        fr, fg, fb = f[:, 0:1], f[:, 1:2], f[:, 2:3]
        if interpolation == "trilinear":
            c00 = corner(0, 0, 0) * (1 - fr) + corner(1, 0, 0) * fr
            c01 = corner(0, 0, 1) * (1 - fr) + corner(1, 0, 1) * fr
            c10 = corner(0, 1, 0) * (1 - fr) + corner(1, 1, 0) * fr
            c11 = corner(0, 1, 1) * (1 - fr) + corner(1, 1, 1) * fr
            c0 = c00 * (1 - fg) + c10 * fg
            c1 = c01 * (1 - fg) + c11 * fg
            out = c0 * (1 - fb) + c1 * fb
        else:
            out = _tetrahedral(corner, fr, fg, fb)
        return out.reshape(shape)

    def save_cube(self, path, overwrite: bool = False) -> Path:
        """Write the LUT as ``.cube``; refuses an existing file unless ``overwrite``.

        Parameters
        ----------
        path
            Output file.
        overwrite
            Replace an existing file.

        Returns
        -------
        pathlib.Path
            The written path.
        """
        p = check_writable(path, overwrite=overwrite, what="LUT", suffixes=(".cube",))
        write_atomic(p, format_cube(self))
        return p


def _tetrahedral(corner, fr, fg, fb):
    """Six-tetrahedra interpolation; each walks black -> white along sorted axes."""
    c000, c111 = corner(0, 0, 0), corner(1, 1, 1)
    out = np.empty_like(c000)
    # (condition, first corner, second corner, weights of the three steps)
    cases = (
        (
            (fr >= fg) & (fg >= fb),
            corner(1, 0, 0),
            corner(1, 1, 0),
            (fr, fg, fb),
        ),
        ((fr >= fb) & (fb > fg), corner(1, 0, 0), corner(1, 0, 1), (fr, fb, fg)),
        ((fb > fr) & (fr >= fg), corner(0, 0, 1), corner(1, 0, 1), (fb, fr, fg)),
        ((fg > fr) & (fr >= fb), corner(0, 1, 0), corner(1, 1, 0), (fg, fr, fb)),
        ((fg >= fb) & (fb > fr), corner(0, 1, 0), corner(0, 1, 1), (fg, fb, fr)),
        ((fb > fg) & (fg > fr), corner(0, 0, 1), corner(0, 1, 1), (fb, fg, fr)),
    )
    done = np.zeros(fr.shape, bool)
    for cond, ca, cb, (w1, w2, w3) in cases:
        m = (cond & ~done)[:, 0]
        done[m] = True
        out[m] = (
            (1 - w1[m]) * c000[m]
            + (w1[m] - w2[m]) * ca[m]
            + (w2[m] - w3[m]) * cb[m]
            + w3[m] * c111[m]
        )
    return out


# -- .cube ----------------------------------------------------------------------

_KEYWORDS = {
    "TITLE",
    "LUT_1D_SIZE",
    "LUT_3D_SIZE",
    "DOMAIN_MIN",
    "DOMAIN_MAX",
    "LUT_1D_INPUT_RANGE",
    "LUT_3D_INPUT_RANGE",
}
_NUMBER = re.compile(r"^[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?$")
_INT = re.compile(r"^[0-9]+$")


def _floats(words: list[str], where: str, count: int) -> list[float]:
    if len(words) != count:
        raise InputError(f"{where}: expected {count} numbers, got {len(words)}")
    out = []
    for w in words:
        if not _NUMBER.match(w):
            raise InputError(f"{where}: {w[:40]!r} is not a number")
        v = float(w)
        if not math.isfinite(v):
            raise InputError(f"{where}: {w[:40]!r} is not a finite number")
        out.append(v)
    return out


def _size(words: list[str], where: str, lo: int, hi: int, key: str) -> int:
    if len(words) != 1 or not _INT.match(words[0]):
        raise InputError(f"{where}: {key} needs one integer")
    n = int(words[0])
    if not lo <= n <= hi:
        raise InputError(f"{where}: {key} {n} is outside {lo}..{hi}")
    return n


def parse_cube(text: str, name: str = "<cube>") -> Lut3D:
    """Parse ``.cube`` text; errors name ``name``, the line and the reason.

    In a file with a 1D and a 3D table the 1D one is a shaper applied first;
    ``DOMAIN_MIN``/``DOMAIN_MAX`` (or ``LUT_1D_INPUT_RANGE``) then give the
    shaper's input domain and ``LUT_3D_INPUT_RANGE`` the 3D table's.
    A 1D-only file becomes a :class:`Lut3D` whose shaper is the 1D table and
    whose 3D table is the identity over the shaper's output range (exact for
    both interpolations, which reproduce linear functions).
    """
    title = ""
    space = None
    size1 = size3 = None
    dmin = dmax = None
    range1 = range3 = None
    rows: list[list[float]] = []
    last = 0
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if line.startswith("#"):
            space = _space_marker(line, f"{name}:{lineno}", space)
        if not line or line.startswith("#"):
            continue
        last = lineno
        where = f"{name}:{lineno}"
        words = line.split()
        key = words[0]
        if key in _KEYWORDS:
            if rows:
                raise InputError(f"{where}: keyword {key} after the table data")
            if key == "TITLE":
                m = re.match(r'^TITLE\s+"(.*)"\s*$', line)
                if not m:
                    raise InputError(f'{where}: TITLE needs a "quoted" string')
                title = m.group(1)
            elif key == "LUT_3D_SIZE":
                if size3 is not None:
                    raise InputError(f"{where}: LUT_3D_SIZE given twice")
                size3 = _size(words[1:], where, 2, 256, key)
            elif key == "LUT_1D_SIZE":
                if size1 is not None:
                    raise InputError(f"{where}: LUT_1D_SIZE given twice")
                size1 = _size(words[1:], where, 2, 65536, key)
            elif key in ("DOMAIN_MIN", "DOMAIN_MAX"):
                v = _floats(words[1:], where, 3)
                if key == "DOMAIN_MIN":
                    dmin = v
                else:
                    dmax = v
            elif key == "LUT_1D_INPUT_RANGE":
                range1 = _floats(words[1:], where, 2)
            else:
                range3 = _floats(words[1:], where, 2)
            continue
        if key[0].isalpha() and not _NUMBER.match(key):
            raise InputError(f"{where}: unknown keyword {key[:40]!r}")
        rows.append(_floats(words, where, 3))
    end = f"{name}:{max(last, 1)}"
    if size1 is None and size3 is None:
        raise InputError(f"{end}: no LUT_3D_SIZE or LUT_1D_SIZE")
    expected = (size1 or 0) + (size3**3 if size3 else 0)
    if len(rows) != expected:
        raise InputError(f"{end}: expected {expected} table rows, found {len(rows)}")
    if size3 is not None and not LUT_SIZE_MIN <= size3 <= LUT_SIZE_MAX:
        raise InputError(
            f"{end}: LUT_3D_SIZE {size3} is outside the supported "
            f"{LUT_SIZE_MIN}..{LUT_SIZE_MAX}"
        )
    data = np.array(rows, dtype=np.float64).reshape(-1, 3)
    lo = np.array(dmin if dmin is not None else [0.0] * 3)
    hi = np.array(dmax if dmax is not None else [1.0] * 3)
    shaper = None
    s_lo, s_hi = lo, hi
    if size1 is not None:
        shaper = data[:size1]
        data = data[size1:]
        if range1 is not None:
            s_lo, s_hi = np.full(3, range1[0]), np.full(3, range1[1])
        # In a shaper + 3D file DOMAIN_* describes the first stage, the shaper.
        lo, hi = np.zeros(3), np.ones(3)
    if range3 is not None:
        lo, hi = np.full(3, range3[0]), np.full(3, range3[1])
    if np.any(s_hi <= s_lo) or np.any(hi <= lo):
        raise InputError(f"{end}: domain maximum must exceed the minimum")
    try:
        if size3 is None:
            # One range for all channels, so the file writes back as .cube.
            out_lo, out_hi = float(shaper.min()), float(shaper.max())
            if out_hi <= out_lo:
                out_hi = out_lo + 1.0
            table = out_lo + identity_table(33) * (out_hi - out_lo)
            return Lut3D(
                table,
                domain_min=out_lo,
                domain_max=out_hi,
                shaper=shaper,
                shaper_min=s_lo,
                shaper_max=s_hi,
                title=title,
                space=space,
            )
        table = data.reshape(size3, size3, size3, 3).transpose(2, 1, 0, 3)
        return Lut3D(
            table,
            domain_min=lo,
            domain_max=hi,
            shaper=shaper,
            shaper_min=s_lo,
            shaper_max=s_hi,
            title=title,
            space=space,
        )
    except InputError as exc:
        raise InputError(f"{end}: {exc}") from None


def _space_marker(line: str, where: str, current: str | None) -> str | None:
    """The space of an ``# ember: space = ...`` comment, else ``current``."""
    m = _SPACE_LINE.match(line)
    if m is None:
        return current
    value = m.group(1)
    if value not in LUT_SPACES:
        raise InputError(
            f"{where}: ember space {value[:40]!r} is not one of {', '.join(LUT_SPACES)}"
        )
    if current is not None and current != value:
        raise InputError(
            f"{where}: a second ember space line, {value!r} after {current!r}"
        )
    return value


def _space_line(lut: Lut3D) -> list[str]:
    return [] if lut.space is None else [f"# ember: space = {lut.space}"]


def read_cube(path) -> Lut3D:
    """Read a ``.cube`` file (see :func:`parse_cube`)."""
    p = Path(path)
    return parse_cube(_read_text(p), str(p))


def _read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8-sig", errors="strict")
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not a text file ({exc.reason})") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror})") from None


def _fmt(v: float) -> str:
    # repr of a float32 widened to float64 reads back to the same float32.
    return repr(float(v))


def format_cube(lut: Lut3D) -> str:
    """``.cube`` text for ``lut``: TITLE, the space line, DOMAIN and the table,
    red fastest."""
    lines = [f'TITLE "{lut.title}"', "# written by ember", *_space_line(lut)]
    if lut.shaper is not None:
        lines.append(f"LUT_1D_SIZE {lut.shaper.shape[0]}")
        smin, smax = lut.shaper_min, lut.shaper_max
        if np.ptp(smin) == 0 and np.ptp(smax) == 0:
            lines.append(f"LUT_1D_INPUT_RANGE {_fmt(smin[0])} {_fmt(smax[0])}")
        else:
            lines.append("DOMAIN_MIN " + " ".join(_fmt(v) for v in smin))
            lines.append("DOMAIN_MAX " + " ".join(_fmt(v) for v in smax))
        if np.ptp(lut.domain_min) != 0 or np.ptp(lut.domain_max) != 0:
            raise InputError(
                "save_cube: with a shaper the 3D domain must be the same on "
                "every channel (LUT_3D_INPUT_RANGE)"
            )
        lines.append(
            f"LUT_3D_SIZE {lut.size}\nLUT_3D_INPUT_RANGE "
            f"{_fmt(lut.domain_min[0])} {_fmt(lut.domain_max[0])}"
        )
    else:
        lines.append(f"LUT_3D_SIZE {lut.size}")
        lines.append("DOMAIN_MIN " + " ".join(_fmt(v) for v in lut.domain_min))
        lines.append("DOMAIN_MAX " + " ".join(_fmt(v) for v in lut.domain_max))
    if lut.shaper is not None:
        lines.extend(" ".join(_fmt(v) for v in row) for row in lut.shaper)
    flat = lut.table.transpose(2, 1, 0, 3).reshape(-1, 3)
    lines.extend(" ".join(_fmt(v) for v in row) for row in flat)
    return "\n".join(lines) + "\n"


# -- .3dl -----------------------------------------------------------------------

_3DL_BITS = (10, 12, 16)


def parse_3dl(text: str, name: str = "<3dl>") -> Lut3D:
    """Parse Autodesk ``.3dl`` text (input mesh line, then integer outputs).

    The output bit depth is the ``Mesh`` header's when present, else the
    smallest of 10, 12 and 16 bits that holds the largest output value.
    """
    mesh: list[int] | None = None
    rows: list[list[int]] = []
    out_bits = None
    space = None
    last = 0
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if line.startswith("#"):
            space = _space_marker(line, f"{name}:{lineno}", space)
        if not line or line.startswith("#"):
            continue
        last = lineno
        where = f"{name}:{lineno}"
        words = line.split()
        if words[0] in ("3DMESH", "LUT8", "gamma"):
            continue
        if words[0] == "Mesh":
            if len(words) != 3 or not all(_INT.match(w) for w in words[1:]):
                raise InputError(f"{where}: Mesh needs two integers")
            out_bits = int(words[2])
            if out_bits not in _3DL_BITS:
                raise InputError(f"{where}: output bit depth {out_bits} unsupported")
            continue
        if not all(_INT.match(w) for w in words):
            raise InputError(f"{where}: expected non-negative integers")
        vals = [int(w) for w in words]
        if mesh is None:
            if len(vals) < 2:
                raise InputError(f"{where}: input mesh line needs >= 2 values")
            mesh = vals
            continue
        if len(vals) != 3:
            raise InputError(f"{where}: expected 3 integers, got {len(vals)}")
        rows.append(vals)
    end = f"{name}:{max(last, 1)}"
    if mesh is None:
        raise InputError(f"{end}: no input mesh line")
    n = len(mesh)
    if not LUT_SIZE_MIN <= n <= LUT_SIZE_MAX:
        raise InputError(f"{end}: mesh of {n} points is outside 16..65")
    steps = np.diff(mesh)
    if mesh[0] != 0 or np.any(steps <= 0) or np.ptp(steps) > 1:
        raise InputError(f"{end}: input mesh must be evenly spaced from 0")
    if len(rows) != n**3:
        raise InputError(f"{end}: expected {n**3} output rows, found {len(rows)}")
    data = np.array(rows, dtype=np.float64)
    if out_bits is None:
        top = data.max()
        out_bits = next((b for b in _3DL_BITS if top <= 2**b - 1), None)
        if out_bits is None:
            raise InputError(f"{end}: output values exceed 16 bits")
    elif data.max() > 2**out_bits - 1:
        raise InputError(f"{end}: output values exceed {out_bits} bits")
    table = data.reshape(n, n, n, 3) / (2**out_bits - 1)  # blue fastest: [r, g, b]
    return Lut3D(table, title=Path(name).stem, space=space)


def read_3dl(path) -> Lut3D:
    """Read an Autodesk ``.3dl`` file (see :func:`parse_3dl`)."""
    p = Path(path)
    return parse_3dl(_read_text(p), str(p))


def write_3dl(
    lut: Lut3D, path, *, bits: int = 12, input_bits: int = 10, overwrite: bool = False
) -> Path:
    """Write ``lut`` as ``.3dl`` with ``bits``-bit integer outputs and the
    space line.

    Parameters
    ----------
    lut
        A LUT without shaper on the [0, 1] domain; outputs are clamped to [0, 1].
    path
        Output file; refused when it exists unless ``overwrite``.
    bits
        Output bit depth: 10, 12 or 16.
    input_bits
        Bit depth of the input mesh line.
    overwrite
        Replace an existing file.
    """
    if bits not in _3DL_BITS:
        raise InputError(f"write_3dl: bits {bits} must be one of {_3DL_BITS}")
    if input_bits not in _3DL_BITS:
        raise InputError(f"write_3dl: input_bits {input_bits} not in {_3DL_BITS}")
    if (
        lut.shaper is not None
        or np.any(lut.domain_min != 0)
        or np.any(lut.domain_max != 1)
    ):
        raise InputError("write_3dl: .3dl holds only a [0, 1] LUT without shaper")
    p = check_writable(path, overwrite=overwrite, what="LUT", suffixes=(".3dl",))
    n = lut.size
    mesh = np.rint(np.linspace(0, 2**input_bits - 1, n)).astype(int)
    q = np.rint(np.clip(lut.table.astype(np.float64), 0, 1) * (2**bits - 1))
    lines = [f"# {lut.title}" if lut.title else "# ember", *_space_line(lut)]
    k = round(math.log2(n - 1))
    if 2**k == n - 1:
        # Lustre's header states the output depth, which the data alone cannot
        # (a dark 12-bit LUT fits in 10 bits); it exists for 2^k + 1 meshes.
        lines += ["3DMESH", f"Mesh {k} {bits}"]
    lines.append(" ".join(str(v) for v in mesh))
    lines.extend(f"{int(r)} {int(g)} {int(b)}" for r, g, b in q.reshape(-1, 3))
    write_atomic(p, "\n".join(lines) + "\n")
    return p


# -- strip images ---------------------------------------------------------------


def strip_image(lut: Lut3D, layout: str = "unreal") -> np.ndarray:
    """The ``(N, N*N, 3)`` uint8 strip of ``lut`` for ``layout``.

    The strip stores the LUT's outputs as they are (the values are taken as
    display-referred, already encoded), quantised to 8 bits; a LUT of another
    size is resampled with trilinear interpolation. A strip reads back as a
    display look, so an ACEScct LUT is refused.
    """
    if layout not in STRIP_LAYOUTS:
        raise InputError(f"strip layout {layout!r}: use one of {list(STRIP_LAYOUTS)}")
    if lut.space == "acescct":
        raise InputError(
            "strip: an ACEScct LUT cannot be a strip, which holds a display look "
            "(write it as .cube or .3dl)"
        )
    n = STRIP_LAYOUTS[layout]
    if (
        lut.size == n
        and lut.shaper is None
        and not np.any(lut.domain_min)
        and (np.all(lut.domain_max == 1))
    ):
        table = lut.table.astype(np.float64)
    else:
        grid = identity_table(n)
        table = lut.apply_cpu(grid)
    # image[y=g, x=b*n + r]
    img = table.transpose(1, 2, 0, 3).reshape(n, n * n, 3)
    return np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8)


def write_strip(lut: Lut3D, path, *, layout: str = "unreal", overwrite=False) -> Path:
    """Write ``lut`` as a strip PNG (see :func:`strip_image`)."""
    from ...io import save_png

    img = strip_image(lut, layout)
    save_png(img, path, overwrite=overwrite)
    return Path(path)


def write_neutral_strip(
    path, layout: str = "unreal", *, overwrite: bool = False
) -> Path:
    """Write the neutral (identity) strip PNG for grading in an image editor.

    Parameters
    ----------
    path
        Output PNG; refused when it exists unless ``overwrite``.
    layout
        ``"unreal"`` (256x16) or ``"1024"`` (1024x32).
    overwrite
        Replace an existing file.
    """
    if layout not in STRIP_LAYOUTS:
        raise InputError(f"strip layout {layout!r}: use one of {list(STRIP_LAYOUTS)}")
    return write_strip(
        Lut3D.identity(STRIP_LAYOUTS[layout], title="neutral", space="display"),
        path,
        layout=layout,
        overwrite=overwrite,
    )


def lut_from_strip(png_path) -> Lut3D:
    """Read a graded strip PNG (256x16 or 1024x32) as a display-space Lut3D.

    Pixels are read as 8-bit RGB, under the image pixel budget.
    A strip is graded in an image editor beside a display image, so its
    space is ``"display"``.
    """
    from ...scene.images import read_image_file

    p = Path(png_path)
    arr = read_image_file(p)[..., :3].astype(np.float64) / 255.0
    h, w = arr.shape[:2]
    n = next((s for s in STRIP_LAYOUTS.values() if (w, h) == (s * s, s)), None)
    if n is None:
        raise InputError(f"{p}: strip must be 256x16 or 1024x32 pixels, got {w}x{h}")
    table = arr[..., :3].reshape(n, n, n, 3).transpose(2, 0, 1, 3)  # [g,b,r]->[r,g,b]
    return Lut3D(table, title=p.stem, space="display")


def read_lut(path) -> Lut3D:
    """Read a LUT by extension: ``.cube``, ``.3dl`` or a strip ``.png``."""
    ext = Path(path).suffix.lower()
    readers = {".cube": read_cube, ".3dl": read_3dl, ".png": lut_from_strip}
    if ext not in readers:
        raise InputError(f"{path}: unknown LUT format {ext!r} (.cube, .3dl, .png)")
    return readers[ext](path)


def write_lut(lut: Lut3D, path, *, overwrite: bool = False) -> Path:
    """Write ``lut`` by extension: ``.cube`` or ``.3dl`` (12-bit), each with
    the space line; refuses an existing file unless ``overwrite``."""
    ext = Path(path).suffix.lower()
    if ext == ".cube":
        return lut.save_cube(path, overwrite=overwrite)
    if ext == ".3dl":
        return write_3dl(lut, path, overwrite=overwrite)
    raise InputError(
        f"{path}: a LUT is written as .cube or .3dl, not {ext or 'no extension'!r}"
    )
