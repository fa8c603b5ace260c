"""Reading robot descriptions: the links, joints and geometry of a URDF or SDF file, and the exact
axis-aligned box of a collision or visual element in a given frame.

Parsed with :mod:`xml.etree` (no ROS, no PyBullet); meshes are read with open3d (lazily) and
resolved relative to the file (``package://PKG/...``, ``model://``, ``file://`` or a plain
path; ``package_dirs`` maps package names to folders). SDF is read by the 1.4-1.6 conventions
(link poses in the model frame, a joint's axis in its child's frame unless
``use_parent_model_frame``); frames named by ``relative_to`` or ``expressed_in`` (SDF 1.7+) are
refused with a typed error.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import FileFormatError, ValidationError

__all__ = ["Geom", "Joint", "Link", "Model", "extent", "load_description"]

_MESHES = (".obj", ".stl", ".ply", ".off", ".gltf", ".glb")
"""Mesh formats open3d reads."""


@dataclass
class Geom:
    """One collision or visual element: ``kind`` (box, cylinder, sphere, mesh), its ``origin``
    (4, 4) in the link's frame, ``size`` (a box's x, y, z; a cylinder's radius and length along
    its z; a sphere's radius; m) or a ``mesh`` URI with its ``scale`` (3,)."""

    kind: str
    origin: NDArray[np.float64]
    size: tuple[float, ...] = ()
    mesh: str = ""
    scale: tuple[float, ...] = (1.0, 1.0, 1.0)


@dataclass
class Link:
    """A link: its ``mass`` (kg) and its ``collision`` and ``visual`` elements."""

    name: str
    mass: float = 0.0
    collision: list[Geom] = field(default_factory=list)
    visual: list[Geom] = field(default_factory=list)


@dataclass
class Joint:
    """A joint: ``kind`` (fixed, prismatic, revolute, ...), the ``origin`` (4, 4) of the child's
    frame in the parent's at zero, the unit ``axis`` (3,) in the child's frame, the ``limits``
    (m or rad; None when absent), the ``effort`` limit (N) and a URDF ``mimic`` (joint,
    multiplier, offset)."""

    name: str
    kind: str
    parent: str
    child: str
    origin: NDArray[np.float64]
    axis: NDArray[np.float64]
    limits: tuple[float, float] | None = None
    effort: float = 0.0
    mimic: tuple[str, float, float] | None = None


@dataclass
class Model:
    """A robot description: its ``name``, the folder ``base`` its relative paths start from, its
    links by name and its joints."""

    name: str
    base: Path
    links: dict[str, Link]
    joints: list[Joint]


