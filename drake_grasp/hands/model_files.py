"""Preparing a hand model file for Drake: format checks, meshes Drake cannot read, and each
format's quirks (:mod:`.urdf`, :mod:`.mjcf`), written to a patched copy in the cache."""

from __future__ import annotations

import hashlib
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from .._files import atomic_open, atomic_write
from ..errors import HandModelError
from .cache import cache_dir
from .model_facts import ModelFacts

_SUFFIX_FORMAT = {".sdf": "sdf", ".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf"}
_CONVERTIBLE_MESHES = (".stl", ".ply")
_DRAKE_MESHES = (".obj", ".gltf", ".glb", ".vtk")
DRAKE_NAMESPACE = "http://drake.mit.edu"


@dataclass(frozen=True)
class PreparedModel:
    """The file to parse (the model itself or a patched copy), what patching did, and the
    file's own meaning of what Drake does not read (:class:`~.model_facts.ModelFacts`)."""

    path: Path
    model_format: str
    notes: tuple[str, ...]
    facts: ModelFacts = field(default_factory=ModelFacts)


def model_format(path: Path) -> str:
    """ "sdf", "urdf" or "mjcf" from the file suffix (HandModelError otherwise)."""
    fmt = _SUFFIX_FORMAT.get(path.suffix.lower())
    if fmt is None:
        raise HandModelError(
            f"{path}: unknown hand model format {path.suffix!r}; give an SDFormat (.sdf), URDF "
            "(.urdf) or MuJoCo MJCF (.xml) file"
        )
    return fmt


def prepare_model(path: str | os.PathLike) -> PreparedModel:
    """Check a hand model file and patch what Drake would read wrongly or fail on:

    * meshes Drake cannot read (STL/PLY) are converted to OBJ;
    * the format's quirks: :func:`.urdf.patch_urdf` (mimic joints, effort limits, missing
      transmissions) and :func:`.mjcf.patch_mjcf` (default classes, actuator force ranges,
      tendons and equality couplings, mesh names, zero masses);

    A patched copy is written to the cache (atomically) with absolute mesh paths and every
    ``drake:`` element kept; an unpatched model is used as is. The facts the patchers read are
    returned with it."""
    path = Path(path).expanduser()
    if not path.exists():
        raise HandModelError(f"hand model not found: {path} (resolved against {Path.cwd()})")
    if not path.is_file():
        raise HandModelError(f"{path} is not a file; give the hand's .sdf, .urdf or .xml file")
    fmt = model_format(path)
    data = path.read_bytes()
    root = _parse_xml(data, path)
    expected = {"sdf": "sdf", "urdf": "robot", "mjcf": "mujoco"}[fmt]
    if root.tag != expected:
        raise HandModelError(
            f"{path} is a .{path.suffix.lstrip('.')} file but its root element is "
            f"<{root.tag}>, not <{expected}>: it is not a {fmt.upper()} model"
        )
    notes: list[str] = []
    facts = ModelFacts()
    changed = False
    if fmt == "mjcf":
        # Mesh names first: MJCF names a mesh after its file, which the STL conversion renames.
        from .mjcf import patch_mjcf

        changed, facts = patch_mjcf(root, path)
    elif fmt == "urdf":
        from .urdf import patch_urdf

        changed, facts = patch_urdf(root, path)
    changed |= _patch_meshes(root, path, fmt, notes)
    notes = [*facts.notes, *notes]
    if not changed:
        return PreparedModel(path.resolve(), fmt, tuple(notes), facts)
    _absolute_mesh_paths(root, path, fmt)
    digest = hashlib.sha1(data).hexdigest()[:16]
    out_dir = cache_dir() / "models" / digest
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / path.name
    ET.register_namespace("drake", DRAKE_NAMESPACE)
    with atomic_open(out, "wb") as stream:  # no half-written model for the next run
        ET.ElementTree(root).write(stream, encoding="utf-8", xml_declaration=True)
    return PreparedModel(out, fmt, tuple(notes), facts)


