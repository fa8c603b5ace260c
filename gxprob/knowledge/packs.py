"""Knowledge packs: folders of objects (views as arrays), tasks and demonstrations to import.

A pack is a folder with ``pack.yaml`` (read with a safe YAML loader that refuses aliases) and the ``.npz`` views it names
(read with ``allow_pickle=False``); no file in a pack can run code, and no path in it may leave the
pack's folder. Packs shipped with gxprob live in ``kb/`` and are installed as ``gxprob._kb``.

``pack.yaml``::

    format: gxprob-pack/2
    name: paper2014
    objects:
      - name: salt cylinder
        views: [views/salt_cylinder.npz]
        shape: {kind: cylinder, radius: 0.03956, height: 0.14346}  # optional; boxes size: [x, y, z]
        simulated: {kind: box, size: [0.06, 0.06, 0.12], ...}  # optional: kb.simulated(obj)
    scenarios:                      # named sets of demonstrations
      fig6:
        demonstrations:
          - {task: shake, object: salt cylinder, fraction: 0.46}
          - {task: pour, object: mashed potato cuboid, afforded: false}
    default_scenario: fig6

``shape`` is a box's extents or a cylinder's radius and height (m); a ``format: gxprob-pack/1``
pack gave a cylinder as ``size: [diameter, height]`` and is still read, converted
(:mod:`gxprob.knowledge.pack_shapes`). ``simulated`` is the object's simulated counterpart as
:meth:`KnowledgeBase.simulated <gxprob.knowledge.base.KnowledgeBase.simulated>` returns it
(``kb export`` writes it); importing sets it. A ``path`` in it (a mesh or URDF) is relative to the
pack's folder and stays in it, or absolute inside a declared asset root
(:mod:`gxprob.knowledge.assets`); ``kb export`` writes the absolute path of the exporting machine,
so declare that folder on import.
"""

from __future__ import annotations

import copy
import importlib.resources
import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from gxprob.errors import FileFormatError, GxprobError, PackError
from gxprob.geometry.cloud_io import read_npz_arrays
from gxprob.geometry.pointcloud import PointCloud
from gxprob.knowledge.assets import asset_roots as asset_roots_of
from gxprob.knowledge.assets import confined_asset
from gxprob.knowledge.pack_shapes import PACK_FORMAT, pack_version, read_shape
from gxprob.knowledge.records import Demonstration, validate_name, validate_simulated

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase

__all__ = ["PACK_FORMAT", "Pack", "PackObject", "available_packs", "load_pack", "read_pack"]

log = logging.getLogger(__name__)

#: Largest pack.yaml read (bytes); a pack description is small.
MAX_PACK_YAML = 1 << 20


@dataclass(frozen=True)
class PackObject:
    """One object of a pack: its name, view files, optional shape (format 2's terms, whatever the
    pack's format: :func:`~gxprob.knowledge.pack_shapes.read_shape`) and simulated counterpart."""

    name: str
    views: tuple[Path, ...]
    shape: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    simulated: dict[str, Any] | None = None


@dataclass(frozen=True)
class Pack:
    """A parsed, validated pack (nothing imported yet)."""

    name: str
    root: Path
    objects: tuple[PackObject, ...]
    scenarios: dict[str, tuple[dict[str, Any], ...]]
    default_scenario: str | None
    description: str = ""
    trials: tuple[dict[str, Any], ...] = ()
    version: int = 2  # of the file's format (its shapes are read into format 2's terms)

    def object(self, name: str) -> PackObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise PackError(f"pack {self.name!r} has no object {name!r}")


def _shipped_root() -> Path:
    return Path(str(importlib.resources.files("gxprob._kb")))


def available_packs() -> list[str]:
    """Names of the packs shipped with gxprob."""
    root = _shipped_root()
    return sorted(p.name for p in root.iterdir() if (p / "pack.yaml").is_file())


