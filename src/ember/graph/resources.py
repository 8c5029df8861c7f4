"""Resource descriptions, versioned handles and the texel-size table of the graph.

Descriptions are frozen and hashable because the pool keys its free lists on them:
two transients with equal descriptions (and equal inferred usage) can share one
physical object.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ember.errors import InputError

__all__ = [
    "FORMAT_BYTES",
    "BufferDesc",
    "BufferHandle",
    "TextureDesc",
    "TextureHandle",
]

#: Bytes per texel of every format the graph accepts. Depth formats use the size
#: an implementation typically reserves (``depth24plus`` is stored in 32 bits).
FORMAT_BYTES: dict[str, int] = {
    "r8unorm": 1,
    "rg8unorm": 2,
    "rgba8unorm": 4,
    "rgba8unorm-srgb": 4,
    "bgra8unorm": 4,
    "bgra8unorm-srgb": 4,
    "rgba8snorm": 4,
    "r16float": 2,
    "rg16float": 4,
    "rgba16float": 8,
    "r32float": 4,
    "rg32float": 8,
    "rgba32float": 16,
    "r32uint": 4,
    "rg32uint": 8,
    "rgba32uint": 16,
    "r16uint": 2,
    "rg11b10ufloat": 4,
    "rgb10a2unorm": 4,
    "depth16unorm": 2,
    "depth24plus": 4,
    "depth24plus-stencil8": 4,
    "depth32float": 4,
    "depth32float-stencil8": 8,
    "stencil8": 1,
    "rgba16uint": 8,
    "r32sint": 4,
}

_DIMENSIONS = ("1d", "2d", "3d")
_VALID: set[tuple] = set()
_SAMPLE_COUNTS = (1, 2, 4, 8)


def _max_mips(*extents: int) -> int:
    # A full chain halves the largest extent down to 1: floor(log2(n)) + 1 levels.
    return max(extents).bit_length()


@dataclass(frozen=True, kw_only=True)
class TextureDesc:
    """Description of a texture, validated on construction.

    Parameters
    ----------
    width, height : int
        Extent of mip 0 in texels, both at least 1.
    format : str
        A WebGPU texture format string listed in :data:`FORMAT_BYTES`.
    depth_or_array_layers : int, optional
        Depth of a ``"3d"`` texture, layer count otherwise.
    dimension : {"1d", "2d", "3d"}, optional
    mip_level_count : int, optional
        At most the length of the full mip chain.
    sample_count : {1, 2, 4, 8}, optional
        Multisampling needs a single-mip, single-layer ``"2d"`` texture.

    Raises
    ------
    InputError
        Naming the offending field (a ``ValueError``, so the command line
        reports bad sizes and formats as bad input).
    """

    width: int
    height: int
    format: str
    depth_or_array_layers: int = 1
    dimension: str = "2d"
    mip_level_count: int = 1
    sample_count: int = 1

    def __post_init__(self) -> None:
        # Frames ask for the same few descriptions again and again: each is
        # validated once.
        key = (
            self.width,
            self.height,
            self.format,
            self.depth_or_array_layers,
            self.dimension,
            self.mip_level_count,
            self.sample_count,
        )
        if key in _VALID and all(type(key[i]) is int for i in (0, 1, 3, 5, 6)):
            return
        self._validate()
        if len(_VALID) < 4096:
            _VALID.add(key)

    def _validate(self) -> None:
        for name in ("width", "height", "depth_or_array_layers", "mip_level_count"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise InputError(
                    f"TextureDesc.{name} must be an int >= 1, got {value!r}"
                )
        if self.format not in FORMAT_BYTES:
            raise InputError(f"TextureDesc.format: unknown format {self.format!r}")
        if self.dimension not in _DIMENSIONS:
            raise InputError(
                f"TextureDesc.dimension must be one of {_DIMENSIONS}, "
                f"got {self.dimension!r}"
            )
        if self.sample_count not in _SAMPLE_COUNTS:
            raise InputError(
                f"TextureDesc.sample_count must be one of {_SAMPLE_COUNTS}, "
                f"got {self.sample_count!r}"
            )
        if self.dimension == "1d" and (
            self.height != 1 or self.depth_or_array_layers != 1
        ):
            raise InputError("TextureDesc.height: a 1d texture has height and depth 1")
        if self.sample_count > 1:
            # WebGPU only multisamples single-mip, single-layer 2d textures.
            if self.dimension != "2d":
                raise InputError(
                    f"TextureDesc.sample_count {self.sample_count} needs dimension "
                    f"'2d', got {self.dimension!r}"
                )
            if self.mip_level_count != 1 or self.depth_or_array_layers != 1:
                raise InputError(
                    f"TextureDesc.sample_count {self.sample_count} needs "
                    "mip_level_count 1 and depth_or_array_layers 1"
                )
        if self.dimension == "1d":
            limit = 1
        elif self.dimension == "3d":
            limit = _max_mips(self.width, self.height, self.depth_or_array_layers)
        else:
            limit = _max_mips(self.width, self.height)
        if self.mip_level_count > limit:
            raise InputError(
                f"TextureDesc.mip_level_count {self.mip_level_count} exceeds the "
                f"{limit} levels possible for {self.width}x{self.height}"
                f"x{self.depth_or_array_layers} {self.dimension}"
            )

    @property
    def bytes_per_texel(self) -> int:
        """Size of one texel (one sample) of :attr:`format` in bytes."""
        return FORMAT_BYTES[self.format]

    def byte_size(self) -> int:
        """Return the memory the texture needs, all mips, layers and samples.

        Returns
        -------
        int
            Bytes; each mip halves every extent (3d depth included), down to 1.
        """
        cached = self.__dict__.get("_bytes")
        if cached is not None:
            return cached
        total = 0
        depth = self.depth_or_array_layers
        for level in range(self.mip_level_count):
            w = max(1, self.width >> level)
            h = max(1, self.height >> level)
            # Array layers keep their count down the chain; 3d depth halves.
            d = max(1, depth >> level) if self.dimension == "3d" else depth
            total += w * h * d
        total *= self.bytes_per_texel * self.sample_count
        self.__dict__["_bytes"] = total  # frozen: computed once
        return total


@dataclass(frozen=True, kw_only=True)
class BufferDesc:
    """Description of a buffer.

    Parameters
    ----------
    size : int
        Size in bytes, greater than 0.

    Raises
    ------
    ValueError
        If ``size`` is not a positive int.
    """

    size: int

    def __post_init__(self) -> None:
        if (
            not isinstance(self.size, int)
            or isinstance(self.size, bool)
            or self.size < 1
        ):
            raise InputError(f"BufferDesc.size must be an int > 0, got {self.size!r}")

    def byte_size(self) -> int:
        """Return :attr:`size`, so both kinds of description answer alike."""
        return self.size


@dataclass(frozen=True)
class _Handle:
    name: str
    version: int
    index: int
    # Identifies the owning graph so a handle cannot silently alias a resource of
    # another graph that happens to share the index.
    graph_id: int = field(repr=False)


@dataclass(frozen=True)
class TextureHandle(_Handle):
    """One version of a texture in one :class:`~ember.graph.FrameGraph`.

    Attributes
    ----------
    name : str
        Resource name.
    version : int
        0 when created or imported; each write yields the next version.
    index : int
        Index of the resource inside its graph.
    """


@dataclass(frozen=True)
class BufferHandle(_Handle):
    """One version of a buffer in one :class:`~ember.graph.FrameGraph`.

    Attributes are those of :class:`TextureHandle`.
    """