def _parse_xml(data: bytes, path: Path) -> ET.Element:
    """The XML tree of a model; a ``drake:`` prefix without its namespace declaration (which
    Drake's parser tolerates) is declared before parsing."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        if b"drake:" in data and b"xmlns:drake" not in data:
            text = data.decode("utf-8", errors="replace")
            match = re.search(r"<(sdf|robot|mujoco)(\s|>)", text)
            if match:
                start = match.start() + 1 + len(match.group(1))
                fixed = text[:start] + ' xmlns:drake="http://drake.mit.edu"' + text[start:]
                try:
                    return ET.fromstring(fixed.encode("utf-8"))
                except ET.ParseError:
                    pass
        raise HandModelError(
            f"cannot read {path}: it is not well-formed XML ({exc}); check the file"
        ) from exc


def _mesh_elements(root: ET.Element, fmt: str) -> list[tuple[ET.Element, str | None]]:
    """(element, attribute) pairs holding mesh file names; attribute None means element text."""
    if fmt == "mjcf":
        return [(e, "file") for e in root.iter("mesh") if e.get("file")]
    if fmt == "urdf":
        return [(e, "filename") for e in root.iter("mesh") if e.get("filename")]
    return [(uri, None) for mesh in root.iter("mesh") for uri in mesh.findall("uri")]


def _mesh_base(root: ET.Element, path: Path, fmt: str) -> Path:
    """The directory relative mesh paths are resolved against (MJCF: the compiler's meshdir)."""
    base = path.resolve().parent
    if fmt == "mjcf":
        compiler = root.find("compiler")
        if compiler is not None:
            base = base / (compiler.get("meshdir") or compiler.get("assetdir") or "")
    return base


def _mesh_file(element: ET.Element, attr: str | None) -> str:
    name = (element.get(attr) if attr else element.text or "").strip()
    return name[len("file://") :] if name.startswith("file://") else name


def _set_mesh_file(element: ET.Element, attr: str | None, value: str) -> None:
    if attr:
        element.set(attr, value)
    else:
        element.text = value


def _patch_meshes(root: ET.Element, path: Path, fmt: str, notes: list[str]) -> bool:
    """Convert the STL/PLY meshes Drake cannot read to OBJ (in the cache; the element then
    names the absolute OBJ path). Returns whether anything was converted."""
    base = _mesh_base(root, path, fmt)
    converted = 0
    for element, attr in _mesh_elements(root, fmt):
        name = _mesh_file(element, attr)
        suffix = Path(name).suffix.lower()
        if name.startswith(("package://", "model://")):
            if suffix in _CONVERTIBLE_MESHES:
                raise HandModelError(
                    f"{path}: mesh {name} is {suffix} which Drake cannot read and "
                    "drake_grasp cannot resolve package:// URIs to convert it: convert it to "
                    "OBJ (e.g. python -c \"import trimesh; trimesh.load('x.stl').export('x.obj')\")"
                    " and point the model at the .obj"
                )
            continue
        if suffix in _CONVERTIBLE_MESHES:
            mesh_path = Path(name) if Path(name).is_absolute() else base / name
            obj = str(_convert_mesh(mesh_path, path))
            _set_mesh_file(element, attr, obj)
            converted += 1
        elif suffix not in _DRAKE_MESHES:
            raise HandModelError(
                f"{path}: mesh {name} has format {suffix!r}, which Drake cannot read (it reads "
                ".obj, .gltf/.glb and .vtk): convert it to OBJ, e.g. with Blender or "
                "trimesh (trimesh.load(file).export('mesh.obj')), and refer to the .obj"
            )
    if converted:
        notes.append(
            f"converted {converted} STL/PLY mesh(es) to OBJ (Drake reads only OBJ, "
            "glTF and VTK meshes)"
        )
    return converted > 0


def _absolute_mesh_paths(root: ET.Element, path: Path, fmt: str) -> None:
    """Make every relative mesh path absolute: the patched copy lives in the cache.
    ``package://`` URIs stay (the parser is given the original file's packages)."""
    base = _mesh_base(root, path, fmt)
    for element, attr in _mesh_elements(root, fmt):
        name = _mesh_file(element, attr)
        if name.startswith(("package://", "model://")) or Path(name).is_absolute():
            continue
        absolute = str(base / name)
        _set_mesh_file(element, attr, absolute)
    if fmt == "mjcf":
        compiler = root.find("compiler")
        if compiler is not None:
            compiler.attrib.pop("meshdir", None)
            compiler.attrib.pop("assetdir", None)


def _convert_mesh(mesh_path: Path, model: Path) -> Path:
    if not mesh_path.exists():
        raise HandModelError(f"{model}: mesh file not found: {mesh_path}")
    digest = hashlib.sha1(mesh_path.read_bytes()).hexdigest()[:16]
    out = cache_dir() / "meshes" / f"{mesh_path.stem}_{digest}.obj"
    if out.exists():
        return out
    import trimesh

    try:
        mesh = trimesh.load(str(mesh_path), force="mesh", process=False)
        if len(mesh.faces) == 0:
            raise ValueError("no faces")
    except Exception as exc:
        raise HandModelError(
            f"{model}: could not convert mesh {mesh_path} to OBJ ({exc}); convert it yourself "
            "(e.g. in Blender or MeshLab) and refer to the .obj"
        ) from exc
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, mesh.export(file_type="obj"))  # unique temporary file, then a rename
    return out
