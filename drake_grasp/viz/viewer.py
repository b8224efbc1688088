"""Meshcat inspection of what the planner did (METHOD part B, "Meshcat"), live or as one
standalone HTML file.

    import drake_grasp as dg
    result = dg.GraspPlanner(hand_path).plan(dg.bundled_object("mug"), n_fingers=3)
    meshcat = dg.show(result)              # a live Meshcat on localhost; prints nothing
    dg.viewer.write_html(result, "view.html")   # the same scene as an offline page

What is drawn (Drake's own :class:`pydrake.geometry.Meshcat`; every path below
``/drake_grasp``, see :data:`ROOT`):

* ``object/mesh``: the true object mesh (orange, :data:`OBJECT_COLOR`); ``object/convex_pieces``
  its convex pieces (hidden, toggle them in the scene tree or with the live button);
  ``object/cog``: the centre of mass and the gravity arrow (the path keeps its first name,
  which users' scripts toggle).
* ``object/regions/<class> (<colour>)``: the grasping regions R_G coloured by curvature class
  (the path names are the legend); ``object/patches/...``: all patches R_C (hidden).
* ``object/candidates/n<n>/<status> (<colour>)/{thumb,fingers}``: every candidate's contacts as
  points (thumbs larger and darker), the feasible ones apart from those rejected by each test
  (the rejecting test is derived again with
  :func:`~drake_grasp.feasibility.aperture_test` and :func:`~drake_grasp.feasibility.spacing_test`;
  the palm test rejected the rest).
* ``object/grasps/n<n>/g<rank>/``: per refined grasp its contact points, normals, friction cones
  (half-angle atan mu, opening outwards), contact forces as arrows ending at the contacts with
  length proportional to the force (one scale for all grasps, in the overlay), the grasp axis
  (thumb to the opposed contacts' centroid, the "force line").
* ``hand``: the hand posed by a :class:`~pydrake.geometry.MeshcatVisualizer` from a plant of the
  hand (the same parse and floating joint as :func:`drake_grasp.plant.build_plant`, so a
  :attr:`RefinedGrasp.q <drake_grasp.planner.RefinedGrasp.q>` applies unchanged), recoloured
  violet (:data:`HAND_COLOR`; ``hand_color=None`` keeps the model's colours).

Browsing: the ranked grasps of every finger count given form a list of *states* (a finger count
with no grasp is one state, showing its candidates and why it failed). Live, the control panel
has sliders "fingers n" and "grasp rank", buttons to step, to play the selected grasp's
verification run, to toggle pieces, regions and candidates, and an information button whose
label holds the selected grasp's indices (score, epsilon, margin, verification outcome); the
polling loop is :meth:`GraspViewer.poll` (:func:`serve` runs it until Ctrl-C). A static page
cannot call Python, so :func:`write_html` records the states as frames of a MeshcatAnimation
(state k is shown from ``k * STATE_SECONDS``; visibility switched with the "visible" property),
followed by every recorded verification trajectory, and adds a text overlay with the legend and
the states' numbers that follows the page's animation time (the "Animations" folder of the
control panel scrubs and plays it).

Where the regions and candidates come from: a :class:`~drake_grasp.planner.PlanResult` holds
only the contact pipeline's report. Pass the :class:`~drake_grasp.pipeline.ContactPlan`
(``contact_plan=`` or ``plans={n: (result, contact_plan)}``); otherwise the contact pipeline is
re-run, deterministically, from ``result.object_info["source"]`` when it is a file, with the
result's hand parameters, pipeline configuration and seed (its candidate count is checked
against the report; a mismatch is noted in :attr:`GraspViewer.notes`). Without either, only the
object (``obj=``) and the grasps are drawn.

Verification results (from the physics-verification module) are duck-typed: a list aligned with
``result.grasps`` (or a dict n -> list), each item with ``.directions`` (and optionally
``.passed``), each direction with ``.times`` (T,), ``.object_poses`` ((T, 4, 4) matrices,
RigidTransforms, or (T, 7) rows of position + quaternion w, x, y, z, or Drake's free-body order
quaternion then position), ``.hand_q`` ((T, m): the hand plant's positions, m = the hand's
joints only, or the free-object simulation plant's positions with the object's 7 last),
``.passed``, ``.reason`` and optionally ``.name``/``.label``/``.direction``.
"""

from __future__ import annotations

import contextlib
import html as html_lib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write
from ..errors import InvalidParameterError
from ..feasibility import aperture_test, pad_test, scene_test, spacing_test
from ..hands import HandDescription, add_hand_to_plant, load_hand
from ..objects import GraspObject, load_object
from ..parameters import HandParameters
from ..pipeline import ContactPlan, ContactPlanner
from ..planner import PlanResult, RefinedGrasp
from ..regions import CurvatureClass

#: Meshcat path under which everything is drawn.
ROOT = "/drake_grasp"
OBJECT_PATH = f"{ROOT}/object"
HAND_PREFIX = f"{ROOT}/hand"
HAND_PATH = HAND_PREFIX

#: RGBA of the object mesh (orange) and of the hand (violet); distinctive on purpose so a
#: screenshot can be checked by colour.
OBJECT_COLOR = (1.0, 0.55, 0.05, 1.0)
HAND_COLOR = (0.55, 0.2, 0.85, 1.0)

#: Curvature class -> (colour name, RGBA) of its grasping regions.
CLASS_COLORS: dict[CurvatureClass, tuple[str, tuple[float, float, float, float]]] = {
    CurvatureClass.PLANAR: ("blue", (0.2, 0.4, 0.95, 1.0)),
    CurvatureClass.CONVEX: ("green", (0.15, 0.75, 0.3, 1.0)),
    CurvatureClass.CONCAVE: ("yellow", (0.95, 0.85, 0.15, 1.0)),
    CurvatureClass.CONVEX_ANGULAR: ("red", (0.9, 0.12, 0.12, 1.0)),
    CurvatureClass.CONCAVE_ANGULAR: ("cyan", (0.1, 0.8, 0.85, 1.0)),
}

#: Candidate status -> (colour name, RGBA of fingers, RGBA of thumbs).
CANDIDATE_COLORS: dict[str, tuple[str, tuple[float, ...], tuple[float, ...]]] = {
    "feasible": ("green", (0.2, 0.85, 0.25, 1.0), (0.0, 0.4, 0.05, 1.0)),
    "aperture": ("red", (0.95, 0.25, 0.25, 1.0), (0.55, 0.0, 0.0, 1.0)),
    "spacing": ("yellow", (1.0, 0.85, 0.2, 1.0), (0.6, 0.45, 0.0, 1.0)),
    "pads": ("orange", (1.0, 0.55, 0.1, 1.0), (0.6, 0.3, 0.0, 1.0)),
    "scene": ("brown", (0.6, 0.4, 0.2, 1.0), (0.35, 0.2, 0.05, 1.0)),
    "palm": ("blue", (0.3, 0.6, 1.0, 1.0), (0.0, 0.2, 0.6, 1.0)),
}
THUMB_CONTACT_COLOR = (1.0, 0.1, 0.6, 1.0)
FINGER_CONTACT_COLOR = (0.1, 0.9, 1.0, 1.0)
FORCE_COLOR = (0.9, 0.05, 0.05, 1.0)
NORMAL_COLOR = (0.1, 0.1, 0.1, 1.0)
CONE_COLOR = (0.2, 0.9, 0.9, 0.25)
AXIS_COLOR = (0.1, 0.1, 0.6, 1.0)
COM_COLOR = (0.05, 0.05, 0.05, 1.0)
#: The table and obstacles (translucent wood) and the palm's approach path.
SCENE_PATH = f"{ROOT}/scene"
SCENE_COLOR = (0.55, 0.4, 0.25, 0.5)
APPROACH_COLOR = (0.0, 0.6, 0.2, 1.0)

