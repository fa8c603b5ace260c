"""The object sets of an evaluation, each object with the rule that sets its mass, friction and scale.

A set is named by a string (``gxprob evaluate --objects SET``; several sets add up):

- ``pack``: the four objects of the paper2014 pack (boxes turned 0.4 rad about the vertical, so
  that two faces show, as the execution test places them);
- ``holdout``: the six held-out primitives of Table 2 (never trained on);
- ``ycb`` or ``ycb:NAME,NAME``: the YCB objects of ``$GXPROB_SHARED/datasets/ycb``
  (``../shared`` by default), their URDF's mass and friction; ``ycb:planner`` names the eight the
  built-in prototype dictionary is never trained on (``sim.ycb.PLANNER_EVALUATION``),
  ``ycb:table2`` the eleven the decomposition model is never trained on;
- ``procedural:A-B`` (or ``procedural:N``): PyBullet's procedural objects
  ``pybullet_data/random_urdfs/NNN`` with indices in ``[0, 499]``, at their own scale (largest
  extent 9-15 cm: household size already), mass (0.1 kg) and friction (1.0). Indices 500-999 are
  refused: they are kept out of every training and tuning run, so that a later check on them
  means something;
- ``folder:PATH`` (or a path to a folder): every ``.obj``, ``.stl`` and ``.urdf`` file in it
  (not recursive). A mesh is read in metres unless its largest extent exceeds
  :data:`MILLIMETRE_EXTENT` (then in millimetres: scale 0.001), its mass is
  ``DEFAULT_DENSITY`` (500 kg/m^3) times its convex hulls' volume and its friction
  ``DEFAULT_FRICTION`` (0.5); a URDF keeps its own.

:func:`resolve` never raises for a bad set or a bad file: each comes back as an
:class:`EvalObject` with ``skip`` saying why, so that the rest of the run goes on.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "KEPT_OUT",
    "MESH_SUFFIXES",
    "MILLIMETRE_EXTENT",
    "EvalObject",
    "resolve",
    "shared_dir",
]

KEPT_OUT = range(500, 1000)
"""Procedural objects never used, for training, tuning or evaluation here."""
MILLIMETRE_EXTENT = 2.0
"""A mesh whose largest extent exceeds this (in its file's units) is read in millimetres."""
MESH_SUFFIXES = (".obj", ".stl")


@dataclass(frozen=True)
class EvalObject:
    """One object of an evaluation: its name, its set and its ``ObjectSpec``, or why it is skipped.

    Attributes
    ----------
    name : str
        Unique within a run (``procedural 007``, ``YcbPear``, the file's stem).
    source : str
        The set it came from, as given.
    spec : ObjectSpec or None
        What a scene adds (None when skipped).
    skip : str
        Why the object is not evaluated (``""`` when it is).
    """

    name: str
    source: str
    spec: Any = None
    skip: str = ""


def shared_dir() -> Path:
    """``$GXPROB_SHARED``, or ``../shared`` beside the working directory's checkout."""
    env = os.environ.get("GXPROB_SHARED")
    return Path(env) if env else Path.cwd().parent / "shared"


def _pack() -> list[EvalObject]:
    from gxprob import sim
    from gxprob.knowledge.packs import read_pack

    out = []
    for obj in read_pack("paper2014").objects:
        name, shape = obj.name, obj.shape
        yaw = (0.0, 0.0, math.sin(0.2), math.cos(0.2)) if shape["kind"] == "box" else None
        spec = sim.ObjectSpec.from_shape(shape, orientation=yaw, name=name)
        out.append(EvalObject(name, "pack", spec))
    return out


def _holdout() -> list[EvalObject]:
    from gxprob.decomposition.campaign.objects import holdout_primitives

    return [EvalObject(s.name, "holdout", s) for s in holdout_primitives()]


def _ycb(source: str, names: str) -> list[EvalObject]:
    from gxprob.errors import FileFormatError
    from gxprob.sim.ycb import ycb_object

    root = shared_dir() / "datasets" / "ycb"
    if not root.is_dir():
        return [EvalObject(source, source, skip=f"no YCB folder at {root} (set GXPROB_SHARED)")]
    from gxprob.decomposition.campaign.objects import TEST_YCB
    from gxprob.sim.ycb import PLANNER_EVALUATION

    named = {"planner": PLANNER_EVALUATION, "table2": TEST_YCB}
    wanted = (
        list(named.get(names, ()))
        or [n for n in names.split(",") if n]
        or sorted(p.name for p in root.iterdir() if (p / "model.urdf").is_file())
    )
    out = []
    for name in wanted:
        try:
            out.append(EvalObject(name, source, ycb_object(root, name)))
        except FileFormatError as exc:
            out.append(EvalObject(name, source, skip=str(exc)))
    return out


def _procedural(source: str, span: str) -> list[EvalObject]:
    from gxprob import sim

    m = re.fullmatch(r"(\d+)(?:-(\d+))?", span)
    if m is None:
        return [EvalObject(source, source, skip="write procedural:A-B, indices in [0, 499]")]
    lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
    if lo > hi:
        return [EvalObject(source, source, skip=f"empty range {lo}-{hi}: write A-B with A <= B")]
    if hi >= KEPT_OUT.start:
        return [
            EvalObject(
                source,
                source,
                skip="procedural objects 500-999 are kept out of every training, tuning and "
                "evaluation run here; use indices in [0, 499]",
            )
        ]
    import pybullet_data

    root = Path(pybullet_data.getDataPath()) / "random_urdfs"
    out = []
    for k in range(lo, hi + 1):
        path = root / f"{k:03d}" / f"{k:03d}.urdf"
        name = f"procedural {k:03d}"
        if path.is_file():
            out.append(EvalObject(name, source, sim.ObjectSpec.urdf(str(path), name=name)))
        else:
            out.append(EvalObject(name, source, skip=f"{path} does not exist"))
    return out


def _mesh_object(path: Path, source: str) -> EvalObject:
    from gxprob import sim
    from gxprob.errors import GxprobError
    from gxprob.sim.mesh import read_mesh

    try:
        vertices, faces = read_mesh(path)
    except GxprobError as exc:
        return EvalObject(path.stem, source, skip=str(exc))
    if len(faces) == 0:
        return EvalObject(path.stem, source, skip=f"{path.name} has no triangles")
    extent = float((vertices.max(axis=0) - vertices.min(axis=0)).max())
    scale = 0.001 if extent > MILLIMETRE_EXTENT else 1.0
    return EvalObject(path.stem, source, sim.ObjectSpec.mesh(str(path), scale, name=path.stem))


def _folder(source: str, folder: str) -> list[EvalObject]:
    root = Path(folder).expanduser()
    if not root.is_dir():
        return [EvalObject(source, source, skip=f"{root} is not a folder")]
    files = sorted(
        p for p in root.iterdir() if p.suffix.lower() in (*MESH_SUFFIXES, ".urdf") and p.is_file()
    )
    if not files:
        return [EvalObject(source, source, skip=f"{root} holds no .obj, .stl or .urdf file")]
    return [
        EvalObject(p.stem, source, _urdf(p))
        if p.suffix.lower() == ".urdf"
        else _mesh_object(p, source)
        for p in files
    ]


def _urdf(path: Path) -> Any:
    from gxprob import sim

    return sim.ObjectSpec.urdf(str(path), name=path.stem)


def resolve(sets: list[str] | tuple[str, ...]) -> list[EvalObject]:
    """The objects of the named sets, in order; an unknown set or a bad file is an entry with
    ``skip`` set (module docstring), never an exception. Names repeated across sets get a
    ``#2``, ``#3`` suffix."""
    out: list[EvalObject] = []
    for source in sets:
        kind, _, arg = str(source).partition(":")
        if kind == "pack" and not arg:
            found = _pack()
        elif kind == "holdout" and not arg:
            found = _holdout()
        elif kind == "ycb":
            found = _ycb(source, arg)
        elif kind == "procedural":
            found = _procedural(source, arg)
        elif kind == "folder" or (not arg and Path(source).expanduser().is_dir()):
            found = _folder(source, arg if kind == "folder" else source)
        else:
            found = [
                EvalObject(
                    str(source),
                    str(source),
                    skip="unknown object set: use pack, holdout, ycb[:NAMES], procedural:A-B "
                    "or folder:PATH",
                )
            ]
        out.extend(found)
    seen: dict[str, int] = {}
    unique = []
    for o in out:
        seen[o.name] = seen.get(o.name, 0) + 1
        name = o.name if seen[o.name] == 1 else f"{o.name}#{seen[o.name]}"
        unique.append(o if name == o.name else EvalObject(name, o.source, o.spec, o.skip))
    return unique
