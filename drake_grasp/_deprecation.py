"""Old attribute names kept working after a rename: a read-only property that warns.

Issue 11 gave the centre of mass one name in code, ``com`` (Drake's: ``CalcCenterOfMass``,
``p_BoBcm``); the fields that said ``cog`` keep their old names as :func:`renamed` properties.
Their JSON keys did not change (each ``to_dict`` says so where it writes them).
"""

from __future__ import annotations

import warnings
from typing import Any


def renamed(old: str, new: str) -> property:
    """A property ``old`` that returns the attribute ``new`` with a DeprecationWarning."""

    def get(self: Any) -> Any:
        warnings.warn(
            f"{type(self).__name__}.{old} is deprecated: use {new}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(self, new)

    return property(get, doc=f"The old name of ``{new}`` (deprecated).")


def moved_to(module: str, names: tuple[str, ...], target: str) -> Any:
    """A module ``__getattr__`` for ``module`` (its ``__name__``) that resolves each of
    ``names``, which moved to the module ``target`` (absolute name), from there with a
    DeprecationWarning, and raises AttributeError for anything else."""

    def resolve(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        import importlib

        warnings.warn(
            f"{module}.{name} moved to {target} (the command line)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(target), name)

    return resolve