#: Seconds each browse state holds in the recorded animation of a static page.
STATE_SECONDS = 1.0
#: Frames per second of the recorded animation.
ANIMATION_FPS = 30.0

_SLIDER_N = "fingers n"
_SLIDER_RANK = "grasp rank"
_BUTTON_PREV = "previous grasp"
_BUTTON_NEXT = "next grasp"
_BUTTON_PLAY = "play verification"
_BUTTON_PIECES = "toggle convex pieces"
_BUTTON_REGIONS = "toggle regions"
_BUTTON_CANDIDATES = "toggle candidates"


@dataclass
class BrowseState:
    """One state of the browser: a finger count and one of its refined grasps (None when that
    finger count has no grasp; ``message`` then says why)."""

    n_fingers: int
    rank: int | None
    grasp: RefinedGrasp | None
    result: PlanResult
    verification: Any = None
    message: str = ""

    @property
    def path(self) -> str | None:
        """Meshcat path of the grasp's overlays."""
        return None if self.rank is None else f"{OBJECT_PATH}/grasps/n{self.n_fingers}/g{self.rank}"

    def label(self) -> str:
        """One line with the state's numbers."""
        if self.grasp is None:
            return f"n={self.n_fingers}: no grasp. {self.message}"
        g = self.grasp
        text = (
            f"n={self.n_fingers} #{self.rank}: score {g.score:.3f}, epsilon {g.epsilon:.4f}, "
            f"margin {g.wrench_margin:.2f}, max force {g.max_normal_force:.2f} N, "
            f"contact rank {g.contact.rank}"
        )
        outcome = verification_outcome(self.verification)
        if outcome:
            text += f", verification {outcome}"
        return text


@dataclass
class _Segment:
    start: float
    end: float
    label: str


