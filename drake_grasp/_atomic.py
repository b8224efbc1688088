"""Atomic file writes: a temporary file in the target's folder, then ``os.replace``.

A reader (another thread, process or machine on a shared file system) sees either the old
file or the whole new one, never a partial one. The temporary name carries the process id,
the thread id and a random part, so concurrent writers of the same target (two Dask workers
deriving the same hand, two threads of one worker) never share a temporary file; the last
``os.replace`` wins, and every writer writes the same content for the same cache key.
"""

from __future__ import annotations

import os
import threading
import uuid
from pathlib import Path


def temp_path(target: str | Path, suffix: str = "") -> Path:
    """A fresh temporary path beside ``target`` (hidden, unique per process, thread and
    call), ending in ``.tmp`` + ``suffix`` (e.g. ".npz" for writers that add an extension)."""
    target = Path(target)
    token = f"{os.getpid()}.{threading.get_ident()}.{uuid.uuid4().hex[:8]}"
    return target.with_name(f".{target.name}.{token}.tmp{suffix}")


def atomic_write_bytes(target: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically (parent folders created); returns ``target``."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(target)
    try:
        with tmp.open("wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(target: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``target`` atomically; returns ``target``."""
    return atomic_write_bytes(target, text.encode("utf-8"))
