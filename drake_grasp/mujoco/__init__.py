"""A second judge: the DexGraspBench grasp test in MuJoCo (optional: ``pip install
'drake_grasp[mujoco]'``).

    from drake_grasp.mujoco import MujocoParameters, verify_mujoco
    results = verify_mujoco(plan)                               # the benchmark's main settings
    paper = verify_mujoco(plan, params=MujocoParameters.bodex_paper())

:mod:`.model` builds the MuJoCo scene (the hand from its own MJCF or URDF file, an SDFormat hand
converted to an MJCF twin), :mod:`.protocol` runs the protocol, :mod:`.export` writes plans in
DexGraspBench's input format. Importing this package does not import ``mujoco``; running a
verification without it raises :class:`MissingDependencyError`, which names the install command.
"""

import warnings
from typing import Any

from .model import MissingDependencyError, hand_source, mjcf_twin, require_mujoco
from .protocol import (
    BENCHMARK_DIRECTIONS,
    MujocoParameters,
    closing_configurations,
    verify_mujoco,
    verify_mujoco_grasp,
)

__all__ = [
    "BENCHMARK_DIRECTIONS",
    "MissingDependencyError",
    "MujocoParameters",
    "closing_configurations",
    "hand_source",
    "mjcf_twin",
    "require_mujoco",
    "verify_mujoco",
    "verify_mujoco_grasp",
]


def __getattr__(name: str) -> Any:
    if name == "mujoco_parameters_from_args":  # the command line's, since issue 11
        warnings.warn(
            "drake_grasp.mujoco.mujoco_parameters_from_args moved to "
            "drake_grasp.cli_verify (the command line)",
            DeprecationWarning,
            stacklevel=2,
        )
        from ..cli_verify import mujoco_parameters_from_args

        return mujoco_parameters_from_args
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
