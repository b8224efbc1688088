"""The schema of the result files: what :meth:`drake_grasp.planner.PlanResult.load` and
:func:`drake_grasp.simulate.load_verifications` accept (and their readers of JSON text,
``PlanResult.from_json`` and ``simulate.verifications_from_json``).

A file is validated whole before any of it is used (pydantic models, strict types: a string
is not a number, a bool is not an integer): every required key present, every number finite
where it is a pose, a joint position, a contact or a force (these reach Drake), every array
of the right shape for the grasp's finger and joint counts, a grasp's ``q`` equal to its root
pose (unit quaternion w, x, y, z, then the position) followed by its joint positions, its poses
rigid transforms. A file that is not so raises :class:`~drake_grasp.errors.ResultFileError`
naming the first field that is wrong (``grasps.0.joint_positions.3: ...``). Keys the schema
does not know are ignored, so newer files with added fields still load.

Frames and notation as in :class:`~drake_grasp.planner.RefinedGrasp`: ``X_W_root`` is the
pose of the hand's root body in the object's mesh frame W, a 4x4 homogeneous matrix.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic.types import FiniteFloat, NonNegativeInt

from .errors import ResultFileError

#: Tolerances of the consistency checks: q's joints and position against the grasp's fields
#: (the same floats written twice), the quaternion's norm and the rotation's orthonormality.
Q_TOLERANCE = 1e-9
ROTATION_TOLERANCE = 1e-6

Vec3 = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]
Row4 = Annotated[list[FiniteFloat], Field(min_length=4, max_length=4)]
Matrix4 = Annotated[list[Row4], Field(min_length=4, max_length=4)]
Matrix3 = Annotated[list[Vec3], Field(min_length=3, max_length=3)]
#: A report number (an index, a time): may be inf or NaN (e.g. no clearance measured).
Number = float
Names = list[str]


class _Model(BaseModel):
    model_config = ConfigDict(strict=True, extra="ignore", frozen=True)


class ContactSchema(_Model):
    """``RefinedGrasp.contact``: the contact-pipeline candidate (:class:`ContactGrasp`)."""

    rank: NonNegativeInt
    fingers: Names
    points: list[Vec3]
    normals: list[Vec3]
    region_ids: list[int]
    curvature_classes: Names
    distribution: Number
    extension: Number
    curvature: Number
    isotropy: Number
    epsilon: Number
    palm_direction: Vec3
    # The keys keep their names from before issue 11 (ContactGrasp.com_distance, through_com):
    # old and new files read the same.
    cog_distance: Number
    candidate_index: int
    through_cog: bool
    # A point cloud's contacts on assumed surface (issue 16); absent in older files.
    assumed: list[bool] = []


class GraspSchema(_Model):
    """One :class:`~drake_grasp.planner.RefinedGrasp`."""

    rank: NonNegativeInt
    fingers: Annotated[Names, Field(min_length=2)]
    joint_names: Names
    joint_positions: list[FiniteFloat]
    X_W_root: Matrix4
    X_W_palm: Matrix4
    q: list[FiniteFloat]
    contact_points: list[Vec3]
    contact_normals: list[Vec3]
    sphere_centers: list[Vec3]
    contact_residuals: list[Number]
    pad_angles_deg: list[Number]
    max_penetration: Number
    min_clearance: Number
    forces: list[Vec3]
    load_labels: Names
    load_forces: list[list[Vec3]]
    squeeze_forces: list[Vec3] | None = None  # older files have none
    max_normal_force: Number
    finger_max_normal_force: list[Number]
    wrench_margin: Number
    joint_torques: list[Number]
    torque_ratio: Number
    epsilon: Number
    manipulability: Number
    joint_limit_index: Number
    score: Number
    contact: ContactSchema
    ik_solver: str
    ik_attempts: int
    seconds: dict[str, Number]
    pregrasp_joint_positions: list[FiniteFloat] | None = None  # older files have none
    approach: list[Matrix4] | None = None
    # The DexGraspBench closing postures (issue 12); older files have none.
    ik_pregrasp_joint_positions: list[FiniteFloat] | None = None
    squeeze_joint_positions: list[FiniteFloat] | None = None
    closing_offsets: list[Annotated[list[Number], Field(min_length=2, max_length=2)]] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> GraspSchema:
        n, nj = len(self.fingers), len(self.joint_names)
        _same_length("joint_positions", self.joint_positions, nj, "joint_names")
        for name in (
            "contact_points",
            "contact_normals",
            "sphere_centers",
            "contact_residuals",
            "pad_angles_deg",
            "forces",
            "finger_max_normal_force",
        ):
            _same_length(name, getattr(self, name), n, "fingers")
        if self.squeeze_forces is not None:
            _same_length("squeeze_forces", self.squeeze_forces, n, "fingers")
        _same_length("load_forces", self.load_forces, len(self.load_labels), "load_labels")
        for k, case in enumerate(self.load_forces):
            _same_length(f"load_forces.{k}", case, n, "fingers")
        _same_length("contact.points", self.contact.points, n, "fingers")
        _same_length("contact.normals", self.contact.normals, n, "fingers")
        for name in ("X_W_root", "X_W_palm"):
            _check_rigid(name, np.asarray(getattr(self, name)))
        _check_q(np.asarray(self.q), np.asarray(self.joint_positions), np.asarray(self.X_W_root))
        if self.pregrasp_joint_positions:  # empty: not computed
            _same_length(
                "pregrasp_joint_positions", self.pregrasp_joint_positions, nj, "joint_names"
            )
        for k, X in enumerate(self.approach or []):
            _check_rigid(f"approach.{k}", np.asarray(X))
        for name in ("ik_pregrasp_joint_positions", "squeeze_joint_positions"):
            if getattr(self, name) is not None:
                _same_length(name, getattr(self, name), nj, "joint_names")
        if self.closing_offsets is not None:
            _same_length("closing_offsets", self.closing_offsets, n, "fingers")
        return self


def _same_length(name: str, value: list, expected: int, of: str) -> None:
    if len(value) != expected:
        raise ValueError(f"{name} has {len(value)} entries, {of} {expected}")


def _check_rigid(name: str, X: np.ndarray) -> None:
    R = X[:3, :3]
    if not np.allclose(X[3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_TOLERANCE):
        raise ValueError(f"{name}: the last row of a pose must be 0 0 0 1")
    if not np.allclose(R.T @ R, np.eye(3), atol=ROTATION_TOLERANCE) or np.linalg.det(R) <= 0:
        raise ValueError(f"{name}: the rotation part is not a rotation matrix")


def _rotation(quaternion: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quaternion
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _check_q(q: np.ndarray, joints: np.ndarray, X_W_root: np.ndarray) -> None:
    """``q`` is (w, x, y, z, p, joints) with the quaternion and p those of ``X_W_root``."""
    if len(q) != 7 + len(joints):
        raise ValueError(
            f"q has {len(q)} entries; a floating hand with {len(joints)} joints "
            f"has {7 + len(joints)} (quaternion, position, joints)"
        )
    if not np.allclose(q[7:], joints, rtol=0, atol=Q_TOLERANCE):
        raise ValueError("q disagrees with joint_positions (its entries after the first 7)")
    quaternion = q[:4]
    if abs(np.linalg.norm(quaternion) - 1.0) > ROTATION_TOLERANCE:
        raise ValueError("q's quaternion (its first 4 entries) is not of unit length")
    if not np.allclose(q[4:7], X_W_root[:3, 3], rtol=0, atol=Q_TOLERANCE):
        raise ValueError("q's position (entries 4..6) disagrees with X_W_root")
    if not np.allclose(_rotation(quaternion), X_W_root[:3, :3], atol=ROTATION_TOLERANCE):
        raise ValueError("q's quaternion disagrees with the rotation of X_W_root")


class ObjectSchema(_Model):
    """``PlanResult.object_info``."""

    name: str
    source: str | None
    mass: Annotated[FiniteFloat, Field(gt=0)]
    com: Vec3
    com_is_override: bool
    inertia: Matrix3
    mass_method: str
    watertight: bool
    extents: Vec3
    mesh_hash: str


class HandSchema(_Model):
    """``PlanResult.hand_info``."""

    model_path: str
    model_name: str
    fingers: Names
    joint_names: Names
    root_body: str
    palm_body: str
    floating_base_joint: str
    parameters: dict[str, Any]


class PlanResultSchema(_Model):
    """A whole plan-result file (``PlanResult.to_json``)."""

    format: Literal["drake_grasp.PlanResult/1"]
    version: str
    n_fingers: Annotated[int, Field(ge=2, le=5)]
    seed: NonNegativeInt
    object: ObjectSchema
    hand: HandSchema
    config: dict[str, Any]
    grasps: list[GraspSchema]
    contact_report: dict[str, Any]
    refinement: dict[str, Any]
    verifications: list[dict[str, Any]] | None = None
    scene: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> PlanResultSchema:
        for k, grasp in enumerate(self.grasps):
            if len(grasp.fingers) != self.n_fingers:
                raise ValueError(
                    f"grasps.{k} has {len(grasp.fingers)} fingers, the plan "
                    f"n_fingers = {self.n_fingers}"
                )
            if grasp.joint_names != self.hand.joint_names:
                raise ValueError(f"grasps.{k}.joint_names differ from hand.joint_names")
        if self.verifications is not None and len(self.verifications) != len(self.grasps):
            raise ValueError(
                f"{len(self.verifications)} verifications for {len(self.grasps)} grasps"
            )
        return self


class VerificationFileSchema(_Model):
    """A verification file (``verifications_to_json``): its format and a list of objects;
    each entry is then read by ``VerificationResult.from_dict`` (its errors are named with the
    entry's index)."""

    format: Literal["drake_grasp.Verification/1"]
    verifications: list[dict[str, Any]]


def _describe(error: ValidationError) -> str:
    """The first error of ``error`` as ``location: message`` (plus how many more)."""
    errors = error.errors(include_url=False)
    first = errors[0]
    location = ".".join(str(part) for part in first["loc"]) or "the document"
    message = first["msg"].removeprefix("Value error, ")
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    return f"{location}: {message}{more}"


def read_document(path: str | Path, what: str, text_reader: str) -> tuple[Any, str]:
    """The JSON document in the file ``path`` and a label for messages (the path). Raises
    ResultFileError for a missing file, a directory, a file that is not UTF-8 text or not JSON,
    and for JSON text given instead of a path (``text_reader`` names the function that parses
    text, for the message: a path is never guessed to be the document itself)."""
    path = Path(path)
    label = str(path)
    try:
        exists = path.exists()
    except (OSError, ValueError):  # a name too long for a path, a NUL byte: no such file
        exists = False
    if not exists:
        if label.lstrip().startswith("{"):
            shown = label if len(label) <= 40 else label[:37] + "..."
            raise ResultFileError(
                f"{what} file not found: {shown!r} looks like JSON text; use "
                f"{text_reader}(text) to read text, this function reads a "
                "file"
            )
        raise ResultFileError(f"{what} file not found: {path}")
    if path.is_dir():
        raise ResultFileError(f"{path} is a directory, not a {what} file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ResultFileError(
            f"{path} is not a {what} file: it is not UTF-8 text (binary data?)"
        ) from error
    except OSError as error:
        raise ResultFileError(f"cannot read {path}: {error.strerror or error}") from error
    return parse_document(text, what, label), label


def parse_document(text: str | bytes, what: str, label: str = "the JSON text") -> Any:
    """The JSON document of ``text``. Raises ResultFileError when it is not JSON (``label``
    names the text in the message)."""
    if not isinstance(text, (str, bytes, bytearray)):
        raise ResultFileError(
            f"{label} is not JSON text: got a {type(text).__name__} (a file is read by load)"
        )
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as error:
        raise ResultFileError(
            f"{label} is not valid JSON ({error}); a {what} file is the JSON drake-grasp wrote"
        ) from error


def check_format(data: Any, expected: str, label: str, what: str) -> None:
    """Raise ResultFileError unless ``data`` is a JSON object whose ``format`` is
    ``expected``."""
    if not isinstance(data, dict):
        kind = "null" if data is None else f"a {type(data).__name__}"
        raise ResultFileError(f"{label} is not a {what}: the document is {kind}, not a JSON object")
    if data.get("format") != expected:
        raise ResultFileError(
            f"{label} is not a {what} (format {data.get('format')!r}, expected {expected!r})"
        )


def validate(schema: type[BaseModel], data: Any, label: str, what: str) -> BaseModel:
    """``data`` validated by ``schema``; ResultFileError naming the field otherwise."""
    if not isinstance(data, dict):
        raise ResultFileError(
            f"{label} is not a {what}: the document is a {type(data).__name__}, not a JSON object"
        )
    try:
        return schema.model_validate(data)
    except ValidationError as error:
        raise ResultFileError(f"{label} is not a valid {what}: {_describe(error)}") from None
