"""Simulated counterparts' fields and asset files: what a stored spec may hold, and where the mesh
or URDF an imported spec names may live.

A spec of one of :mod:`gxprob.sim`'s kinds (``box``, ``cylinder``, ``mesh``, ``urdf``) is checked
field by field when it is stored (:func:`check_spec_fields`): a wrong type would otherwise only fail
when ``plan --execute`` builds the scene. Other kinds (another simulator's) are kept as JSON.

A pack is data from elsewhere: a ``path`` in its ``simulated`` entries would let it make
``plan --execute`` load any mesh or URDF of the machine. On import a relative path is taken
relative to the pack's folder and must stay in it; an absolute one must lie in the pack's folder or
in one of the user's declared asset roots (:func:`asset_roots`: the ``asset_roots`` argument of
``kb.load_pack`` and the :data:`ASSET_ROOTS_ENV` environment variable, a list of folders joined by
``os.pathsep``). The stored path is the resolved absolute one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from gxprob.errors import PackError, ValidationError

__all__ = ["ASSET_ROOTS_ENV", "SIM_KINDS", "asset_roots", "check_spec_fields", "confined_asset"]

#: The environment variable naming the folders (``os.pathsep``-separated) whose meshes and URDFs
#: an imported pack's simulated counterparts may name.
ASSET_ROOTS_ENV = "GXPROB_ASSET_ROOTS"
#: The kinds of :class:`gxprob.sim.jobs.ObjectSpec`; their fields are checked when stored.
SIM_KINDS = ("box", "cylinder", "mesh", "urdf")
_SIZES = {"box": 3, "cylinder": 2}
_SUFFIXES = {"mesh": (".obj", ".stl"), "urdf": (".urdf",)}
_FIELDS = {"kind", "size", "path", "scale", "mass", "friction", "position", "orientation", "name"}


def _number(value: object, what: str, *, low: float = 0.0, strict: bool = True) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (value <= low if strict else value < low):
        bound = f"> {low:g}" if strict else f">= {low:g}"
        raise ValidationError(f"the simulated counterpart's {what} must be a number {bound}")
    return float(value)


def _vector(value: object, n: int, what: str) -> None:
    if not isinstance(value, list) or len(value) != n:
        raise ValidationError(f"the simulated counterpart's {what} must be a list of {n} numbers")
    for v in value:
        _number(v, what, low=-math.inf)


def check_spec_fields(data: Mapping[str, Any]) -> None:
    """Check the fields of a spec of one of :data:`SIM_KINDS` (a JSON object, lists for tuples).

    ``size``: 3 positive extents for a box, (radius, height) for a cylinder (m), none for a mesh or
    URDF; ``path``: text ending ``.obj``/``.stl`` (mesh) or ``.urdf``, only for those;
    ``scale`` > 0; ``mass`` > 0 or null; ``friction`` >= 0 or null; ``position`` 3 numbers (m),
    ``orientation`` an xyzw quaternion of 4 numbers, not zero; ``name`` text or null.

    Raises
    ------
    ValidationError
        Naming the field and what it must be.
    """
    kind = data.get("kind")
    if kind not in SIM_KINDS:
        return
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise ValidationError(
            f"a {kind} counterpart has the fields {sorted(_FIELDS)}; got also {unknown[:5]}"
        )
    size = data.get("size", [])
    if kind in _SIZES:
        _vector(size, _SIZES[kind], "size")
        for v in size:
            _number(v, "size")
    elif size not in ([], None):
        raise ValidationError(f"a {kind} counterpart has no size (its file gives it), got one")
    path = data.get("path")
    if kind in _SUFFIXES:
        if not isinstance(path, str) or not path.lower().endswith(_SUFFIXES[kind]):
            raise ValidationError(
                f"a {kind} counterpart needs a path to a {' or '.join(_SUFFIXES[kind])} file"
            )
    elif path is not None:
        raise ValidationError(f"a {kind} counterpart has no path, got one")
    if "scale" in data:
        _number(data["scale"], "scale")
    for key, strict in (("mass", True), ("friction", False)):
        if data.get(key) is not None:
            _number(data[key], key, strict=strict)
    if data.get("position") is not None:
        _vector(data["position"], 3, "position")
    if data.get("orientation") is not None:
        _vector(data["orientation"], 4, "orientation (x, y, z, w)")
        if math.hypot(*data["orientation"]) < 1e-9:
            raise ValidationError("the simulated counterpart's orientation is a zero quaternion")
    if data.get("name") is not None and not isinstance(data["name"], str):
        raise ValidationError("the simulated counterpart's name must be text or null")


def asset_roots(extra: Iterable[str | os.PathLike[str]] | None = None) -> list[Path]:
    """The declared asset roots, resolved: ``extra`` then the :data:`ASSET_ROOTS_ENV` folders."""
    if isinstance(extra, str | os.PathLike):
        extra = [extra]
    named = [*(extra or ()), *os.environ.get(ASSET_ROOTS_ENV, "").split(os.pathsep)]
    roots = []
    for folder in named:
        if not isinstance(folder, str | os.PathLike) or not str(folder):
            if folder == "":
                continue
            raise ValidationError(f"an asset root is a folder path, got {folder!r}")
        roots.append(Path(folder).expanduser().resolve())
    return roots


def confined_asset(path: str, pack_root: Path, roots: list[Path], what: str) -> str:
    """The resolved absolute path of an imported spec's ``path``, if it lies in ``pack_root`` (a
    relative path is taken from there) or in one of ``roots``; else a :class:`PackError`."""
    if "\x00" in path:
        raise PackError(f"{what}: the asset path holds a NUL character")
    candidate = (pack_root / Path(path).expanduser()).resolve()
    relative = not Path(path).expanduser().is_absolute()
    allowed = [pack_root] if relative else [pack_root, *roots]
    if not any(candidate.is_relative_to(r) for r in allowed):
        where = "leaves the pack's folder" if relative else "is outside the pack's folder"
        raise PackError(
            f"{what}: its asset {path!r} {where} and the declared asset roots; copy the file "
            f"into the pack and name it relative to it, or declare its folder (kb.load_pack("
            f"..., asset_roots=[...]) or the {ASSET_ROOTS_ENV} environment variable)"
        )
    if not candidate.is_file():
        raise PackError(f"{what}: its asset {path!r} is not a file")
    return str(candidate)
