"""The hand-description cache: on disk under ``$DRAKE_GRASP_CACHE`` (default
``~/.cache/drake_grasp``), keyed by the model file's content, the override and the algorithm
version, and in memory."""

from __future__ import annotations

import logging
import os
import pickle
from pathlib import Path
from typing import Any

from .._atomic import atomic_write_bytes
from .description import HandDescription

logger = logging.getLogger(__name__)

_memory_cache: dict[str, Any] = {}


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
    return cache_dir() / "hands" / f"{key}.pkl"


def read_cache(key: str) -> HandDescription | None:
    file = cache_file(key)
    if not file.exists():
        return None
    try:
        with file.open("rb") as stream:
            hand = pickle.load(stream)
        return hand if isinstance(hand, HandDescription) else None
    except Exception:
        return None


def write_cache(key: str, hand: HandDescription) -> None:
    file = cache_file(key)
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        # Atomic (temporary file + rename, unique per process and thread): Dask workers
        # deriving the same hand at once each write a whole file, and readers never see half.
        atomic_write_bytes(file, pickle.dumps(hand, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError as exc:
        logger.warning("could not write the hand cache %s: %s", file, exc)