@dataclass
class GraspViewer:
    """The scene of one or more plan results in a Meshcat, and the browsing logic.

    Build it with :func:`show` (or directly with the same arguments). Attributes after
    construction: ``meshcat``, ``states`` (list of :class:`BrowseState`), ``selected`` (index
    into ``states``), ``notes`` (what could not be drawn and why), ``force_scale`` (m per N).
    """

    meshcat: Any
    states: list[BrowseState]
    obj: GraspObject
    hand: HandDescription
    contact_plans: dict[int, ContactPlan | None]
    hand_color: tuple[float, float, float, float] | None = HAND_COLOR
    notes: list[str] = field(default_factory=list)
    selected: int = 0
    force_scale: float = 0.0
    show_candidates: bool = True
    show_regions: bool = True
    show_pieces: bool = False
    _diagram: Any = None
    _context: Any = None
    _plant: Any = None
    _plant_context: Any = None
    _hand_geometry_paths: list[str] = field(default_factory=list)
    _clicks: dict[str, int] = field(default_factory=dict)
    _slider_values: dict[str, float] = field(default_factory=dict)
    _info_button: str | None = None
    _segments: list[_Segment] = field(default_factory=list)

    # ----------------------------------------------------------------------------- building
    def build(self) -> GraspViewer:
        """Draw everything and select the first state (called by :func:`show`)."""
        self._build_hand_system()
        self._draw_object()
        self._draw_scene()
        self._draw_regions()
        for n, plan in self.contact_plans.items():
            if plan is not None:
                self._draw_candidates(n, plan)
        self._compute_force_scale()
        for state in self.states:
            if state.grasp is not None:
                self._draw_grasp(state)
        self._set_camera()
        self.select(0)
        return self

    def _build_hand_system(self) -> None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        add_hand_to_plant(
            plant, self.hand.parse_path, self.hand.model_facts, model_path=self.hand.model_path
        )
        if self.hand_color is not None:
            self._recolor_hand(plant, scene_graph)
        plant.Finalize()
        params = MeshcatVisualizerParams(prefix=HAND_PREFIX, publish_period=1.0 / ANIMATION_FPS)
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, self.meshcat, params)
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant = plant
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        inspector = scene_graph.model_inspector()
        paths = []
        for gid in inspector.GetAllGeometryIds(Role.kIllustration):
            frame = inspector.GetName(inspector.GetFrameId(gid)).replace("::", "/")
            name = inspector.GetName(gid).replace("::", "/")
            paths.append(f"{HAND_PATH}/{frame}/{name}")
        self._hand_geometry_paths = paths
        self._diagram.ForcedPublish(self._context)  # sends the geometry

    def _recolor_hand(self, plant: Any, scene_graph: Any) -> None:
        """Give every hand visual :attr:`hand_color`. A mesh's own material (an .obj's mtl)
        would override the colour, and the browser loads it asynchronously (so a "color"
        property set afterwards is lost): .obj visuals are registered again from memory without
        their material lines; other meshes keep their look (noted)."""
        from pydrake.common import MemoryFile
        from pydrake.geometry import (
            IllustrationProperties,
            InMemoryMesh,
            Mesh,
            Rgba,
            Role,
            RoleAssign,
        )

        inspector = scene_graph.model_inspector()
        source = plant.get_source_id()
        rgba = Rgba(*self.hand_color)
        for gid in list(inspector.GetAllGeometryIds(Role.kIllustration)):
            shape = inspector.GetShape(gid)
            if isinstance(shape, Mesh):
                mesh_source = shape.source()
                path = Path(str(mesh_source.path())) if mesh_source.is_path() else None
                if path is None or path.suffix.lower() != ".obj" or not path.is_file():
                    self.notes.append(f"hand visual {inspector.GetName(gid)} keeps its colours")
                    continue
                text = "\n".join(
                    line
                    for line in path.read_text(errors="replace").splitlines()
                    if not line.lstrip().startswith(("mtllib", "usemtl"))
                )
                mesh = Mesh(
                    InMemoryMesh(mesh_file=MemoryFile(text, ".obj", path.name)), shape.scale3()
                )
                body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
                X_BG = inspector.GetPoseInFrame(gid)
                name = inspector.GetName(gid).split("::")[-1]
                scene_graph.RemoveRole(source, gid, Role.kIllustration)
                plant.RegisterVisualGeometry(
                    body, X_BG, mesh, f"{name}_recolored", np.asarray(self.hand_color, float)
                )
            else:
                props = IllustrationProperties(inspector.GetIllustrationProperties(gid))
                if props.HasProperty("phong", "diffuse"):
                    props.UpdateProperty("phong", "diffuse", rgba)
                else:
                    props.AddProperty("phong", "diffuse", rgba)
                scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)

    def _draw_object(self) -> None:
        from pydrake.geometry import Rgba, Sphere

        mc, obj = self.meshcat, self.obj
        mesh = obj.mesh
        mc.SetTriangleMesh(
            f"{OBJECT_PATH}/mesh",
            _f64(mesh.vertices.T),
            np.ascontiguousarray(mesh.faces.T, dtype=np.int32),
            Rgba(*OBJECT_COLOR),
        )
        pieces = self._convex_pieces()
        for k, (vertices, faces) in enumerate(pieces):
            color = _piece_color(k)
            mc.SetTriangleMesh(
                f"{OBJECT_PATH}/convex_pieces/piece_{k}",
                _f64(vertices.T),
                np.ascontiguousarray(faces.T, dtype=np.int32),
                Rgba(*color),
            )
        if pieces:
            mc.SetProperty(f"{OBJECT_PATH}/convex_pieces", "visible", self.show_pieces)
        size = float(np.linalg.norm(obj.extents))
        # The centre of mass under its original scene-tree name, "cog" (module docstring).
        mc.SetObject(f"{OBJECT_PATH}/cog/point", Sphere(0.02 * size), Rgba(*COM_COLOR))
        mc.SetTransform(f"{OBJECT_PATH}/cog", _translation(obj.com))
        _arrow(
            mc,
            f"{OBJECT_PATH}/cog/gravity",
            np.zeros(3),
            np.array([0.0, 0.0, -0.25 * size]),
            0.006 * size,
            COM_COLOR,
        )

    def _draw_scene(self) -> None:
        """The table and the obstacles of the first result's scene, in the object frame
        (the viewer's world)."""
        from pydrake.geometry import Box, Rgba

        from ..scene import TABLE_BOX_SIZE

        scene = next((s.result.scene for s in self.states if s.result.scene is not None), None)
        if scene is None:
            return
        geometry = scene.in_object_frame()
        from pydrake.math import RigidTransform

        boxes = []
        com = np.asarray(self.obj.com, float)
        for normal, offset in zip(geometry.planes[:, :3], geometry.planes[:, 3], strict=True):
            size = np.array([0.6, 0.6, TABLE_BOX_SIZE[2]])  # a table top, not the 2 m plane
            centre = normal * offset - normal * size[2] / 2.0 + com - (com @ normal) * normal
            boxes.append(("table", size, _frame(centre, normal)))
        boxes += [
            (f"obstacle_{k}", size, RigidTransform(X)) for k, (size, X) in enumerate(geometry.boxes)
        ]
        for name, size, X in boxes:
            self.meshcat.SetObject(f"{SCENE_PATH}/{name}", Box(*size), Rgba(*SCENE_COLOR))
            self.meshcat.SetTransform(f"{SCENE_PATH}/{name}", X)

    def _convex_pieces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        try:
            from scipy.spatial import ConvexHull

            from ..decomposition import convex_pieces

            decomposition = convex_pieces(self.obj.mesh, self.obj.mesh_hash or None)
        except Exception as error:
            self.notes.append(f"convex pieces not drawn: {error}")
            return []
        out = []
        for vertices in decomposition.pieces:
            vertices = np.asarray(vertices, float)
            try:
                hull = ConvexHull(vertices)
            except Exception:
                continue
            faces = hull.simplices.copy()
            # Orient outwards.
            centre = vertices.mean(axis=0)
            a, b, c = (vertices[faces[:, i]] for i in range(3))
            flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) < 0
            faces[flip] = faces[flip][:, ::-1]
            out.append((vertices, faces))
        return out

    def _draw_regions(self) -> None:
        from pydrake.geometry import Rgba

        plan = next((p for p in self.contact_plans.values() if p is not None), None)
        if plan is None:
            return
        regions, mesh = plan.regions, self.obj.mesh
        patch = np.asarray(regions.patch_of_face)
        classes = np.asarray(regions.curvature_class)
        grasping = np.asarray(regions.is_grasping, bool)
        offset = 0.004 * float(np.linalg.norm(self.obj.extents)) * 0.1
        for layer, keep in (("regions", grasping), ("patches", np.ones_like(grasping))):
            for cls, (color_name, rgba) in CLASS_COLORS.items():
                wanted = keep & (classes == int(cls))
                faces = np.flatnonzero(wanted[patch] & (patch >= 0))
                if len(faces) == 0:
                    continue
                tri = (
                    mesh.vertices[mesh.faces[faces]] + offset * mesh.face_normals[faces][:, None, :]
                )
                vertices = tri.reshape(-1, 3)
                indices = np.arange(len(vertices), dtype=np.int32).reshape(-1, 3)
                self.meshcat.SetTriangleMesh(
                    f"{OBJECT_PATH}/{layer}/{cls.label} ({color_name})",
                    _f64(vertices.T),
                    np.ascontiguousarray(indices.T),
                    Rgba(*rgba),
                )
        self.meshcat.SetProperty(f"{OBJECT_PATH}/patches", "visible", False)
        self.meshcat.SetProperty(f"{OBJECT_PATH}/regions", "visible", self.show_regions)

    def _draw_candidates(self, n: int, plan: ContactPlan) -> None:
        from pydrake.geometry import Rgba

        points = np.asarray(plan.candidates.points, float)
        if points.size == 0:
            return
        status = candidate_status(plan, self.states_result(n))
        size = float(np.linalg.norm(self.obj.extents))
        for name, (color_name, finger_rgba, thumb_rgba) in CANDIDATE_COLORS.items():
            chosen = points[status == name]
            if len(chosen) == 0:
                continue
            base = f"{OBJECT_PATH}/candidates/n{n}/{name} ({color_name})"
            _point_cloud(
                self.meshcat, f"{base}/thumb", chosen[:, 0], 0.016 * size, Rgba(*thumb_rgba)
            )
            _point_cloud(
                self.meshcat,
                f"{base}/fingers",
                chosen[:, 1:].reshape(-1, 3),
                0.01 * size,
                Rgba(*finger_rgba),
            )

    def states_result(self, n: int) -> PlanResult | None:
        """The plan result of finger count ``n``."""
        return next((s.result for s in self.states if s.n_fingers == n), None)

    def _compute_force_scale(self) -> None:
        largest = max(
            (
                float(np.linalg.norm(s.grasp.forces, axis=1).max())
                for s in self.states
                if s.grasp is not None and len(s.grasp.forces)
            ),
            default=0.0,
        )
        size = float(np.linalg.norm(self.obj.extents))
        self.force_scale = 0.35 * size / largest if largest > 0 else 0.0

    def _draw_grasp(self, state: BrowseState) -> None:
        from pydrake.geometry import MeshcatCone, Rgba, Sphere

        mc, g, base = self.meshcat, state.grasp, state.path
        assert g is not None and base is not None
        size = float(np.linalg.norm(self.obj.extents))
        mu = float(state.result.config.pipeline.friction)
        points = np.asarray(g.contact_points, float)
        normals = np.asarray(g.contact_normals, float)
        for i, finger in enumerate(g.fingers):
            color = THUMB_CONTACT_COLOR if i == 0 else FINGER_CONTACT_COLOR
            mc.SetObject(f"{base}/contacts/{i}_{finger}", Sphere(0.012 * size), Rgba(*color))
            mc.SetTransform(f"{base}/contacts/{i}_{finger}", _translation(points[i]))
            cone_height = 0.2 * size
            radius = cone_height * mu
            mc.SetObject(
                f"{base}/friction_cones/{i}_{finger}",
                MeshcatCone(cone_height, radius, radius),
                Rgba(*CONE_COLOR),
            )
            mc.SetTransform(f"{base}/friction_cones/{i}_{finger}", _frame(points[i], normals[i]))
        ends = points + 0.15 * size * normals
        mc.SetLineSegments(
            f"{base}/normals", _f64(points.T), _f64(ends.T), 2.0, Rgba(*NORMAL_COLOR)
        )
        forces = np.asarray(g.forces, float)
        for i, finger in enumerate(g.fingers):
            vector = forces[i] * self.force_scale
            if np.linalg.norm(vector) < 1e-9:
                continue
            _arrow(
                mc,
                f"{base}/forces/{i}_{finger}",
                points[i] - vector,
                points[i],
                0.006 * size,
                FORCE_COLOR,
            )
        opposed = points[1:].mean(axis=0) if len(points) > 1 else points[0]
        mc.SetLine(
            f"{base}/force_line", _f64(np.stack([points[0], opposed]).T), 3.0, Rgba(*AXIS_COLOR)
        )
        approach = np.asarray(getattr(g, "approach", np.zeros((0, 4, 4))), float)
        if len(approach) > 1:  # the palm's way in, from the stand-off to the grasp
            palm = approach @ (np.linalg.inv(g.X_W_root) @ g.X_W_palm)
            mc.SetLine(f"{base}/approach", _f64(palm[:, :3, 3].T), 3.0, Rgba(*APPROACH_COLOR))

    def _set_camera(self) -> None:
        """Shift the scene so the view centre is the origin (a static page keeps no camera
        target) and put the camera beside the object-to-palm axis of the first grasp."""
        bounds = self.obj.mesh.bounds
        centre = bounds.mean(axis=0)
        pts = [bounds[0], bounds[1]]
        first = next((s.grasp for s in self.states if s.grasp is not None), None)
        axis = np.array([1.0, 0.0, 0.0])
        if first is not None:
            palm = np.asarray(first.X_W_palm, float)[:3, 3]
            pts += [palm, *np.asarray(first.contact_points, float)]
            if np.linalg.norm(palm - centre) > 1e-6:
                axis = (palm - centre) / np.linalg.norm(palm - centre)
            centre = 0.65 * centre + 0.35 * palm
        radius = max(float(np.max(np.linalg.norm(np.array(pts) - centre, axis=1))), 0.03) + 0.03
        side = np.cross(axis, [0.0, 0.0, 1.0])
        if np.linalg.norm(side) < 1e-3:
            side = np.array([1.0, -1.0, 0.0])
        side /= np.linalg.norm(side)
        view = side + 0.5 * np.array([0.0, 0.0, 1.0]) - 0.3 * axis
        view /= np.linalg.norm(view)
        distance = 1.15 * radius / math.tan(math.radians(75.0 / 2))
        self.view_centre = centre
        self.meshcat.SetTransform(ROOT, _translation(-centre))
        self.meshcat.SetCameraPose(view * distance, np.zeros(3))

    # ----------------------------------------------------------------------------- browsing
    def select(self, index: int, time_in_recording: float | None = None) -> BrowseState:
        """Show state ``index`` (clamped): its hand posture and overlays, its finger count's
        candidates; with ``time_in_recording``, record it in the animation at that time."""
        index = int(min(max(index, 0), len(self.states) - 1))
        self.selected = index
        state = self.states[index]
        mc, t = self.meshcat, time_in_recording
        for other in self.states:
            if other.path is not None:
                mc.SetProperty(other.path, "visible", other is state, t)
        for n, plan in self.contact_plans.items():
            if plan is not None and plan.candidates.size:
                mc.SetProperty(
                    f"{OBJECT_PATH}/candidates/n{n}",
                    "visible",
                    self.show_candidates and n == state.n_fingers,
                    t,
                )
        mc.SetTransform(OBJECT_PATH, _identity(), t)
        if state.grasp is not None:
            self._pose_hand(state.grasp.q, t)
        mc.SetProperty(HAND_PATH, "visible", state.grasp is not None, t)
        if t is None:
            self._update_info()
        return state

    def _pose_hand(self, q: np.ndarray, time_in_recording: float | None = None) -> None:
        q = np.asarray(q, float)
        if q.shape != (self._plant.num_positions(),):
            raise InvalidParameterError(
                f"hand positions of size {q.shape} do not fit the hand plant "
                f"({self._plant.num_positions()} positions)"
            )
        self._plant.SetPositions(self._plant_context, q)
        self._context.SetTime(0.0 if time_in_recording is None else float(time_in_recording))
        self._diagram.ForcedPublish(self._context)

    def _hand_positions(self, hand_q: np.ndarray, grasp: RefinedGrasp) -> np.ndarray:
        """Map a verification trajectory's hand positions (see the module docstring) onto the
        hand plant's position vector."""
        nq = self._plant.num_positions()
        hand_q = np.asarray(hand_q, float).ravel()
        if len(hand_q) == nq:
            return hand_q
        if len(hand_q) == nq + 7:
            return hand_q[:nq]
        if len(hand_q) == len(grasp.joint_positions):
            q = np.asarray(grasp.q, float).copy()
            q[nq - len(hand_q) :] = hand_q
            return q
        raise InvalidParameterError(
            f"verification hand_q of length {len(hand_q)}: expected {nq} (hand plant), "
            f"{nq + 7} (hand plant and free object) or {len(grasp.joint_positions)} (joints)"
        )

    def play_verification(
        self,
        index: int | None = None,
        *,
        rate: float = 1.0,
        sleep: Callable[[float], None] = time.sleep,
    ) -> int:
        """Play the verification run of state ``index`` (default: the selected one) live, every
        push direction in turn at ``rate`` times real time. Returns the frames shown (0 when
        that grasp has no verification)."""
        index = self.selected if index is None else index
        state = self.states[index]
        shown = 0
        if state.grasp is None or state.verification is None:
            return 0
        for direction in _directions(state.verification):
            times, poses, hand_q = _trajectory(direction)
            start = time.perf_counter()
            for k in _subsample(times, ANIMATION_FPS):
                self.meshcat.SetTransform(OBJECT_PATH, poses[k])
                self._pose_hand(self._hand_positions(hand_q[k], state.grasp))
                shown += 1
                wait = (times[k] - times[0]) / rate - (time.perf_counter() - start)
                if wait > 0:
                    sleep(wait)
        self.select(index)
        return shown

    # ----------------------------------------------------------------------------- recording
    def record_animation(self) -> list[_Segment]:
        """Record the browse states and the verification runs as one MeshcatAnimation (for a
        static page) and publish it; the live scene is left at the selected state. Returns
        the timeline (start, end, label)."""
        mc = self.meshcat
        mc.DeleteRecording()
        mc.StartRecording(ANIMATION_FPS, False)
        segments: list[_Segment] = []
        t = 0.0
        frame = 1.0 / ANIMATION_FPS
        for k, state in enumerate(self.states):
            start = k * STATE_SECONDS
            self.select(k, start)
            self.select(k, start + STATE_SECONDS - frame)
            segments.append(_Segment(start, start + STATE_SECONDS, state.label()))
            t = start + STATE_SECONDS
        for k, state in enumerate(self.states):
            if state.grasp is None or state.verification is None:
                continue
            for d, direction in enumerate(_directions(state.verification)):
                times, poses, hand_q = _trajectory(direction)
                if len(times) == 0:
                    continue
                self.select(k, t)
                t0 = t + frame
                for j in _subsample(times, ANIMATION_FPS):
                    at = t0 + float(times[j] - times[0])
                    mc.SetTransform(OBJECT_PATH, poses[j], at)
                    self._pose_hand(self._hand_positions(hand_q[j], state.grasp), at)
                end = t0 + float(times[-1] - times[0]) + frame
                segments.append(
                    _Segment(
                        t,
                        end,
                        f"{state.label()} | verification "
                        f"{_direction_name(direction, d)}: "
                        f"{_direction_outcome(direction)}",
                    )
                )
                t = end + frame
        if t > 0:
            self.select(0, t)  # back to the best grasp at the end
        mc.StopRecording()
        animation = mc.get_mutable_recording()
        animation.set_autoplay(False)
        mc.PublishRecording()
        self._segments = segments
        self.select(self.selected)
        return segments

    def static_html(self) -> str:
        """Meshcat's standalone page of the current scene and recording, with the text overlay
        (legend, states, numbers) injected."""
        page = self.meshcat.StaticHtml()
        return _inject_overlay(page, self.overlay_html())

    def overlay_html(self) -> str:
        """The overlay's HTML: legend, force scale, timeline of states (updated by a small
        script from the page's animation time)."""
        esc = html_lib.escape

        def swatch(rgba: Sequence[float]) -> str:
            r, g, b = (int(255 * c) for c in rgba[:3])
            return (
                f'<span style="display:inline-block;width:10px;height:10px;'
                f'background:rgb({r},{g},{b});margin:0 3px 0 8px"></span>'
            )

        legend = "".join(
            f"{swatch(rgba)}{esc(cls.label)}" for cls, (_, rgba) in CLASS_COLORS.items()
        )
        cand = "".join(
            f"{swatch(f)}{esc(name if name == 'feasible' else 'rejected: ' + name)}"
            for name, (_, f, _t) in CANDIDATE_COLORS.items()
        )
        segments = self._segments or [_Segment(0.0, 0.0, s.label()) for s in self.states]
        rows = "".join(f"<div>{s.start:5.1f} s: {esc(s.label)}</div>" for s in segments)
        timeline = json.dumps([[s.start, s.end, s.label] for s in segments])
        objname = esc(self.obj.name)
        notes = "".join(f"<div>note: {esc(n)}</div>" for n in self.notes)
        return f"""
<div id="drake-grasp-overlay" style="position:absolute;left:8px;bottom:8px;max-width:520px;
 max-height:40%;overflow:auto;background:rgba(255,255,255,0.85);font:12px sans-serif;
 padding:6px 8px;border-radius:4px;z-index:10;pointer-events:auto">
<div><b>drake_grasp</b>: {objname}, hand {esc(self.hand.model_name)}</div>
<div>regions:{legend}</div>
<div>candidates:{cand} (thumbs darker, larger)</div>
<div>{swatch(OBJECT_COLOR)}object{swatch(self.hand_color or (0.2, 0.2, 0.2))}hand
{swatch(THUMB_CONTACT_COLOR)}thumb contact{swatch(FINGER_CONTACT_COLOR)}finger contact
{swatch(FORCE_COLOR)}force ({1000 * self.force_scale:.1f} mm/N)</div>
<div id="drake-grasp-current" style="font-weight:bold;margin-top:4px">{esc(segments[0].label)}</div>
<details><summary>states (scrub or play "Animations" in the controls)</summary>{rows}</details>
{notes}
</div>
<script>
(function() {{
  var timeline = {timeline};
  var current = document.getElementById("drake-grasp-current");
  setInterval(function() {{
    if (typeof viewer === "undefined" || !viewer.animator) return;
    var t = viewer.animator.time || 0, label = timeline.length ? timeline[0][2] : "";
    for (var i = 0; i < timeline.length; i++) {{
      if (t >= timeline[i][0] - 1e-6) label = timeline[i][2];
    }}
    if (current.textContent !== label) current.textContent = label;
  }}, 200);
}})();
</script>
"""

    # ----------------------------------------------------------------------------- live controls
    def add_controls(self) -> None:
        """Sliders and buttons in the Meshcat control panel (they act through :meth:`poll`)."""
        mc = self.meshcat
        ns = sorted({s.n_fingers for s in self.states})
        state = self.states[self.selected]
        mc.AddSlider(_SLIDER_N, ns[0], ns[-1], 1, state.n_fingers)
        mc.AddSlider(_SLIDER_RANK, 0, max(self._max_rank(), 0), 1, state.rank or 0)
        for name in (
            _BUTTON_PREV,
            _BUTTON_NEXT,
            _BUTTON_PLAY,
            _BUTTON_PIECES,
            _BUTTON_REGIONS,
            _BUTTON_CANDIDATES,
        ):
            mc.AddButton(name)
            self._clicks[name] = 0
        self._slider_values = {_SLIDER_N: state.n_fingers, _SLIDER_RANK: state.rank or 0}
        self._update_info()

    def _max_rank(self) -> int:
        return max((s.rank for s in self.states if s.rank is not None), default=0)

    def _update_info(self) -> None:
        if not self._clicks:
            return
        mc = self.meshcat
        label = "info: " + self.states[self.selected].label()
        if self._info_button == label:
            return
        if self._info_button is not None:
            mc.DeleteButton(self._info_button)
        mc.AddButton(label)
        self._info_button = label

    def _clicked(self, name: str) -> bool:
        count = self.meshcat.GetButtonClicks(name)
        if count != self._clicks.get(name, 0):
            self._clicks[name] = count
            return True
        return False

    def poll(self) -> bool:
        """Act on control-panel changes since the last call; True if anything changed."""
        if not self._clicks:
            return False
        mc, changed = self.meshcat, False
        target = self.selected
        if self._clicked(_BUTTON_NEXT):
            target = min(self.selected + 1, len(self.states) - 1)
        if self._clicked(_BUTTON_PREV):
            target = max(self.selected - 1, 0)
        n_value = round(mc.GetSliderValue(_SLIDER_N))
        rank_value = round(mc.GetSliderValue(_SLIDER_RANK))
        if (
            n_value != self._slider_values[_SLIDER_N]
            or rank_value != self._slider_values[_SLIDER_RANK]
        ):
            target = self.find_state(n_value, rank_value)
        if target != self.selected:
            self.select(target)
            state = self.states[target]
            self._slider_values = {_SLIDER_N: state.n_fingers, _SLIDER_RANK: state.rank or 0}
            mc.SetSliderValue(_SLIDER_N, state.n_fingers)
            mc.SetSliderValue(_SLIDER_RANK, state.rank or 0)
            changed = True
        else:
            self._slider_values = {_SLIDER_N: n_value, _SLIDER_RANK: rank_value}
        if self._clicked(_BUTTON_PIECES):
            self.show_pieces = not self.show_pieces
            mc.SetProperty(f"{OBJECT_PATH}/convex_pieces", "visible", self.show_pieces)
            changed = True
        if self._clicked(_BUTTON_REGIONS):
            self.show_regions = not self.show_regions
            mc.SetProperty(f"{OBJECT_PATH}/regions", "visible", self.show_regions)
            changed = True
        if self._clicked(_BUTTON_CANDIDATES):
            self.show_candidates = not self.show_candidates
            self.select(self.selected)
            changed = True
        if self._clicked(_BUTTON_PLAY):
            self.play_verification()
            changed = True
        return changed

    def find_state(self, n_fingers: int, rank: int) -> int:
        """Index of the state with ``n_fingers`` and the rank nearest to ``rank``."""
        same_n = [i for i, s in enumerate(self.states) if s.n_fingers == n_fingers]
        if not same_n:
            ns = sorted({s.n_fingers for s in self.states}, key=lambda m: abs(m - n_fingers))
            same_n = [i for i, s in enumerate(self.states) if s.n_fingers == ns[0]]
        return min(same_n, key=lambda i: abs((self.states[i].rank or 0) - rank))

    def close(self) -> None:
        """Drop the diagram (which holds the Meshcat) so the server can shut down."""
        self._diagram = self._context = self._plant = self._plant_context = None
        self.meshcat = None


