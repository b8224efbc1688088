"""drake_grasp: grasp planning for multi-fingered hands.

The task-level API::

    import drake_grasp as dg
    obj = dg.load_object(dg.bundled_object("mug"))          # or your mesh, with its mass
    planner = dg.GraspPlanner(dg.bundled_hand("human_hand"))  # or your URDF / MJCF / SDFormat
    result = planner.plan(obj, n_fingers=3, num_grasps=5)   # a PlanResult, best grasp first
    verdicts = dg.verify(result)                            # the Drake physics test
    result.to_json("mug.json")                              # grasps with their verdicts
    dg.write_html(result, "mug.html", verification=verdicts)  # standalone Meshcat page
    viewer = dg.show(result)                                # live Meshcat (viewer.meshcat)

Part A of the method alone (contact sets, no hand kinematics): :func:`plan_contacts`.
Everything else lives in the stage modules, one per method stage, whose names are the
pipeline: :mod:`~drake_grasp.objects`, :mod:`~drake_grasp.regions`,
:mod:`~drake_grasp.candidates`, :mod:`~drake_grasp.feasibility`, :mod:`~drake_grasp.quality`,
:mod:`~drake_grasp.ranking` (tied together by :mod:`~drake_grasp.pipeline`), then
:mod:`~drake_grasp.plant`, :mod:`~drake_grasp.ik` (inverse kinematics),
:mod:`~drake_grasp.wrench` (contact forces), :mod:`~drake_grasp.planner`,
:mod:`~drake_grasp.simulate` (verification); :mod:`~drake_grasp.hands` reads hand models,
:mod:`~drake_grasp.viz` draws results and :mod:`~drake_grasp.batch` plans datasets on Dask
(``dg.batch.plan_many``, read back with :func:`load_dataset`).

Names are loaded on first use (``import drake_grasp`` does not import Drake).
"""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import (
    DrakeGraspError,
    HandModelError,
    InvalidParameterError,
    ObjectLoadError,
)

if TYPE_CHECKING:
    from .batch import load_dataset
    from .hands import HandDescription, load_hand
    from .ik import IKParameters
    from .objects import GraspObject, load_object
    from .parameters import PipelineParameters
    from .pipeline import ContactPlan, plan_contacts
    from .planner import GraspPlanner, PlannerParameters, PlanResult, RefinedGrasp
    from .simulate import VerificationParameters, VerificationResult, verify
    from .viz.viewer import GraspViewer, show, write_html

#: The public API: name -> the module that defines it (imported on first use).
_API = {
    "load_object": "objects",
    "GraspObject": "objects",
    "load_hand": "hands",
    "HandDescription": "hands",
    "GraspPlanner": "planner",
    "PlannerParameters": "planner",
    "PlanResult": "planner",
    "RefinedGrasp": "planner",
    # PlannerParameters' old name (before issue 11): the same class, resolved without a
    # warning but left out of __all__ so the API lists one name.
    "PlannerConfig": "planner",
    "PipelineParameters": "parameters",
    "IKParameters": "ik",
    "plan_contacts": "pipeline",
    "ContactPlan": "pipeline",
    "verify": "simulate",
    "VerificationParameters": "simulate",
    "VerificationResult": "simulate",
    "show": "viz.viewer",
    "write_html": "viz.viewer",
    "GraspViewer": "viz.viewer",
    "load_dataset": "batch",
}

#: Names the package exported before the API was narrowed: still resolved, with a
#: DeprecationWarning that says where they live.
_MOVED = {
    "FINGER_NAMES": "parameters",
    "HandParameters": "parameters",
    "ContactPlanner": "pipeline",
    "PlanReport": "pipeline",
    "ContactGrasp": "ranking",
    "CurvatureClass": "regions",
    "RegionSet": "regions",
    "Finger": "hands",
    "HandObjectPlant": "plant",
    "build_plant": "plant",
    "HandIK": "ik",
    "IKResult": "ik",
    "DisturbanceSet": "wrench",
    "WrenchResult": "wrench",
    "disturbance_set": "wrench",
    "gravity_load_cases": "wrench",
    "held_load_set": "wrench",
    "joint_torques": "wrench",
    "optimize_contact_forces": "wrench",
    "wrench_margin": "wrench",
    "DegenerateMeshError": "errors",
    "EmptyMeshError": "errors",
    "MeshUnitsError": "errors",
    "NonFiniteMeshError": "errors",
    "ObjectFileNotFoundError": "errors",
}

_DATA = Path(__file__).resolve().parent / "data"


def __getattr__(name: str) -> Any:
    if name in _API:
        value = getattr(importlib.import_module(f".{_API[name]}", __name__), name)
        globals()[name] = value
        return value
    if name in _MOVED:
        module = f"{__name__}.{_MOVED[name]}"
        warnings.warn(
            f"drake_grasp.{name} is not part of the top-level API any more: import "
            f"it from {module}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(module), name)
    if name in {"viewer", "meshcat_cli", "hand", "batch"}:  # batch: dg.batch.plan_many
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'drake_grasp' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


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
    "ContactPlan",
    "DrakeGraspError",
    "GraspObject",
    "GraspPlanner",
    "GraspViewer",
    "HandDescription",
    "HandModelError",
    "IKParameters",
    "InvalidParameterError",
    "ObjectLoadError",
    "PipelineParameters",
    "PlanResult",
    "PlannerParameters",
    "RefinedGrasp",
    "VerificationParameters",
    "VerificationResult",
    "__version__",
    "bundled_hand",
    "bundled_object",
    "load_dataset",
    "load_hand",
    "load_object",
    "plan_contacts",
    "show",
    "verify",
    "write_html",
]
