"""Checks of plain arguments shared by the public functions (integers, seeds)."""

from __future__ import annotations

import numbers

from .errors import InvalidParameterError


def require_int(
    name: str, value: object, minimum: int | None = None, maximum: int | None = None
) -> int:
    """``value`` as an int when it is an integer (Python or numpy; not a bool, not a float
    such as 3.0) within ``[minimum, maximum]``, else InvalidParameterError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InvalidParameterError(
            f"{name} must be an integer, got {value!r} ({type(value).__name__})"
        )
    number = int(value)
    if (minimum is not None and number < minimum) or (maximum is not None and number > maximum):
        bounds = (
            f">= {minimum}"
            if maximum is None
            else f"<= {maximum}"
            if minimum is None
            else f"from {minimum} to {maximum}"
        )
        raise InvalidParameterError(f"{name} must be an integer {bounds}, got {number}")
    return number


def require_seed(value: object) -> int:
    """A random seed: an integer from 0 to 2**32 - 1 (what numpy's generators take)."""
    return require_int("seed", value, 0, 2**32 - 1)