# --------------------------------------------------------------------------------- public API


def show(
    result: PlanResult | Mapping[int, Any] | Sequence[PlanResult] | None,
    meshcat: Any = None,
    *,
    plans: Mapping[int, Any] | None = None,
    verification: Any = None,
    contact_plan: ContactPlan | None = None,
    obj: GraspObject | None = None,
    hand: HandDescription | str | Path | None = None,
    hand_color: tuple[float, float, float, float] | None = HAND_COLOR,
    controls: bool = True,
    rerun_contacts: bool = True,
) -> GraspViewer:
    """Draw plan results in Meshcat and return the :class:`GraspViewer`, which owns the
    Meshcat (``viewer.meshcat``, ``viewer.meshcat.web_url()``); keep it while you look.

    Args:
        result: a :class:`~drake_grasp.planner.PlanResult`, or several (a sequence, or a dict
            n -> PlanResult or (PlanResult, ContactPlan)) to browse finger counts.
        meshcat: an existing ``pydrake.geometry.Meshcat``; by default a new one on localhost
            (first free port from 7000).
        plans: like a dict ``result`` (merged with it).
        verification: per-grasp verification results aligned with ``result.grasps``, or a dict
            n -> such a list (module docstring).
        contact_plan: the ContactPlan of ``result`` (its regions and candidates).
        obj: the object, when neither a contact plan nor the result's source file is at hand.
        hand: the hand (default: ``result.hand_info["model_path"]``).
        hand_color: RGBA for the hand, or None for the model's own colours.
        controls: add the sliders and buttons (they act while :meth:`GraspViewer.poll` runs,
            e.g. in :func:`serve`).
        rerun_contacts: re-run the contact pipeline from the source file when no ContactPlan is
            given (module docstring).
    """
    viewer = build_viewer(
        result,
        meshcat,
        plans=plans,
        verification=verification,
        contact_plan=contact_plan,
        obj=obj,
        hand=hand,
        hand_color=hand_color,
        rerun_contacts=rerun_contacts,
    )
    if controls:
        viewer.add_controls()
    return viewer


