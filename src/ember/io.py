"""Output files: one policy for every file ember writes.

:func:`check_writable` is asked before the expensive work (rendering, a
benchmark); :func:`atomic_path` and :func:`write_atomic` then write. The policy:

* an existing file is replaced only when asked (``overwrite=True`` in Python,
  ``--force`` on the command line), and only a regular file: a device such as
  ``/dev/full``, a folder or a pipe is refused;
* the name ends in what is written (``.png`` for a PNG);
* the folder exists and a file can be created in it (a read-only folder,
  ``/proc``, ``/sys`` and a full disk are refused before any work);
* the file appears whole or not at all: the data goes to a temporary file in
  the same folder, is flushed to disk and renamed over the target; on any
  failure the temporary file is removed and the error names the user's path.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from PIL import Image

from .errors import InputError

__all__ = [
    "atomic_path",
    "check_distinct",
    "check_readable",
    "check_writable",
    "save_png",
    "write_atomic",
]

#: How an error tells a Python caller to replace a file.
OVERWRITE_HINT = "pass overwrite=True to replace it"
#: The same hint on the command line.
FORCE_HINT = "use --force to replace it"


def _cannot_write(p: Path, exc: OSError, at: str | None = None) -> InputError:
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOENT and p.parent.is_dir():
        # /proc and the like: the folder is there but takes no new files.
        reason = f"folder {p.parent} takes no new files"
    return InputError(f"{at or p}: cannot write ({reason})")


def check_readable(path, what: str = "") -> Path:
    """Refuse an input file that is missing or is a folder; ``what`` (a
    setting's name) leads the message."""
    p = Path(path)
    lead = f"{what}: " if what else ""
    if p.is_dir():
        raise InputError(f"{lead}{p}: is a folder, not a file")
    if not p.exists():
        raise InputError(f"{lead}{p}: no such file")
    return p


def read_input(path) -> bytes:
    """The bytes of an input file, every failure an ``InputError`` naming it."""
    p = Path(path)
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a folder, not a file") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from None


def check_writable(
    path,
    *,
    overwrite: bool,
    what: str = "output",
    suffixes: tuple[str, ...] | None = None,
    hint: str = OVERWRITE_HINT,
    flag: str | None = None,
) -> Path:
    """Refuse an output that cannot or may not be written; return it as a Path.

    Parameters
    ----------
    overwrite
        Replace an existing regular file.
    what
        What the file holds, for the messages ("image", "LUT").
    suffixes
        The extensions (lower case, with the dot) the name may end in.
    hint
        How the caller asks for ``overwrite`` (the command line says
        ``use --force to replace it``).
    flag
        The command-line flag that named the file, to lead the messages.
    """
    p = Path(path)
    at = f"{flag} {p}" if flag else str(p)
    if p.is_dir():
        raise InputError(f"{at}: is a folder")
    if p.exists() or p.is_symlink():
        if not overwrite:
            raise InputError(f"{at}: {what} file exists ({hint})")
        if not p.is_file():
            raise InputError(f"{at}: not a regular file; ember replaces only files")
    if suffixes and p.suffix.lower() not in suffixes:
        ends = " or ".join(suffixes)
        raise InputError(f"{at}: {what} files are written as {ends}; name it so")
    parent = p.parent
    if not parent.exists():
        raise InputError(f"{at}: folder {parent} does not exist")
    if not parent.is_dir():
        raise InputError(f"{at}: {parent} is not a folder")
    # Creating a file is the only test that holds for root, read-only mounts
    # and pseudo file systems alike (os.access says yes to root everywhere).
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise _cannot_write(p, exc, at) from None
    os.close(fd)
    os.unlink(probe)
    try:
        st = os.statvfs(parent)
        # (pseudo file systems such as /proc report no blocks at all)
        full = st.f_blocks > 0 and st.f_bavail == 0
    except OSError:
        full = False
    if full:
        raise _cannot_write(p, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), at)
    return p


def check_distinct(outputs: dict[str, object]) -> None:
    """Refuse two outputs of one command that name the same file.

    ``outputs`` maps how each output was named (a flag) to its path; paths are
    compared after resolving ``..`` and links, and by inode where both exist.
    """
    seen: dict[str, tuple[str, Path]] = {}
    for name, path in outputs.items():
        if path is None:
            continue
        p = Path(path)
        key = os.path.realpath(p)
        for other_name, other in seen.values():
            same = key == os.path.realpath(other)
            if not same and p.exists() and other.exists():
                same = os.path.samefile(p, other)
            if same:
                raise InputError(
                    f"{p}: {name} and {other_name} name the same file; "
                    "give each output its own file"
                )
        seen[key] = (name, p)


def check_outputs(
    outputs: dict[str, tuple[object, str, tuple[str, ...]]],
    *,
    overwrite: bool,
    hint: str = FORCE_HINT,
) -> None:
    """The output policy for every output of one command, before any work:
    ``outputs`` maps a flag to ``(path, what, extensions)`` (a None path is
    not given); no two may name one file, and each must be writable."""
    given = {flag: spec for flag, spec in outputs.items() if spec[0] is not None}
    check_distinct({flag: spec[0] for flag, spec in given.items()})
    for flag, (path, what, suffixes) in given.items():
        check_writable(
            path,
            overwrite=overwrite,
            what=what,
            suffixes=suffixes,
            hint=hint,
            flag=flag,
        )


def _umask_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path in ``path``'s folder (same extension) to write to;
    renamed over ``path`` when the block ends without an error.

    Errors of the file system (a full disk, a folder made read-only meanwhile)
    become :class:`InputError` naming ``path``; the temporary file never
    outlives the block.
    """
    p = Path(path)
    # A link to a file is followed: the file it names is replaced, the link stays.
    target = Path(os.path.realpath(p)) if p.is_symlink() else p
    try:
        fd, name = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=".tmp" + target.suffix, dir=target.parent
        )
    except OSError as exc:
        raise _cannot_write(p, exc) from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        # mkstemp makes the file owner-only; give it what a plain open() would.
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _cannot_write(p, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path, data: bytes | str) -> None:
    """Write ``data`` (text is UTF-8) to ``path`` through :func:`atomic_path`."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(raw)


def save_png(image: np.ndarray, path, *, overwrite: bool = False) -> None:
    """Write an ``(H, W, 3|4)`` uint8 image as PNG, atomically."""
    p = check_writable(path, overwrite=overwrite, what="image", suffixes=(".png",))
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4) or arr.dtype != np.uint8:
        raise InputError(
            f"{p}: image must be (H, W, 3|4) uint8, got {arr.shape} {arr.dtype}"
        )
    if arr.shape[2] == 4 and np.all(arr[..., 3] == 255):
        arr = arr[..., :3]
    with atomic_path(p) as tmp:
        Image.fromarray(np.ascontiguousarray(arr)).save(tmp, format="PNG")