# -- parsing ------------------------------------------------------------------------------------
def _floats(text: str | None, n: int, what: str, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != n:
        raise FileFormatError(f"{what} must be {n} numbers, got {text!r}")
    return values


def _pose(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> NDArray[np.float64]:
    """(4, 4) from a translation and fixed-axis roll, pitch, yaw (URDF and SDF: Rz Ry Rx)."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = xyz
    return T


def _urdf_origin(el: ET.Element | None) -> NDArray[np.float64]:
    if el is None:
        return np.eye(4)
    zero = (0.0, 0.0, 0.0)
    return _pose(
        _floats(el.get("xyz"), 3, "origin xyz", zero), _floats(el.get("rpy"), 3, "origin rpy", zero)
    )


def _sdf_pose(el: ET.Element | None, where: str) -> NDArray[np.float64]:
    if el is None:
        return np.eye(4)
    if el.get("relative_to") or el.get("frame"):
        raise FileFormatError(
            f"{where}: <pose relative_to=...> (SDF 1.7+; frame= of 1.5) is not supported; give the pose in the "
            "SDF 1.6 convention (a link's in the model frame) or convert the file with gz sdf -p"
        )
    v = _floats(el.text, 6, f"{where} <pose>", (0.0,) * 6)
    return _pose(v[:3], v[3:])


def _geometry(el: ET.Element, origin: NDArray[np.float64], sdf: bool, where: str) -> Geom:
    g = el.find("geometry")
    shape = None if g is None else next(iter(g), None)
    if shape is None:
        raise FileFormatError(f"{where} has no <geometry> shape")
    kind = shape.tag

    def num(name: str) -> float:
        text = shape.findtext(name) if sdf else shape.get(name)
        return _floats(text, 1, f"{where} {kind} {name}", (math.nan,))[0]

    if kind == "box":
        text = shape.findtext("size") if sdf else shape.get("size")
        return Geom("box", origin, _floats(text, 3, f"{where} box size", (math.nan,) * 3))
    if kind == "cylinder":
        return Geom("cylinder", origin, (num("radius"), num("length")))
    if kind == "sphere":
        return Geom("sphere", origin, (num("radius"),))
    if kind == "mesh":
        uri = shape.findtext("uri") if sdf else shape.get("filename")
        scale = shape.findtext("scale") if sdf else shape.get("scale")
        s = _floats(scale, 3, f"{where} mesh scale", (1.0, 1.0, 1.0))
        return Geom("mesh", origin, mesh=(uri or "").strip(), scale=s)  # type: ignore[arg-type]
    raise FileFormatError(
        f"{where}: geometry <{kind}> is not supported (box, cylinder, sphere and mesh are); "
        "replace it by a box of the same extent"
    )


def _get(el: ET.Element, path: str, attr: str) -> str | None:
    sub = el.find(path)
    return None if sub is None else sub.get(attr)


def _urdf_joint(el: ET.Element) -> Joint:
    name, limit, mimic = el.get("name", ""), el.find("limit"), el.find("mimic")
    limits = None
    if limit is not None:
        lo, hi = (
            _floats(limit.get(k), 1, f"joint {name!r} {k}", (0.0,))[0] for k in ("lower", "upper")
        )
        limits = (lo, hi)
    effort = _floats(_get(el, "limit", "effort"), 1, f"joint {name!r} effort", (0.0,))[0]
    follows = None
    if mimic is not None:
        m = _floats(mimic.get("multiplier"), 1, f"joint {name!r} mimic multiplier", (1.0,))[0]
        o = _floats(mimic.get("offset"), 1, f"joint {name!r} mimic offset", (0.0,))[0]
        follows = (mimic.get("joint", ""), m, o)
    axis = _floats(_get(el, "axis", "xyz"), 3, f"joint {name!r} axis", (1.0, 0.0, 0.0))
    return Joint(
        name,
        el.get("type", ""),
        _get(el, "parent", "link") or "",
        _get(el, "child", "link") or "",
        _urdf_origin(el.find("origin")),
        np.asarray(axis, dtype=np.float64),
        limits,
        effort,
        follows,
    )


def _parse_urdf(root: ET.Element, base: Path) -> Model:
    links: dict[str, Link] = {}
    for el in root.iter("link"):
        name = el.get("name", "")
        mass = _floats(_get(el, "inertial/mass", "value"), 1, f"link {name!r} mass", (0.0,))[0]
        link = Link(name, mass)
        for part in ("collision", "visual"):
            for sub in el.iter(part):
                geom = _geometry(sub, _urdf_origin(sub.find("origin")), False, f"link {name!r}")
                getattr(link, part).append(geom)
        links[name] = link
    joints = [_urdf_joint(el) for el in root.iter("joint")]
    return Model(root.get("name", "robot"), base, links, joints)


def _parse_sdf(root: ET.Element, base: Path) -> Model:
    model = root.find("model")
    model = root.find("world/model") if model is None else model
    if model is None:
        raise FileFormatError("the SDF file has no <model>; give a file that describes the hand")
    if model.find("include") is not None:
        raise FileFormatError(
            "SDF <include> is not supported: give the file of the model that describes the hand"
        )
    links, frames = {}, {}
    for el in model.findall("link"):
        name = el.get("name", "")
        frames[name] = _sdf_pose(el.find("pose"), f"link {name!r}")
        link = Link(
            name, _floats(el.findtext("inertial/mass"), 1, f"link {name!r} mass", (0.0,))[0]
        )
        for part in ("collision", "visual"):
            for sub in el.findall(part):
                where = f"link {name!r} {part}"
                getattr(link, part).append(
                    _geometry(sub, _sdf_pose(sub.find("pose"), where), True, where)
                )
        links[name] = link
    joints = []
    for el in model.findall("joint"):
        name, parent, child = el.get("name", ""), el.findtext("parent"), el.findtext("child")
        parent, child = (parent or "").strip(), (child or "").strip()
        if parent == "world" and "world" not in frames:
            continue  # fixed to the world: the hand is below it
        if child not in frames or parent not in frames:
            raise FileFormatError(f"SDF joint {name!r} joins links that are not in the model")
        if el.find("axis/xyz") is not None and el.find("axis/xyz").get("expressed_in"):
            raise FileFormatError(f"SDF joint {name!r}: <xyz expressed_in> is not supported")
        X = _sdf_pose(el.find("pose"), f"joint {name!r}")  # the joint frame in the child's
        axis = np.asarray(_floats(el.findtext("axis/xyz"), 3, "axis", (1.0, 0.0, 0.0)))
        if (el.findtext("axis/use_parent_model_frame") or "0").strip() in ("1", "true"):
            axis = frames[child][:3, :3].T @ axis
        else:
            axis = X[:3, :3] @ axis
        lower, upper = el.findtext("axis/limit/lower"), el.findtext("axis/limit/upper")
        joints.append(
            Joint(
                name,
                el.get("type", ""),
                parent,
                child,
                np.linalg.inv(frames[parent]) @ frames[child],
                axis,
                None if lower is None or upper is None else (float(lower), float(upper)),
                float(el.findtext("axis/limit/effort") or 0.0),
            )
        )
    return Model(model.get("name", "model"), base, links, joints)


def load_description(path: str | Path) -> Model:
    """Read the URDF or SDF file at ``path`` (refused with a :class:`FileFormatError` naming what
    is wrong: a missing file, foreign XML, a joint between links that are not in the model)."""
    if not isinstance(path, str | os.PathLike):
        raise ValidationError(f"give the robot description's path, got {type(path).__name__}")
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(
            f"no robot description at {path}: give the path of a URDF or SDF file"
        )
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise FileFormatError(f"{path} is not well-formed XML ({exc}); give a URDF or SDF") from exc
    if root.tag == "robot":
        model = _parse_urdf(root, path.parent)
    elif root.tag == "sdf":
        model = _parse_sdf(root, path.parent)
    else:
        raise FileFormatError(f"{path} is neither URDF (<robot>) nor SDF (<sdf>): <{root.tag}>")
    for j in model.joints:
        n = float(np.linalg.norm(j.axis))
        if j.kind == "prismatic" and n < 1e-9:
            raise FileFormatError(f"prismatic joint {j.name!r} has a zero axis")
        j.axis = j.axis / max(n, 1e-12)
    return model


# -- geometry -----------------------------------------------------------------------------------
def _mesh_path(uri: str, model: Model, package_dirs: dict[str, Path]) -> Path:
    """The file of a mesh URI, looked for where ROS, Gazebo and PyBullet would find it."""
    rest, tried = uri, []
    for prefix in ("package://", "model://", "file://"):
        if uri.startswith(prefix):
            rest = uri[len(prefix) :]
    package, _, sub = rest.partition("/")
    if uri.startswith("file://") or Path(rest).is_absolute():
        tried.append(Path(rest))
    else:
        if package in package_dirs:
            tried.append(Path(package_dirs[package]) / sub)
        tried += [model.base / rest, model.base / sub]
        tried += [a / sub for a in model.base.parents if a.name == package]
    for candidate in tried:
        if candidate.is_file():
            return candidate
    raise FileFormatError(
        f"the mesh {uri!r} of the robot description is missing (looked at "
        f"{', '.join(str(t) for t in tried)}); put it there or pass "
        f"package_dirs={{{package!r}: FOLDER}}"
    )


def _corners(box: NDArray[np.float64]) -> NDArray[np.float64]:
    """(8, 3) corners of a centred box of sizes (3,)."""
    signs = np.array(np.meshgrid([-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5])).reshape(3, -1).T
    return signs * box


def extent(
    geom: Geom,
    T: NDArray[np.float64],
    model: Model,
    package_dirs: dict[str, Path],
    cache: dict[Path, NDArray[np.float64]],
) -> NDArray[np.float64]:
    """``[lo, hi]`` (2, 3): the exact axis-aligned box of ``geom`` placed by ``T`` (4, 4), the
    pose of its link in the box's frame (m). Meshes are read once per ``cache`` (a dict)."""
    X = T @ geom.origin
    R, c = X[:3, :3], X[:3, 3]
    if geom.kind in ("box", "mesh"):
        if geom.kind == "box":
            local = _corners(np.asarray(geom.size))
        else:
            local = _mesh_vertices(_mesh_path(geom.mesh, model, package_dirs), cache)
            local = local * np.asarray(geom.scale)
        points = local @ R.T + c
        return np.stack([points.min(axis=0), points.max(axis=0)])
    if geom.kind == "sphere":
        half = np.full(3, geom.size[0])
    else:  # a cylinder along its local z: |a_i| L / 2 + r sqrt(1 - a_i^2) per axis
        radius, length = geom.size
        a = R[:, 2]
        half = np.abs(a) * length / 2.0 + radius * np.sqrt(np.clip(1.0 - a * a, 0.0, None))
    if not np.all(np.isfinite(half)):
        raise FileFormatError(f"a {geom.kind} of the robot description lacks its dimensions")
    return np.stack([c - half, c + half])


def _mesh_vertices(path: Path, cache: dict[Path, NDArray[np.float64]]) -> NDArray[np.float64]:
    if path not in cache:
        if path.suffix.lower() not in _MESHES:
            raise FileFormatError(
                f"the mesh {path} is a {path.suffix} file, which gxprob cannot read (it reads "
                f"{', '.join(_MESHES)}); convert it, or give the link a <box> collision"
            )
        import open3d as o3d

        vertices = np.asarray(o3d.io.read_triangle_mesh(str(path)).vertices, dtype=np.float64)
        if len(vertices) == 0:
            raise FileFormatError(f"the mesh {path} holds no vertices; check the file")
        cache[path] = vertices
    return cache[path]