def _resolve_root(name: str | Path) -> Path:
    if isinstance(name, Path) or (isinstance(name, str) and ("/" in name or "\\" in name)):
        root = Path(name).expanduser()
    elif isinstance(name, str) and name and name not in {".", ".."}:
        root = _shipped_root() / name
    else:
        raise PackError(f"a pack is named by a shipped pack name or a folder path, got {name!r}")
    if not (root / "pack.yaml").is_file():
        raise PackError(
            f"no pack at {root} (no pack.yaml); shipped packs: {available_packs()}, or give a folder"
        )
    return root.resolve()


def _inside(root: Path, relative: object, what: str, suffix: str = ".npz") -> Path:
    if not isinstance(relative, str) or not relative or "\x00" in relative:
        raise PackError(
            f"{what} must be a relative path string without NUL bytes, got {relative!r}"
        )
    path = (root / relative).resolve()
    if not path.is_relative_to(root):
        raise PackError(
            f"{what} {relative!r} leaves the pack's folder; packs may only name their own files"
        )
    if path.suffix != suffix:
        raise PackError(f"{what} {relative!r} must be a {suffix} file")
    if not path.is_file():
        raise PackError(f"{what} {relative!r} does not exist in the pack")
    return path


def _mapping(value: object, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise PackError(f"{what} must be a mapping, got {type(value).__name__}")
    return value


def _pack_object(root: Path, i: int, entry: object, roots: list[Path], version: int) -> PackObject:
    """The ``i``-th entry of a pack's ``objects`` list, checked; a simulated counterpart's asset
    path confined to the pack or the asset ``roots`` (:mod:`~gxprob.knowledge.assets`)."""
    entry = _mapping(entry, f"objects[{i}]")
    try:
        obj_name = validate_name(entry.get("name"), "object")
    except GxprobError as exc:
        raise PackError(f"objects[{i}]: {exc}") from exc
    views = entry.get("views", [])
    if not isinstance(views, list) or not views:
        raise PackError(f"object {obj_name!r} needs a non-empty list of views")
    paths = tuple(_inside(root, v, f"view of {obj_name!r}") for v in views)
    simulated = entry.get("simulated")
    if simulated is not None:
        try:
            simulated = validate_simulated(_mapping(simulated, f"simulated of {obj_name!r}"))
        except GxprobError as exc:
            raise PackError(f"object {obj_name!r}: {exc}") from exc
        if isinstance(simulated.get("path"), str):
            where = f"the simulated counterpart of {obj_name!r}"
            simulated["path"] = confined_asset(simulated["path"], root, roots, where)
    return PackObject(
        name=obj_name,
        views=paths,
        shape=read_shape(entry.get("shape", {}), version, obj_name),
        info=_mapping(entry.get("info", {}), f"info of {obj_name!r}"),
        simulated=simulated,
    )


def _scenarios(
    doc: dict[str, Any], names: set[str], root: Path
) -> dict[str, tuple[dict[str, Any], ...]]:
    """The pack's scenarios, each a tuple of checked demonstrations of the objects ``names``; a
    demonstration's ``part`` (a file of the pack) is read when the pack is loaded."""
    scenarios: dict[str, tuple[dict[str, Any], ...]] = {}
    for key, body in _mapping(doc.get("scenarios", {}), "scenarios").items():
        body = _mapping(body, f"scenario {key!r}")
        demos = body.get("demonstrations", [])
        if not isinstance(demos, list):
            raise PackError(f"scenario {key!r}: demonstrations must be a list")
        checked = []
        for j, demo in enumerate(demos):
            demo = _mapping(demo, f"scenario {key!r} demonstration {j}")
            unknown = set(demo) - {"task", "object", "fraction", "afforded", "pose", "part"}
            if unknown:
                raise PackError(
                    f"scenario {key!r} demonstration {j}: unknown fields {sorted(unknown)}"
                )
            if demo.get("object") not in names:
                raise PackError(
                    f"scenario {key!r} demonstration {j}: unknown object {demo.get('object')!r}"
                )
            if "part" in demo:
                if "pose" not in demo:
                    raise PackError(f"scenario {key!r} demonstration {j}: a part needs its pose")
                demo = {**demo, "part": _inside(root, demo["part"], f"part of demonstration {j}")}
            try:
                Demonstration(
                    task=demo.get("task"),
                    object=demo["object"],
                    grasp=demo["pose"] if "pose" in demo else demo.get("fraction"),
                    afforded=demo.get("afforded", True),
                )
            except GxprobError as exc:
                raise PackError(f"scenario {key!r} demonstration {j}: {exc}") from exc
            checked.append(demo)
        scenarios[str(key)] = tuple(checked)
    return scenarios


MAX_PART_FILE = 4 << 20
"""Largest part file of a pack (bytes): a part holds a few hundred kernels."""
#: Most kernels a part file may declare (checked in its array headers before decompressing).
MAX_PART_KERNELS = 100_000
_PART_ARRAYS: dict[str, tuple[int | None, ...]] = {
    "points": (None, 3),
    "normals": (None, 3),
    "weights": (None,),
    "bandwidths": (2,),
}


def write_part(part: Any, path: Path) -> None:
    """Save a demonstration's part (grasp frame) as ``.npz``: positions, normals, weights and the
    two bandwidths."""
    np.savez_compressed(
        path,
        points=part.locations,
        normals=part.normals,
        weights=part.weights,
        bandwidths=np.array([part.loc_h, part.ori_h]),
    )


def read_part(path: Path) -> Any:
    """The part of :func:`write_part` (``np.load(allow_pickle=False)``, size-checked)."""
    if path.stat().st_size > MAX_PART_FILE:
        raise PackError(f"{path} is larger than {MAX_PART_FILE} bytes; is it a part file?")
    try:
        with path.open("rb") as f:
            data = f.read(MAX_PART_FILE + 1)
        if len(data) > MAX_PART_FILE:
            raise PackError(f"{path} grew past {MAX_PART_FILE} bytes while read; refused")
        z = read_npz_arrays(
            data, str(path), _PART_ARRAYS, required=tuple(_PART_ARRAYS), max_rows=MAX_PART_KERNELS
        )
        from gxprob.distributions.surface_density import SurfaceDensity

        h, o = (float(v) for v in z["bandwidths"])
        return SurfaceDensity(z["points"], z["normals"], h, o, z["weights"])
    except PackError:
        raise
    except (OSError, KeyError, ValueError, GxprobError) as exc:
        raise PackError(
            f"{path} is not a part file of a pack ({exc}); export the pack again"
        ) from exc


#: Largest trials file of a pack (bytes).
MAX_TRIALS_FILE = 64 << 20


def _trials(doc: dict[str, Any], root: Path) -> tuple[dict[str, Any], ...]:
    """The pack's ``trials``: a list, or the name of a ``.json`` file of the pack holding one
    (``kb export`` writes ``trials.json``); each ``{"result": <a trial's to_dict()>}`` with a
    boolean ``success``. The rest is checked by ``kb.record_trial`` on import."""
    raw = doc.get("trials", [])
    if isinstance(raw, str):
        path = _inside(root, raw, "the trials file", suffix=".json")
        if path.stat().st_size > MAX_TRIALS_FILE:
            raise PackError(f"{path} is larger than {MAX_TRIALS_FILE} bytes; refused")
        try:
            raw = json.loads(path.read_bytes())
        except (ValueError, RecursionError) as exc:
            raise PackError(f"{path} is not JSON ({type(exc).__name__})") from None
    if not isinstance(raw, list):
        raise PackError("trials must be a list, or the name of a .json file of the pack")
    out = []
    for j, entry in enumerate(raw):
        result = _mapping(_mapping(entry, f"trial {j}").get("result"), f"trial {j}'s result")
        if not isinstance(result.get("success"), bool):
            raise PackError(f"trial {j}: its result needs success: true or false")
        out.append(result)
    return tuple(out)


class _ImportedTrial:
    """A stored trial result as ``kb.record_trial`` takes it (``to_dict``, ``success``, ...)."""

    def __init__(self, data: dict[str, Any]) -> None:
        self._data = data
        self.success = data["success"]
        self.task = data.get("task")
        self.object_name = data.get("object_name")

    def to_dict(self) -> dict[str, Any]:
        return copy.deepcopy(self._data)


def _import_trials(kb: KnowledgeBase, pack: Pack) -> int:
    """Record the pack's trials once each (``info["pack_source"]`` names them), after its
    demonstrations: a planned grasp's provenance is moved to this knowledge base (its id and the
    object's id here), since the prototypes it names were taught by the same demonstrations."""
    from gxprob.grasp import PROVENANCE

    seen = {(t.get("info") or {}).get("pack_source") for t in kb.trials()}
    added = 0
    for j, result in enumerate(pack.trials):
        source = f"pack:{pack.name}/trials/{j}"
        if source in seen:
            continue
        data = copy.deepcopy(result)
        info = data.get("info")
        info = dict(info) if isinstance(info, dict) else {}
        provenance = info.get(PROVENANCE)
        if isinstance(provenance, dict):
            name = provenance.get("object")
            known = {o.name: o.id for o in kb.objects()}
            info[PROVENANCE] = {**provenance, "kb": kb.id, "object_id": known.get(name)}
        info["pack_source"] = source
        data["info"] = info
        try:
            kb.record_trial(_ImportedTrial(data))
        except GxprobError as exc:
            raise PackError(f"pack {pack.name!r}, trial {j}: {exc}") from exc
        added += 1
    return added


class _NoAliasSafeLoader(yaml.SafeLoader):
    """yaml's safe loader without anchors and aliases: a pack has no use for them, and ~1 KB of
    nested aliases expands to gigabytes ("billion laughs")."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f"an alias at line {mark.line + 1}: packs may not use aliases")
        return super().compose_node(parent, index)


def _read_pack_yaml(root: Path) -> Any:
    """``root/pack.yaml`` parsed: a regular file inside the pack (no symlink out of it), its size
    checked before it is read, no aliases; an error names the file, never its content."""
    path = root / "pack.yaml"
    where = str(path)
    if not path.resolve().is_relative_to(root) or not path.resolve().is_file():
        raise PackError(f"{where} is a link out of the pack's folder (or not a file); refused")
    size = path.stat().st_size
    if size > MAX_PACK_YAML:
        raise PackError(f"{where} is {size} bytes, larger than {MAX_PACK_YAML}; is it a pack?")
    with path.open("rb") as f:
        raw = f.read(MAX_PACK_YAML + 1)
    if len(raw) > MAX_PACK_YAML:  # it grew since the stat
        raise PackError(f"{where} is larger than {MAX_PACK_YAML} bytes; is it a pack?")
    try:
        return yaml.load(raw, Loader=_NoAliasSafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).split("\n")[0]
        raise PackError(f"{where} is not valid YAML{at}: {problem}") from None


def read_pack(
    name: str | Path, asset_roots: Sequence[str | os.PathLike[str]] | None = None
) -> Pack:
    """Parse and validate a pack without importing it.

    ``asset_roots``: folders besides the pack's own whose meshes and URDFs its simulated
    counterparts may name (with those of the ``GXPROB_ASSET_ROOTS`` environment variable; see
    :mod:`gxprob.knowledge.assets`).

    Raises
    ------
    PackError
        Malformed YAML, a wrong format tag, paths that leave the pack, a shape that is not
        :data:`~gxprob.geometry.synthetic.SHAPE_FORMS` (a cylinder's ``size`` under format 2),
        unknown objects in a scenario, or bad demonstration fields.
    """
    root = _resolve_root(name)
    doc = _read_pack_yaml(root)
    doc = _mapping(doc, "pack.yaml")
    version = pack_version(doc.get("format"))
    pack_name = validate_name(doc.get("name", root.name), "pack")
    raw_objects = doc.get("objects", [])
    if not isinstance(raw_objects, list):
        raise PackError("objects must be a list")
    roots = asset_roots_of(asset_roots)
    objects = [_pack_object(root, i, o, roots, version) for i, o in enumerate(raw_objects)]
    names = {o.name for o in objects}
    if len(names) != len(objects):
        raise PackError("object names in a pack must be unique")
    scenarios = _scenarios(doc, names, root)
    trials = _trials(doc, root)
    default = doc.get("default_scenario")
    if default is not None and default not in scenarios:
        raise PackError(f"default_scenario {default!r} is not one of {sorted(scenarios)}")
    return Pack(
        name=pack_name,
        root=root,
        objects=tuple(objects),
        scenarios=scenarios,
        default_scenario=default,
        description=str(doc.get("description", "")),
        trials=trials,
        version=version,
    )


def load_pack(
    kb: KnowledgeBase,
    name: str | Path,
    scenario: str | None = None,
    asset_roots: Sequence[str | os.PathLike[str]] | None = None,
) -> dict[str, int]:
    """Import a pack into ``kb``: its objects' views, then one scenario's demonstrations.

    Idempotent: an object already in the knowledge base gets only the pack's views beyond those it
    holds (none on a second import; the rest after an interrupted one), and demonstrations
    carry a source key (``pack:<name>/<scenario>/<index>``) so that a second import adds nothing.
    Everything is read and validated before the first write.

    Parameters
    ----------
    kb : KnowledgeBase
    name : str or Path
        A shipped pack name (see :func:`available_packs`) or a pack folder.
    scenario : str, optional
        Which demonstrations to teach (the pack's ``default_scenario`` when None; ``"none"`` for
        objects only).
    asset_roots : sequence of paths, optional
        See :func:`read_pack`.

    Returns
    -------
    dict
        ``{"objects": new objects, "views": new views, "demonstrations": new demonstrations}``.
    """
    pack = read_pack(name, asset_roots)
    if scenario is None:
        scenario = pack.default_scenario
    if scenario not in (None, "none") and scenario not in pack.scenarios:
        raise PackError(
            f"pack {pack.name!r} has no scenario {scenario!r}; it has {sorted(pack.scenarios)}"
        )
    # an object already holding n views gets the pack's views after the n-th: a second import adds
    # nothing, and an import interrupted between two views of one object resumes where it stopped
    known = {o.name: o.n_views for o in kb.objects()}
    for obj in pack.objects:
        before = kb.simulated(obj.name) if obj.name in known else None
        if obj.simulated is not None and before is not None and before != obj.simulated:
            raise PackError(
                f"pack {pack.name!r}: object {obj.name!r} is already in the knowledge base with "
                "another simulated counterpart; import the pack into a new knowledge base, or "
                "change the counterpart with kb.set_simulated first"
            )
    clouds: dict[str, list[PointCloud]] = {}
    for obj in pack.objects:
        missing = obj.views[known.get(obj.name, 0) :]
        if not missing:
            continue
        try:
            clouds[obj.name] = [PointCloud.from_file(p) for p in missing]
        except (FileFormatError, GxprobError) as exc:
            raise PackError(f"pack {pack.name!r}, object {obj.name!r}: {exc}") from exc
    counts = {"objects": 0, "views": 0, "demonstrations": 0}
    for obj in pack.objects:
        for cloud in clouds.get(obj.name, []):
            kb.observe(cloud, obj.name)
            counts["views"] += 1
        counts["objects"] += obj.name in clouds and obj.name not in known
        if obj.simulated is not None and kb.simulated(obj.name) != obj.simulated:
            kb.set_simulated(obj.name, obj.simulated)
    if scenario in (None, "none"):
        return counts
    before = len(kb.demonstrations(current=False))
    for j, demo in enumerate(pack.scenarios[scenario]):
        kb.teach(
            Demonstration(
                task=demo["task"],
                object=demo["object"],
                grasp=demo["pose"] if "pose" in demo else demo.get("fraction"),
                afforded=demo.get("afforded", True),
                source=f"pack:{pack.name}/{scenario}/{j}",
                part=read_part(demo["part"]) if "part" in demo else None,
            )
        )
    counts["demonstrations"] = len(kb.demonstrations(current=False)) - before
    if pack.trials:
        counts["trials"] = _import_trials(kb, pack)
    log.info("loaded pack %s (scenario %s): %s", pack.name, scenario, counts)
    return counts
