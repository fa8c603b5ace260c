"""Meshes for the simulation: checking an OBJ/STL file and its convex decomposition, cached on disk.

PyBullet collides with convex shapes only, so a concave mesh becomes a set of convex hulls by
pybullet's VHACD (``pybullet.vhacd``). The result is cached under ``cache_dir() / "vhacd"``, keyed by
the SHA-256 of the mesh file and the decomposition parameters, so a mesh is decomposed once per
machine; the file is written atomically, so parallel workers may share the cache.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from gxprob import _lazy
from gxprob.errors import DegenerateGeometryError, FileFormatError

__all__ = [
    "MESH_SUFFIXES",
    "cache_dir",
    "convex_decomposition",
    "hull_volume",
    "quiet_stdout",
    "read_mesh",
    "vhacd_parts",
]

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".stl")
VHACD_RESOLUTION = 100_000
"""Voxel resolution of VHACD: enough for household objects at 1 mm scale, about a second each."""
_VHACD_VERSION = f"vhacd-r{VHACD_RESOLUTION}-v1"
MIN_VOLUME = 1e-9
"""A mesh whose convex hull encloses less than this (m^3, a 1 mm cube) has no volume."""


def cache_dir() -> Path:
    """Folder of gxprob's on-disk caches: ``$GXPROB_CACHE`` or ``~/.cache/gxprob``."""
    root = os.environ.get("GXPROB_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "gxprob"


def read_mesh(path: str | os.PathLike[str]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Read the vertices and triangles of an OBJ (polygons fan-triangulated) or STL file (open3d).

    Returns
    -------
    vertices : (V, 3) float64
    triangles : (T, 3) int64

    Raises
    ------
    FileFormatError
        The file does not exist, has another extension, or holds no triangles.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(
            f"mesh file {str(path)!r} does not exist; give the path of an OBJ or STL file"
        )
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise FileFormatError(
            f"mesh file {path.name!r} has extension {path.suffix!r}; add_mesh reads {MESH_SUFFIXES}, "
            "load a URDF with add_urdf"
        )
    if path.suffix.lower() == ".obj":
        vertices, triangles = _read_obj(path)
    else:
        o3d = _lazy.open3d()
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            mesh = o3d.io.read_triangle_mesh(
                str(path), enable_post_processing=False, print_progress=False
            )
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        triangles = np.asarray(mesh.triangles, dtype=np.int64)
    if len(vertices) == 0 or len(triangles) == 0:
        raise FileFormatError(
            f"mesh file {str(path)!r} holds no triangles (empty, truncated or not a mesh)"
        )
    if not np.all(np.isfinite(vertices)):
        raise FileFormatError(f"mesh file {str(path)!r} has vertices with NaN or inf")
    return vertices, triangles


def _read_obj(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (V, 3) and triangles (T, 3) of a Wavefront OBJ, polygons fan-triangulated.

    open3d's OBJ reader drops every face that is not a triangle, so a mesh of quads (the YCB pear's
    and nine other YCB collision meshes, written by CINEMA 4D) reads as empty and a mixed one loses
    its quads silently. Faces may be ``f 1 2 3``, ``f 1/1 2/2 3/3``, ``f 1//4 2//4 3//4`` or
    ``f 1/1/1 ...``, with negative (relative) indices; line ends may be CRLF.
    """
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise FileFormatError(f"cannot read mesh file {str(path)!r}: {exc}") from exc
    rows: list[list[str]] = []
    faces: list[list[int]] = []
    try:
        for line in text.splitlines():
            if line.startswith("v "):
                rows.append(line.split()[1:4])
            elif line.startswith("f "):
                idx = [int(tok.split("/", 1)[0]) for tok in line.split()[1:]]
                # 1-based; negative counts back from the vertices read so far
                faces.append([i - 1 if i > 0 else len(rows) + i for i in idx])
        vertices = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    except ValueError as exc:
        raise FileFormatError(f"mesh file {str(path)!r} is not a valid OBJ: {exc}") from exc
    by_size: dict[int, list[list[int]]] = {}
    for face in faces:
        if len(face) >= 3:
            by_size.setdefault(len(face), []).append(face)
    parts = []
    for n, group in sorted(by_size.items()):
        poly = np.asarray(group, dtype=np.int64)  # (F, n)
        k = np.arange(1, n - 1)
        # fan (0, k, k + 1) of each polygon: (F, n - 2, 3)
        fan = np.stack([np.repeat(poly[:, :1], n - 2, axis=1), poly[:, k], poly[:, k + 1]], axis=-1)
        parts.append(fan.reshape(-1, 3))
    triangles = np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.int64)
    if len(triangles) and (triangles.min() < 0 or triangles.max() >= len(vertices)):
        raise FileFormatError(
            f"mesh file {str(path)!r} has faces indexing missing vertices "
            f"(indices up to {int(triangles.max()) + 1}, {len(vertices)} vertices)"
        )
    return vertices, triangles


def hull_volume(vertices: NDArray[np.float64]) -> float:
    """Volume (m^3) of the convex hull of ``vertices`` (V, 3); 0 for flat or degenerate sets."""
    if len(vertices) < 4:
        return 0.0
    try:
        return float(ConvexHull(vertices).volume)
    except QhullError:
        return 0.0


def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    h.update(_VHACD_VERSION.encode())
    return h.hexdigest()[:24]


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


@contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send the process's file descriptor 1 to /dev/null for the duration (restored after)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def convex_decomposition(path: str | os.PathLike[str], cache: Path | None = None) -> Path:
    """Convex decomposition of a mesh by VHACD, as an OBJ of hulls (one object per hull), cached.

    Parameters
    ----------
    path : path-like
        OBJ or STL mesh (m).
    cache : Path, optional
        Cache folder; :func:`cache_dir` by default.

    Returns
    -------
    Path
        The decomposed OBJ in the cache.

    Raises
    ------
    FileFormatError
        Missing or unreadable mesh.
    DegenerateGeometryError
        The mesh encloses no volume (flat, a line, a point).
    """
    src = Path(path)
    vertices, triangles = read_mesh(src)
    if hull_volume(vertices) < MIN_VOLUME:
        raise DegenerateGeometryError(
            f"mesh {src.name!r} encloses no volume (its convex hull is flat or below {MIN_VOLUME} m^3); "
            "a graspable object needs a closed 3D surface, in metres"
        )
    folder = (cache or cache_dir()) / "vhacd"
    folder.mkdir(parents=True, exist_ok=True)
    key = _file_hash(src)
    out = folder / f"{key}.obj"
    if out.is_file() and out.stat().st_size > 0:
        log.debug("VHACD cache hit for %s -> %s", src, out)
        return out
    obj_in = src
    if src.suffix.lower() != ".obj":  # VHACD reads OBJ only
        obj_in = folder / f"{key}.input.obj"
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
        _atomic_write_text(obj_in, "\n".join(lines) + "\n")
    p = _lazy.pybullet()
    tmp = folder / f"{key}.{os.getpid()}.tmp.obj"
    log.info("convex decomposition of %s with VHACD (cached as %s)", src, out)
    log_file = folder / f"{key}.{os.getpid()}.log"
    with quiet_stdout():  # VHACD prints its progress on the C stdout
        p.vhacd(str(obj_in), str(tmp), str(log_file), resolution=VHACD_RESOLUTION)
    log_file.unlink(missing_ok=True)
    if not tmp.is_file() or tmp.stat().st_size == 0:
        raise FileFormatError(
            f"VHACD produced no hulls for {src.name!r}; check that it is a closed mesh"
        )
    tmp.replace(out)
    return out


_OBJECT = re.compile(r"^o\s", re.MULTILINE)


def vhacd_parts(path: Path) -> list[NDArray[np.float64]]:
    """Vertices (V_i, 3) of each hull in a decomposed OBJ (one ``o`` block a hull)."""
    text = path.read_text()
    blocks = _OBJECT.split(text) if _OBJECT.search(text) else [text]
    parts = []
    for block in blocks:
        rows = [line[2:].split()[:3] for line in block.splitlines() if line.startswith("v ")]
        if rows:
            parts.append(np.asarray(rows, dtype=np.float64))
    return parts
