"""Errors raised by drake_grasp.

Every error says what was wrong with the input and what to do about it. They all derive from
:class:`DrakeGraspError`, so a pipeline can catch one type; each also derives from the builtin
exception a Python user would expect (``FileNotFoundError``, ``ValueError``, ...).
"""

from __future__ import annotations


class DrakeGraspError(Exception):
    """Base class of every error drake_grasp raises on purpose."""


class ObjectFileNotFoundError(DrakeGraspError, FileNotFoundError):
    """The object file does not exist."""


class ObjectLoadError(DrakeGraspError, ValueError):
    """The object file exists but cannot be read as a triangle mesh."""


class EmptyMeshError(DrakeGraspError, ValueError):
    """The mesh has no vertices or no faces."""


class NonFiniteMeshError(DrakeGraspError, ValueError):
    """The mesh has NaN or infinite vertex coordinates."""


class DegenerateMeshError(DrakeGraspError, ValueError):
    """Every face of the mesh is degenerate (zero area), or what is left cannot be grasped."""


class DisconnectedMeshError(DrakeGraspError, ValueError):
    """The mesh holds several separate bodies, not one rigid object."""


class MeshUnitsError(DrakeGraspError, ValueError):
    """The mesh's size says it is not in metres (e.g. millimetres)."""


class InvalidParameterError(DrakeGraspError, ValueError):
    """A parameter is out of its valid range (finger count, radius, density, CoG, ...)."""


class HandModelError(DrakeGraspError, ValueError):
    """A hand model cannot be read or does not describe a usable hand."""


class OutputPathError(DrakeGraspError, OSError):
    """An output file cannot be written where asked (missing or read-only directory, a path
    that is a directory or a device); raised before any planning starts."""


class ResultFileError(InvalidParameterError):
    """A plan-result or verification file is not valid: unreadable, not JSON, or a field is
    missing, of the wrong type or shape, or not finite (the message names the field)."""