def start_meshcat(host: str = "localhost", port: int | None = None, tries: int = 100) -> Any:
    """A new Meshcat server bound to ``host`` (localhost by default). With ``port``, a busy
    port is skipped for the next one (up to ``tries``); without, Drake takes the first free port
    from 7000."""
    from pydrake.geometry import Meshcat, MeshcatParams

    if port is None:
        return Meshcat(MeshcatParams(host=host))
    last: Exception | None = None
    for candidate in range(int(port), int(port) + tries):
        try:
            return Meshcat(MeshcatParams(host=host, port=candidate))
        except RuntimeError as error:  # "Meshcat failed to open a websocket port."
            last = error
    raise InvalidParameterError(
        f"no free Meshcat port from {port} to {port + tries - 1} on {host}: {last}"
    )


def build_viewer(
    result: PlanResult | Mapping[int, Any] | Sequence[PlanResult] | None,
    meshcat: Any = None,
    *,
    plans: Mapping[int, Any] | None = None,
    verification: Any = None,
    contact_plan: ContactPlan | None = None,
    obj: GraspObject | None = None,
    hand: HandDescription | str | Path | None = None,
    hand_color: tuple[float, float, float, float] | None = HAND_COLOR,
    rerun_contacts: bool = True,
) -> GraspViewer:
    """The :class:`GraspViewer` of :func:`show` (same arguments), drawn, without controls."""
    entries = _normalize(result, plans, contact_plan)
    if not entries:
        raise InvalidParameterError("show: give a PlanResult (or plans={n: result})")
    notes: list[str] = []
    first = entries[min(entries)][0]
    contact_plans: dict[int, ContactPlan | None] = {}
    for n, (res, plan) in entries.items():
        if plan is None and rerun_contacts:
            plan = _rerun_contacts(res, obj, notes)
        contact_plans[n] = plan
    if obj is None:
        obj = next((p.object for p in contact_plans.values() if p is not None), None)
    if obj is None:
        obj = _object_from_info(first.object_info, notes)
    if obj is None:
        raise InvalidParameterError(
            "show: cannot draw the object: pass contact_plan=, obj=, or a result whose "
            f"object source is a file (source {first.object_info.get('source')!r})"
        )
    if hand is None:
        hand = first.hand_info.get("model_path")
    hand = hand if isinstance(hand, HandDescription) else load_hand(hand)
    states: list[BrowseState] = []
    for n, (res, _) in entries.items():
        verif = (
            verification.get(n)
            if isinstance(verification, Mapping)
            else (verification if n == min(entries) else None)
        )
        if verif is not None and len(verif) != len(res.grasps):
            raise InvalidParameterError(
                f"verification has {len(verif)} entries for {len(res.grasps)} grasps (n = {n})"
            )
        if not res.grasps:
            message = res.refinement.message or res.contact_report.message
            states.append(BrowseState(n, None, None, res, None, message))
        for g in res.grasps:
            states.append(BrowseState(n, g.rank, g, res, None if verif is None else verif[g.rank]))
    mc = meshcat if meshcat is not None else start_meshcat()
    viewer = GraspViewer(
        meshcat=mc,
        states=states,
        obj=obj,
        hand=hand,
        contact_plans=contact_plans,
        hand_color=hand_color,
        notes=notes,
    )
    return viewer.build()


