"""drake_grasp: grasp planning for multi-fingered hands.

Part A of the method (METHOD.md), the contact pipeline::

    import drake_grasp as dg
    plan = dg.plan_contacts(dg.bundled_object("mug"), n_fingers=3)
    print(plan.report.summary())
    best = plan.best            # a ContactGrasp: points, normals, fingers, every index

Stages, one module each: :mod:`~drake_grasp.objects`, :mod:`~drake_grasp.regions`,
:mod:`~drake_grasp.candidates`, :mod:`~drake_grasp.feasibility`, :mod:`~drake_grasp.quality`,
:mod:`~drake_grasp.ranking`, tied together by :mod:`~drake_grasp.pipeline`.
"""

from __future__ import annotations

from pathlib import Path

from .errors import (
    DegenerateMeshError,
    DrakeGraspError,
    EmptyMeshError,
    HandModelError,
    InvalidParameterError,
    MeshUnitsError,
    NonFiniteMeshError,
    ObjectFileNotFoundError,
    ObjectLoadError,
)
from .objects import GraspObject, load_object
from .parameters import FINGER_NAMES, HandParameters, PipelineParameters
from .pipeline import ContactPlan, ContactPlanner, PlanReport, plan_contacts
from .ranking import ContactGrasp
from .regions import CurvatureClass, RegionSet

__version__ = "0.1.0"

_DATA = Path(__file__).resolve().parent / "data"


def bundled_object(name: str = "mug") -> Path:
    """Path of an object mesh shipped with the package (``"mug"``)."""
    path = _DATA / f"{name}.obj"
    if not path.exists():
        available = sorted(p.stem for p in _DATA.glob("*.obj"))
        raise InvalidParameterError(f"no bundled object {name!r}; available: {available}")
    return path


__all__ = [
    "FINGER_NAMES",
    "ContactGrasp",
    "ContactPlan",
    "ContactPlanner",
    "CurvatureClass",
    "DegenerateMeshError",
    "DrakeGraspError",
    "EmptyMeshError",
    "GraspObject",
    "HandModelError",
    "HandParameters",
    "InvalidParameterError",
    "MeshUnitsError",
    "NonFiniteMeshError",
    "ObjectFileNotFoundError",
    "ObjectLoadError",
    "PipelineParameters",
    "PlanReport",
    "RegionSet",
    "bundled_object",
    "load_object",
    "plan_contacts",
]
