"""The hand-description cache: on disk under ``$DRAKE_GRASP_CACHE`` (default
``~/.cache/drake_grasp``), keyed by the model file's content, the override and the algorithm
version, and in memory.

An entry is data only, never code: one ``.npz`` file read with ``allow_pickle=False`` whose
arrays are the description's numpy arrays and whose ``__meta__`` entry is UTF-8 JSON of
everything else, with the dataclasses named from a fixed list (:data:`_CLASSES`). Anyone who
can write the cache directory (a shared ``DRAKE_GRASP_CACHE``) can at worst make a wrong or
unreadable entry, not run code: a pickle is never loaded. An entry that does not read back as
a consistent :class:`HandDescription` for its key (truncated, corrupt, from another version,
edited) is logged, deleted and recomputed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..parameters import HandParameters
from .description import Finger, FingerWorkspace, HandDescription, PadFace
from .model_facts import JointCoupling, JointSpring, LoopClosure, ModelFacts

logger = logging.getLogger(__name__)

_memory_cache: dict[str, Any] = {}

#: The format tag of a cache entry; bump when the encoding changes.
CACHE_FORMAT = "drake_grasp.HandCache/1"
#: The only classes an entry may name (what a HandDescription is made of).
_CLASSES: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        HandDescription,
        Finger,
        FingerWorkspace,
        PadFace,
        HandParameters,
        ModelFacts,
        JointCoupling,
        LoopClosure,
        JointSpring,
    )
}


class CacheEntryError(ValueError):
    """A cache entry that does not decode (internal: the entry is deleted and recomputed)."""


def cache_dir() -> Path:
    """The drake_grasp cache directory: ``$DRAKE_GRASP_CACHE`` or ``~/.cache/drake_grasp``."""
    return Path(os.environ.get("DRAKE_GRASP_CACHE", Path.home() / ".cache" / "drake_grasp"))


def drake_version() -> str:
    try:
        from importlib.metadata import version

        return version("drake")
    except Exception:
        return "unknown"


def cache_file(key: str) -> Path:
    """The entry of ``key`` (see the module docstring)."""
    return cache_dir() / "hands" / f"{key}.npz"


def encode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    """``value`` as JSON-ready data, its numpy arrays moved to ``arrays`` (named ``a<k>``)
    and referenced by name. Raises TypeError for a type an entry cannot hold."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"cannot cache an array of dtype {value.dtype}")
        name = f"a{len(arrays)}"
        arrays[name] = value
        return {"__array__": name}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        name = type(value).__name__
        if _CLASSES.get(name) is not type(value):
            raise TypeError(f"cannot cache a {type(value).__qualname__}")
        return {
            "__class__": name,
            "fields": {
                f.name: encode(getattr(value, f.name), arrays) for f in dataclasses.fields(value)
            },
        }
    if isinstance(value, tuple):
        return {"__tuple__": [encode(v, arrays) for v in value]}
    if isinstance(value, list):
        return [encode(v, arrays) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError("cannot cache a dict with non-string keys")
        return {"__dict__": {k: encode(v, arrays) for k, v in value.items()}}
    if isinstance(value, Path):
        return {"__path__": str(value)}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot cache a {type(value).__qualname__}")


def decode(data: Any, arrays: dict[str, np.ndarray]) -> Any:
    """The inverse of :func:`encode`. Raises CacheEntryError for anything it did not write
    (an unknown class or tag, missing or extra dataclass fields, a missing array)."""
    if isinstance(data, list):
        return [decode(v, arrays) for v in data]
    if not isinstance(data, dict):
        if data is None or isinstance(data, (bool, int, float, str)):
            return data
        raise CacheEntryError(f"unexpected {type(data).__name__}")
    if set(data) == {"__array__"}:
        if data["__array__"] not in arrays:
            raise CacheEntryError(f"missing array {data['__array__']!r}")
        return arrays[data["__array__"]]
    if set(data) == {"__tuple__"} and isinstance(data["__tuple__"], list):
        return tuple(decode(v, arrays) for v in data["__tuple__"])
    if set(data) == {"__dict__"} and isinstance(data["__dict__"], dict):
        return {k: decode(v, arrays) for k, v in data["__dict__"].items()}
    if set(data) == {"__path__"} and isinstance(data["__path__"], str):
        return Path(data["__path__"])
    if set(data) == {"__class__", "fields"} and isinstance(data["fields"], dict):
        cls = _CLASSES.get(data["__class__"])
        if cls is None:
            raise CacheEntryError(f"unknown class {data['__class__']!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        if set(data["fields"]) != names:
            raise CacheEntryError(
                f"{cls.__name__} fields differ: {sorted(set(data['fields']) ^ names)}"
            )
        try:
            return cls(**{k: decode(v, arrays) for k, v in data["fields"].items()})
        except (TypeError, ValueError) as error:  # the class's own validation
            raise CacheEntryError(f"{cls.__name__}: {error}") from error
    raise CacheEntryError(f"unknown entry {sorted(data)[:3]}")


def _check_consistent(hand: Any) -> None:
    """Raise CacheEntryError unless ``hand`` is a HandDescription whose arrays agree with its
    joints and fingers."""
    if not isinstance(hand, HandDescription):
        raise CacheEntryError(f"holds a {type(hand).__name__}, not a HandDescription")
    nj = len(hand.joint_names)
    for name in (
        "joint_lower",
        "joint_upper",
        "effort_limits",
        "damping",
        "rest_posture",
        "relaxed_posture",
    ):
        value = getattr(hand, name)
        if not isinstance(value, np.ndarray) or value.shape != (nj,):
            raise CacheEntryError(f"{name} does not have one value per joint")
    if set(hand.workspaces) != set(hand.finger_names) or not hand.fingers:
        raise CacheEntryError("the finger workspaces do not match the fingers")
    if not isinstance(hand.X_palm_frame, np.ndarray) or hand.X_palm_frame.shape != (4, 4):
        raise CacheEntryError("X_palm_frame is not a 4x4 matrix")


def _discard(file: Path, reason: str) -> None:
    logger.warning(
        "discarding the unreadable hand cache entry %s (%s); it is recomputed", file, reason
    )
    with contextlib.suppress(OSError):
        file.unlink()


def read_cache(key: str) -> HandDescription | None:
    """The cached description of ``key``, or None when there is none or it is unusable (then
    the entry is logged and deleted, so it is recomputed once, not an error on every run)."""
    file = cache_file(key)
    if not file.is_file():
        return None
    try:
        with np.load(file, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        meta = json.loads(bytes(arrays.pop("__meta__")).decode("utf-8"))
        if not isinstance(meta, dict) or meta.get("format") != CACHE_FORMAT:
            raise CacheEntryError("not a drake_grasp hand cache entry of this version")
        if meta.get("key") != key:
            raise CacheEntryError("it was written for another key")
        hand = decode(meta.get("value"), arrays)
        _check_consistent(hand)
    except Exception as error:  # any failure to read is a bad entry
        _discard(file, f"{type(error).__name__}: {error}")
        return None
    return hand


def write_cache(key: str, hand: HandDescription) -> None:
    """Store ``hand`` under ``key`` (atomically; a failure is logged, not raised)."""
    from .._files import atomic_write

    file = cache_file(key)
    try:
        arrays: dict[str, np.ndarray] = {}
        meta = {"format": CACHE_FORMAT, "key": key, "value": encode(hand, arrays)}
        arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        file.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(file, buffer.getvalue())
    except (OSError, TypeError) as exc:
        logger.warning("could not write the hand cache %s: %s", file, exc)