def write_html(
    result: PlanResult | Mapping[int, Any] | Sequence[PlanResult] | None,
    path: str | Path,
    **kwargs: Any,
) -> Path:
    """Write a standalone HTML page (Meshcat's StaticHtml with the recorded browse and
    verification animation and the text overlay) that opens offline in any browser. Keyword
    arguments as :func:`show` (``meshcat`` too; by default a temporary one on localhost)."""
    meshcat = kwargs.pop("meshcat", None)
    kwargs.pop("controls", None)
    viewer = build_viewer(result, meshcat, **kwargs)
    viewer.record_animation()
    page = viewer.static_html()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, page)  # a failed write keeps the previous page
    viewer.close()
    return path


def serve(
    result: PlanResult | Mapping[int, Any] | Sequence[PlanResult] | None,
    *,
    host: str = "localhost",
    port: int | None = None,
    poll_period: float = 0.05,
    stop: Any = None,
    duration: float | None = None,
    on_ready: Callable[[str], None] | None = None,
    **kwargs: Any,
) -> GraspViewer:
    """Run a live, browsable Meshcat session until Ctrl-C (or ``stop.is_set()``, or
    ``duration`` seconds). The server binds to ``host`` (localhost by default) on ``port``
    (the next free one when busy; default: first free from 7000). ``on_ready(url)`` is called
    once the scene is drawn (default: print the URL). Keyword arguments as :func:`show`.
    Returns the viewer, closed (its Meshcat released)."""
    meshcat = kwargs.pop("meshcat", None) or start_meshcat(host, port)
    kwargs.pop("controls", None)
    viewer = build_viewer(result, meshcat, **kwargs)
    viewer.add_controls()
    url = meshcat.web_url()
    if on_ready is None:
        print(f"Meshcat: open {url} (Ctrl-C to stop)", flush=True)
    else:
        on_ready(url)
    start = time.monotonic()
    try:
        while not (stop is not None and stop.is_set()) and (
            duration is None or time.monotonic() - start < duration
        ):
            viewer.poll()
            time.sleep(poll_period)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return viewer


