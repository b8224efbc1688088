"""drake_grasp: grasp planning for multi-fingered hands.

Part A of the method (METHOD.md), the contact pipeline::

    import drake_grasp as dg
    plan = dg.plan_contacts(dg.bundled_object("mug"), n_fingers=3)
    print(plan.report.summary())
    best = plan.best            # a ContactGrasp: points, normals, fingers, every index

Part B, refinement on a Drake hand-plus-object plant::

    planner = dg.GraspPlanner("models/sdf/human_hand.sdf")
    result = planner.plan(dg.bundled_object("mug"), n_fingers=3, num_grasps=5)
    grasp = result.best         # a RefinedGrasp: joint_positions, X_W_palm, forces, indices

Stages, one module each: :mod:`~drake_grasp.objects`, :mod:`~drake_grasp.regions`,
:mod:`~drake_grasp.candidates`, :mod:`~drake_grasp.feasibility`, :mod:`~drake_grasp.quality`,
:mod:`~drake_grasp.ranking`, tied together by :mod:`~drake_grasp.pipeline`.
"""

from __future__ import annotations

from pathlib import Path

from ._version import __version__
from .errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    DrakeGraspError,
    EmptyMeshError,
    HandModelError,
    InvalidParameterError,
    MeshUnitsError,
    NonFiniteMeshError,
    ObjectFileNotFoundError,
    ObjectLoadError,
    OutputPathError,
    ResultFileError,
)
from .hands import Finger, HandDescription, load_hand
from .objects import GraspObject, load_object
from .parameters import FINGER_NAMES, HandParameters, PipelineParameters
from .pipeline import ContactPlan, ContactPlanner, PlanReport, plan_contacts
from .planner import GraspPlanner, PlannerConfig, PlanResult, RefinedGrasp
from .plant import HandObjectPlant, build_plant
from .ranking import ContactGrasp
from .refine import HandIK, IKParameters, IKResult
from .regions import CurvatureClass, RegionSet
from .viewer import show
from .wrench import (
    DisturbanceSet,
    WrenchResult,
    disturbance_set,
    gravity_load_cases,
    held_load_set,
    joint_torques,
    optimize_contact_forces,
    wrench_margin,
)

_DATA = Path(__file__).resolve().parent / "data"


def bundled_hand(name: str = "human_hand") -> Path:
    """Path of a hand model shipped with the package (``human_hand``, ``four_finger_hand``,
    ``three_finger_hand``, ``two_finger_pinch``)."""
    folder = Path(__file__).resolve().parent / "models" / "sdf"
    path = folder / f"{name}.sdf"
    if not path.exists():
        available = sorted(p.stem for p in folder.glob("*.sdf"))
        raise InvalidParameterError(f"no bundled hand {name!r}; available: {available}")
    return path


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
    "DisconnectedMeshError",
    "DisturbanceSet",
    "DrakeGraspError",
    "EmptyMeshError",
    "Finger",
    "GraspObject",
    "GraspPlanner",
    "HandDescription",
    "HandIK",
    "HandModelError",
    "HandObjectPlant",
    "HandParameters",
    "IKParameters",
    "IKResult",
    "InvalidParameterError",
    "MeshUnitsError",
    "NonFiniteMeshError",
    "ObjectFileNotFoundError",
    "ObjectLoadError",
    "OutputPathError",
    "PipelineParameters",
    "PlanReport",
    "PlanResult",
    "PlannerConfig",
    "RefinedGrasp",
    "RegionSet",
    "ResultFileError",
    "WrenchResult",
    "__version__",
    "build_plant",
    "bundled_hand",
    "bundled_object",
    "disturbance_set",
    "gravity_load_cases",
    "held_load_set",
    "joint_torques",
    "load_hand",
    "load_object",
    "optimize_contact_forces",
    "plan_contacts",
    "show",
    "wrench_margin",
]
