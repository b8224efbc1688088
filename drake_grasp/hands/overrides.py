"""The optional hand override (a dict or ``<model stem>.hand.toml``) that fixes what the
automatic analysis gets wrong."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HandModelError

OVERRIDE_KEYS = {
    "palm",
    "thumb",
    "fingers",
    "ignore_bodies",
    "names",
    "palm_normal",
    "forward_axis",
    "tips",
}


def read_overrides(model: Path, overrides: dict | str | os.PathLike | None) -> tuple[dict, str]:
    if overrides is None:
        side = model.with_suffix(".hand.toml")
        if not side.exists():
            return {}, ""
        overrides = side
    if isinstance(overrides, (str, os.PathLike)):
        override_path = Path(overrides)
        try:
            data = tomllib.loads(override_path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise HandModelError(f"cannot read the hand override {override_path}: {exc}") from exc
        source = str(override_path)
    elif isinstance(overrides, dict):
        data, source = dict(overrides), "dict"
    else:
        raise HandModelError(
            f"overrides must be a dict or a TOML file path, got {type(overrides).__name__}"
        )
    unknown = set(data) - OVERRIDE_KEYS
    if unknown:
        raise HandModelError(
            f"unknown hand override key(s) {sorted(unknown)}; valid keys: {sorted(OVERRIDE_KEYS)}"
        )
    return data, source


def unit_vector(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-9:
        raise HandModelError(f"override {what} must be a non-zero 3-vector, got {v!r}")
    return a / np.linalg.norm(a)