# --------------------------------------------------------------------------------- helpers
def candidate_status(plan: ContactPlan, result: PlanResult | None = None) -> np.ndarray:
    """(N,) status of each candidate: "feasible", or the first feasibility test that rejected
    it ("aperture", "pads", "spacing", "scene", "palm"), derived again from the hand
    parameters (those of ``result`` when given, as the planner used them)."""
    points = np.asarray(plan.candidates.points, float)
    status = np.full(len(points), "palm", dtype=object)
    feasible = np.asarray(plan.feasibility.feasible, bool)
    hand = _hand_parameters(result) if result is not None else None
    if hand is None:
        status[~feasible] = "rejected"
        status[feasible] = "feasible"
        return status.astype(str)
    aperture_ok = aperture_test(points, hand.max_aperture) if len(points) else feasible
    spacing_ok = (
        spacing_test(points, hand.min_spacing, hand.max_spacing) if len(points) else feasible
    )
    scene = getattr(result, "scene", None)
    if scene is not None and len(points):
        scene_ok = scene_test(
            points,
            plan.candidates.normals,
            hand.fingertip_radius,
            result.config.pipeline.scene_clearance,
            scene.in_object_frame(),
        )
        status[~scene_ok] = "scene"
    status[~spacing_ok] = "spacing"
    if len(points):  # all pass without pad limits
        pads_ok = pad_test(
            points, plan.candidates.normals, hand.max_pad_misalignment_deg, hand.max_pad_offset
        )
        status[~pads_ok] = "pads"
    status[~aperture_ok] = "aperture"
    status[feasible] = "feasible"
    return status.astype(str)


def verification_outcome(verification: Any) -> str:
    """ "passed", "failed (reason)" or "" for a duck-typed verification result."""
    if verification is None:
        return ""
    directions = list(_directions(verification))
    passed = getattr(verification, "passed", None)
    if passed is None:
        passed = all(bool(getattr(d, "passed", False)) for d in directions)
    if passed:
        return f"passed ({len(directions)} pushes)"
    failed = [
        f"{_direction_name(d, k)}: {getattr(d, 'reason', '')}"
        for k, d in enumerate(directions)
        if not getattr(d, "passed", False)
    ]
    return "failed (" + "; ".join(failed) + ")"


def _hand_parameters(result: PlanResult) -> HandParameters | None:
    params = (result.hand_info or {}).get("parameters")
    if not params:
        return None
    try:
        return HandParameters(**params)
    except Exception:
        return None


def _normalize(
    result: Any, plans: Mapping[int, Any] | None, contact_plan: ContactPlan | None
) -> dict[int, tuple[PlanResult, Any]]:
    entries: dict[int, tuple[PlanResult, Any]] = {}

    def add(value: Any, plan: Any = None) -> None:
        if isinstance(value, tuple):
            value, plan = value
        if not isinstance(value, PlanResult):
            raise InvalidParameterError(f"show: expected a PlanResult, got {type(value).__name__}")
        if plan is not None and not isinstance(plan, ContactPlan):
            raise InvalidParameterError(
                f"show: expected a ContactPlan next to the result, got {type(plan).__name__}"
            )
        entries[value.n_fingers] = (value, plan)

    if isinstance(result, PlanResult):
        add(result, contact_plan)
    elif isinstance(result, Mapping):
        for value in result.values():
            add(value)
    elif result is not None:
        for value in result:
            add(value)
    for value in (plans or {}).values():
        add(value)
    return dict(sorted(entries.items()))


def _object_from_info(info: Mapping[str, Any], notes: list[str]) -> GraspObject | None:
    """Load the result's object from its source file, with its mass, CoG override and (inferred
    from the extents) scale; None when the source is not a file."""
    source = info.get("source")
    if not source or not Path(str(source)).is_file():
        return None
    com = info.get("com") if info.get("com_is_override") else None
    obj = load_object(source, mass=info.get("mass"), com=com)
    extents = np.asarray(info.get("extents", obj.extents), float)
    if info.get("mesh_hash") and obj.mesh_hash != info["mesh_hash"]:
        ratio = float(np.median(extents / np.maximum(obj.extents, 1e-12)))
        if abs(ratio - 1.0) > 1e-6:
            obj = load_object(source, scale=ratio, mass=info.get("mass"), com=com)
        if obj.mesh_hash != info["mesh_hash"]:
            notes.append(
                f"the object loaded from {source} differs from the planned one "
                "(mesh hash); regions and candidates may not match"
            )
    return obj


def _rerun_contacts(
    result: PlanResult, obj: GraspObject | None, notes: list[str]
) -> ContactPlan | None:
    """The contact pipeline again, as :meth:`GraspPlanner.plan` ran it (module docstring)."""
    if obj is None:
        obj = _object_from_info(result.object_info, notes)
    hand = _hand_parameters(result)
    if obj is None or hand is None:
        notes.append(
            f"n = {result.n_fingers}: regions and candidates not drawn (no contact "
            "plan given and the object's source is not a file)"
        )
        return None
    report = result.contact_report
    pipeline = result.config.pipeline
    # Reproduce the fallback decision: the same number of wanted grasps as the planner would
    # need to take (or skip) the normal-direction fallback with the same outcome.
    wanted = report.grasps + 1 if report.fallback_used else max(report.grasps, 1)
    pipeline = pipeline.replace(
        num_grasps=wanted, max_grasps_per_thumb_region=pipeline.max_grasps_per_thumb_region or 2
    )
    plan = ContactPlanner(obj, hand, pipeline).plan(result.n_fingers, seed=result.seed)
    if plan.candidates.size != report.candidates:
        notes.append(
            f"n = {result.n_fingers}: re-running the contact pipeline gave "
            f"{plan.candidates.size} candidates, the plan had {report.candidates}"
        )
    return plan


