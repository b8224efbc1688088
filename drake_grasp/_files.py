"""Output files: atomic writes and the writability check made before any work.

Every file drake_grasp writes (a plan result, a verification, an HTML page, a cache entry)
goes through :func:`atomic_write`: the bytes go to a temporary file in the target's directory,
are flushed to disk, and the temporary file is renamed over the target (``os.replace``, atomic
on POSIX and Windows). A write that fails partway (a full disk, a file-size limit, Ctrl-C)
leaves the previous file as it was and no temporary file behind.

:func:`check_output_path` is what the command line calls for each output option before it
plans, so that an unwritable path costs one line, not minutes of work.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .errors import OutputPathError


def _umask() -> int:
    # os.umask can only be read by setting it; set it back at once.
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike, mode: str = "w", *, encoding: str | None = "utf-8"
) -> Iterator[IO]:
    """A file object on a temporary file beside ``path`` that replaces ``path`` when the
    ``with`` block ends without an exception (and is deleted when it raises). ``mode`` is
    "w" (text, ``encoding``) or "wb"."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    tmp = Path(tmp_name)
    try:
        # mkstemp creates the file 0600; give it the mode an ordinary write would (the old
        # file's mode when there is one, else 0666 less the umask).
        try:
            file_mode = stat.S_IMODE(target.stat().st_mode)
        except OSError:
            file_mode = 0o666 & ~_umask()
        os.chmod(fd, file_mode)
        with os.fdopen(fd, mode, encoding=encoding if mode == "w" else None) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write(path: str | os.PathLike, data: str | bytes, *, encoding: str = "utf-8") -> Path:
    """Write ``data`` (text or bytes) to ``path`` atomically (module docstring); returns the
    path. The parent directory must exist."""
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w", encoding=encoding) as stream:
        stream.write(data)
    return Path(path)


def check_output_path(path: str | os.PathLike, option: str = "output") -> Path:
    """``path`` as a Path when a file can be written there, else :class:`OutputPathError`
    naming ``option`` and what is wrong: the parent is not a directory (or a missing parent
    cannot be created), the path is a directory or a device/FIFO/socket (an atomic write needs
    a regular file), the file is read-only, or the directory does not let a file be created
    (permissions, a read-only file system; tried with a real temporary file, which also works
    for root). A missing parent directory is created (``out/result.json`` on a fresh clone),
    as ``mkdir -p`` would, when its nearest existing ancestor is a directory."""
    target = Path(path)
    if str(path) == "":
        raise OutputPathError(f"{option}: the output path is empty")
    parent = target.parent
    if not parent.exists():
        ancestor = next((a for a in parent.parents if a.exists()), Path("."))
        if not ancestor.is_dir():
            raise OutputPathError(f"{option} {target}: {ancestor} is not a directory")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            reason = error.strerror or type(error).__name__
            raise OutputPathError(
                f"{option} {target}: cannot create the directory {parent} ({reason})"
            ) from error
    if not parent.is_dir():
        raise OutputPathError(f"{option} {target}: {parent} is not a directory")
    if target.is_dir():
        raise OutputPathError(f"{option} {target} is a directory; give a file name")
    if target.exists():
        if not target.is_file():
            raise OutputPathError(
                f"{option} {target} is not a regular file (a device, FIFO or "
                "socket); give a file path"
            )
        if not os.access(target, os.W_OK):
            raise OutputPathError(
                f"{option} {target} is read-only; give another path or make it writable"
            )
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=".probe")
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise OutputPathError(
            f"{option} {target}: cannot create a file in {parent} ({reason})"
        ) from error
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)
    return target


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether ``a`` and ``b`` name the same existing file (or the same path)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()
