"""Pack format versions and the ``shape`` of a pack's object: a cylinder by its radius.

``format: gxprob-pack/2`` (what gxprob writes) gives a primitive's shape as
:data:`~gxprob.geometry.synthetic.SHAPE_FORMS` says: ``{kind: box, size: [x, y, z]}`` or
``{kind: cylinder, radius: R, height: H}`` (m). ``format: gxprob-pack/1`` (earlier releases) gave a
cylinder as ``size: [diameter, height]``; such a pack is still read, its cylinders converted on
read (``radius = diameter / 2``, exact in binary floating point), so that both give the same
objects. A cylinder with both a ``size`` and a ``radius`` or ``height``, a ``size`` under format 2,
a ``diameter``, or a dimension that is not a positive number is a
:class:`~gxprob.errors.PackError` saying what to write, raised while the pack is read, before
anything is imported. A shape of another kind is kept as given (for another simulator);
:meth:`gxprob.sim.ObjectSpec.from_shape` builds boxes and cylinders only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from gxprob.errors import PackError, ValidationError
from gxprob.geometry.synthetic import Primitive

__all__ = ["FORMAT_1", "PACK_FORMAT", "PACK_FORMATS", "SHAPES", "pack_version", "read_shape"]

FORMAT_1 = "gxprob-pack/1"
"""Earlier releases' packs: a cylinder's ``shape`` as ``size: [diameter, height]``."""
PACK_FORMAT = "gxprob-pack/2"
"""The format gxprob writes: a cylinder's ``shape`` as ``radius: R, height: H``."""
PACK_FORMATS = {FORMAT_1: 1, PACK_FORMAT: 2}
"""The format tags read, and their version numbers."""
_DIMENSIONS = ("size", "radius", "height", "diameter")
SHAPES = "shape: {kind: box, size: [x, y, z]} or {kind: cylinder, radius: R, height: H} (m, > 0)"
"""How a format-2 pack writes a primitive's shape (for messages)."""


def pack_version(tag: object) -> int:
    """The version number of a pack's ``format`` tag.

    Raises
    ------
    PackError
        Any other tag, naming the ones read.
    """
    if isinstance(tag, str) and tag in PACK_FORMATS:
        return PACK_FORMATS[tag]
    raise PackError(
        f"pack.yaml must declare format: {PACK_FORMAT} (or the older {FORMAT_1}), got {tag!r}"
    )


def _old_cylinder(shape: dict[str, Any], where: str) -> dict[str, Any]:
    """A format-1 cylinder (``size: [diameter, height]``) in format 2's terms."""
    size = shape["size"]
    ok = isinstance(size, Sequence) and not isinstance(size, str) and len(size) == 2
    if ok:
        ok = all(isinstance(v, int | float) and not isinstance(v, bool) for v in size)
    if not ok:
        raise PackError(
            f"{where}: a {FORMAT_1} cylinder's size is [diameter, height], two numbers (m), got "
            f"{size!r:.80}; or write radius: R, height: H under format: {PACK_FORMAT}"
        )
    rest = {k: v for k, v in shape.items() if k != "size"}
    return {**rest, "radius": float(size[0]) / 2.0, "height": float(size[1])}


def read_shape(raw: object, version: int, name: str) -> dict[str, Any]:
    """The ``shape`` of the pack object ``name`` in format 2's terms (a new dict).

    Parameters
    ----------
    raw : object
        The entry's ``shape`` as parsed (a mapping; empty for none).
    version : int
        The pack's format version (:func:`pack_version`).
    name : str
        The object's name, for messages.

    Returns
    -------
    dict
        ``{}``, ``{"kind": "box", "size": [x, y, z]}``, ``{"kind": "cylinder", "radius": r,
        "height": h}`` (other keys kept), or a shape of another kind as given.

    Raises
    ------
    PackError
        Saying what to write instead.
    """
    where = f"the shape of {name!r}"
    if not isinstance(raw, dict):
        raise PackError(f"{where} must be a mapping, got {type(raw).__name__}")
    shape = dict(raw)
    kind = shape.get("kind")
    if not shape or kind not in ("box", "cylinder"):
        return shape
    if kind == "cylinder" and "size" in shape:
        if "radius" in shape or "height" in shape or "diameter" in shape:
            raise PackError(
                f"{where} gives both a size and a radius or height; write radius: R, height: H "
                f"(m) only, under format: {PACK_FORMAT}"
            )
        if version >= 2:
            new = _old_cylinder(shape, where)
            raise PackError(
                f"{where}: under format: {PACK_FORMAT} a cylinder is given by its radius and "
                f"height, not a size; if its size {list(shape['size'])} is [diameter, height], "
                f"write radius: {new['radius']:g}, height: {new['height']:g}, or declare "
                f"format: {FORMAT_1}"
            )
        shape = _old_cylinder(shape, where)
    try:
        prim = Primitive.from_shape(shape)
    except ValidationError as exc:
        raise PackError(f"{where}: {exc}; a pack writes {SHAPES}") from None
    rest = {k: v for k, v in shape.items() if k not in _DIMENSIONS}
    return {**rest, **prim.to_shape()}