def _directions(verification: Any) -> list[Any]:
    directions = getattr(verification, "directions", None)
    if directions is None:
        return []
    if isinstance(directions, Mapping):
        return [replace_name(v, k) for k, v in directions.items()]
    return list(directions)


def replace_name(direction: Any, name: Any) -> Any:
    """A direction of a dict keyed by name: the key becomes its name when it has none."""
    if getattr(direction, "name", None) is None and getattr(direction, "label", None) is None:
        with contextlib.suppress(AttributeError):
            direction.name = str(name)
    return direction


def _direction_name(direction: Any, index: int) -> str:
    for attr in ("name", "label"):
        value = getattr(direction, attr, None)
        if value is not None:
            return str(value)
    vector = getattr(direction, "direction", None)
    if isinstance(vector, str):  # simulate.DirectionResult: "+x", ..., "-z"
        return f"push {vector}"
    if vector is not None:
        return "push (" + ", ".join(f"{v:.2g}" for v in np.asarray(vector, float)) + ")"
    return f"push {index}"


def _direction_outcome(direction: Any) -> str:
    if getattr(direction, "passed", False):
        return "passed"
    reason = getattr(direction, "reason", "") or ""
    return f"failed ({reason})" if reason else "failed"


def _trajectory(direction: Any) -> tuple[np.ndarray, list[Any], np.ndarray]:
    times = np.asarray(direction.times, float).ravel()
    poses = _pose_matrices(direction.object_poses)
    hand_q = np.asarray(direction.hand_q, float)
    if hand_q.ndim == 1:
        hand_q = hand_q[None, :]
    if not (len(times) == len(poses) == len(hand_q)):
        raise InvalidParameterError(
            f"verification trajectory lengths differ: {len(times)} times, {len(poses)} object "
            f"poses, {len(hand_q)} hand positions"
        )
    return times, poses, hand_q


def _pose_matrices(poses: Any) -> list[Any]:
    """RigidTransforms from (T, 4, 4) arrays, RigidTransforms, or (T, 7) position + quaternion
    rows (quaternion first, as in Drake's free-body positions, when its 4 numbers are the unit
    ones). Rotations are projected onto SO(3), so simulation round-off is accepted."""
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform, RotationMatrix

    seq = list(poses)
    if not seq:
        return []
    if hasattr(seq[0], "GetAsMatrix4"):
        seq = [np.asarray(p.GetAsMatrix4(), float) for p in seq]
    arr = np.asarray(seq, float)
    if arr.ndim == 3 and arr.shape[1:] == (4, 4):
        return [
            RigidTransform(RotationMatrix.ProjectToRotationMatrix(a[:3, :3]), a[:3, 3]) for a in arr
        ]
    if arr.ndim == 2 and arr.shape[1] == 7:
        quat_first = bool(
            np.all(np.abs(np.linalg.norm(arr[:, :4], axis=1) - 1) < 1e-6)
        ) and not bool(np.all(np.abs(np.linalg.norm(arr[:, 3:], axis=1) - 1) < 1e-6))
        out = []
        for row in arr:
            quat, pos = (row[:4], row[4:]) if quat_first else (row[3:], row[:3])
            quat = quat / np.linalg.norm(quat)
            out.append(RigidTransform(RotationMatrix(Quaternion(quat)), pos))
        return out
    raise InvalidParameterError(
        f"verification object_poses of shape {arr.shape}: expected (T, 4, 4) or (T, 7)"
    )


def _subsample(times: np.ndarray, fps: float) -> list[int]:
    """Indices of samples at most one per animation frame (the last sample always kept)."""
    if len(times) == 0:
        return []
    keep, last = [0], times[0]
    for k in range(1, len(times)):
        if times[k] - last >= 1.0 / fps - 1e-12:
            keep.append(k)
            last = times[k]
    if keep[-1] != len(times) - 1:
        keep.append(len(times) - 1)
    return keep


def _inject_overlay(page: str, overlay: str) -> str:
    marker = "</body>"
    at = page.rfind(marker)
    if at < 0:
        return page + overlay
    return page[:at] + overlay + page[at:]


def _f64(a: np.ndarray) -> np.ndarray:
    return np.asfortranarray(np.asarray(a, dtype=np.float64))


def _identity() -> Any:
    from pydrake.math import RigidTransform

    return RigidTransform()


def _translation(p: np.ndarray) -> Any:
    from pydrake.math import RigidTransform

    return RigidTransform(np.asarray(p, float).reshape(3))


def _frame(origin: np.ndarray, z_axis: np.ndarray) -> Any:
    """A pose at ``origin`` whose z axis is ``z_axis``."""
    from pydrake.math import RigidTransform, RotationMatrix

    z = np.asarray(z_axis, float)
    z = z / max(np.linalg.norm(z), 1e-12)
    return RigidTransform(RotationMatrix.MakeFromOneVector(z, 2), np.asarray(origin, float))


def _arrow(
    mc: Any, path: str, tail: np.ndarray, head: np.ndarray, radius: float, rgba: Sequence[float]
) -> None:
    """An arrow from ``tail`` to ``head``: a cylinder shaft and a cone tip."""
    from pydrake.geometry import Cylinder, MeshcatCone, Rgba
    from pydrake.math import RigidTransform

    vector = np.asarray(head, float) - np.asarray(tail, float)
    length = float(np.linalg.norm(vector))
    if length < 1e-9:
        return
    direction = vector / length
    tip = min(0.35 * length, 6 * radius)
    shaft = length - tip
    color = Rgba(*rgba)
    X = _frame(tail, direction)
    mc.SetTransform(path, X)
    if shaft > 0:
        mc.SetObject(f"{path}/shaft", Cylinder(radius, shaft), color)
        mc.SetTransform(f"{path}/shaft", RigidTransform([0.0, 0.0, shaft / 2]))
    mc.SetObject(f"{path}/tip", MeshcatCone(tip, 2.5 * radius, 2.5 * radius), color)
    # The cone's apex is its origin and it opens along +z: flip it so the apex is the head.
    from pydrake.math import RollPitchYaw

    mc.SetTransform(f"{path}/tip", RigidTransform(RollPitchYaw(math.pi, 0, 0), [0, 0, length]))


def _point_cloud(mc: Any, path: str, points: np.ndarray, size: float, rgba: Any) -> None:
    from pydrake.perception import BaseField, Fields, PointCloud

    points = np.asarray(points, float).reshape(-1, 3)
    cloud = PointCloud(len(points), Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = points.T.astype(np.float32)
    mc.SetObject(path, cloud, size, rgba)


def _piece_color(k: int) -> tuple[float, float, float, float]:
    golden = (k * 0.618033988749895) % 1.0
    import colorsys

    r, g, b = colorsys.hsv_to_rgb(golden, 0.5, 0.95)
    return (r, g, b, 0.45)


__all__ = [
    "CLASS_COLORS",
    "HAND_COLOR",
    "OBJECT_COLOR",
    "ROOT",
    "BrowseState",
    "GraspViewer",
    "build_viewer",
    "candidate_status",
    "serve",
    "show",
    "start_meshcat",
    "verification_outcome",
    "write_html",
]
