"""A knowledge base's own prototype dictionary, with the provenance of every prototype: the
gripper constraints of Hjelm et al. 2014 (sec. III-C, IV-C) learned from the grasps the teacher shows.

A knowledge base starts from the built-in dictionary (``kb/prototypes``) or from none
(``KnowledgeBase.open(..., prototypes="empty")``). Every demonstration with a pose adds the part
under the hand (:func:`~gxprob.models.prototypes.extract_part`, carried in its ``teach`` event) by
the dictionary's assignment rule: it joins the most similar prototype or opens a new one. The
similarities are batched (:mod:`gxprob.models.part_similarity`), the prototypes' own correlation
terms cached, so a teach costs one density preparation and one evaluation.

Snapshots: ``prototype/<k>`` for every prototype a demonstration touched: its count, the
demonstration that opened it (``None`` for a built-in one) and those that joined it, and, for one
a demonstration opened, its part and grasp. A built-in prototype no demonstration joined has no
snapshot: it is the package's.
"""

from __future__ import annotations

import base64
import binascii
import copy
import functools
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from gxprob.errors import KnowledgeBaseError, ValidationError
from gxprob.hand import GripperSpec

if TYPE_CHECKING:  # torch and pyro load when the dictionary is first used, not at open
    from gxprob.distributions.surface_density import SurfaceDensity
    from gxprob.models.prototypes import PrototypeDictionary

__all__ = [
    "PROTOTYPE_STARTS",
    "PrototypeBook",
    "builtin_dictionary",
    "part_from_payload",
    "part_payload",
]

PROTOTYPE_STARTS = ("builtin", "empty")
"""What a new knowledge base's dictionary starts from."""


def part_payload(part: SurfaceDensity) -> dict[str, Any]:
    """The JSON form of a part in an event and a snapshot: its ``(N, 6)`` positions and normals in
    the grasp frame as little-endian float32 in base64 (a tenth of a micrometre is below any
    bandwidth, and one string encodes fast), its bandwidths, and its weights when they are not
    all equal."""
    rows = np.hstack([part.locations, part.normals]).astype("<f4")
    out: dict[str, Any] = {
        "n": int(rows.shape[0]),
        "kernels": base64.b64encode(rows.tobytes()).decode("ascii"),
        "loc_h": part.loc_h,
        "ori_h": part.ori_h,
    }
    w = part.weights
    if w.size and not np.all(w == w[0]):
        out["weights"] = w.tolist()
    return out


def part_from_payload(data: Mapping[str, Any]) -> SurfaceDensity:
    """The part of :func:`part_payload`. The float32 normals stay unit within the densities'
    tolerance, so that encoding a decoded part gives the same payload again."""
    try:
        raw = base64.b64decode(str(data["kernels"]), validate=True)
        rows = np.frombuffer(raw, dtype="<f4").astype(np.float64).reshape(int(data["n"]), 6)
    except (KeyError, ValueError, TypeError, binascii.Error) as exc:
        raise ValidationError(f"a stored part does not decode: {exc}") from exc
    from gxprob.distributions.surface_density import SurfaceDensity

    return SurfaceDensity(
        rows[:, :3], rows[:, 3:], data["loc_h"], data["ori_h"], data.get("weights")
    )


@functools.cache
def builtin_dictionary() -> PrototypeDictionary:
    """The shipped dictionary (:meth:`PrototypeDictionary.builtin`), read once per process; every
    knowledge base's book starts from a copy (the parts are shared, read-only)."""
    from gxprob.models.prototypes import PrototypeDictionary

    return PrototypeDictionary.builtin()


class PrototypeBook:
    """The dictionary and who made it: per prototype the demonstration that opened it and those
    that joined it.

    Parameters
    ----------
    start : {"builtin", "empty"}
        The dictionary a new knowledge base starts from.
    gripper : GripperSpec, optional
        The hand an empty dictionary is made for.
    """

    def __init__(self, start: str = "builtin", gripper: GripperSpec | None = None) -> None:
        if start not in PROTOTYPE_STARTS:
            raise ValidationError(
                f"prototypes must be one of {PROTOTYPE_STARTS} (what a new knowledge base's "
                f"dictionary starts from), got {start!r}"
            )
        from gxprob.models.prototypes import PrototypeDictionary

        self.start = start
        if start == "builtin":
            self.dictionary = builtin_dictionary().copy()
        elif gripper is None:
            raise ValidationError("an empty prototype dictionary needs the knowledge base's hand")
        else:
            self.dictionary = PrototypeDictionary(gripper=gripper)
        self.n_builtin = len(self.dictionary)
        #: per prototype: the demonstration that opened it (None: shipped)
        self.opened_by: list[int | None] = [None] * self.n_builtin
        #: per prototype: the demonstrations whose parts joined it (its opener included)
        self.joined: list[list[int]] = [[] for _ in range(self.n_builtin)]
        self._self_terms: list[float | None] = [None] * self.n_builtin

    def __len__(self) -> int:
        return len(self.dictionary)

    # -- teaching ---------------------------------------------------------------------------------
    def _own_terms(self) -> np.ndarray:
        from gxprob.models.part_similarity import self_correlation

        parts = self.dictionary.parts
        for k, value in enumerate(self._self_terms):
            if value is None:
                self._self_terms[k] = self_correlation(parts[k])
        return np.array(self._self_terms, dtype=np.float64)

    def add(self, part: SurfaceDensity, pose: np.ndarray, demo_id: int) -> int:
        """Assign a demonstration's part by the dictionary's rule; returns its prototype."""
        from gxprob.models.part_similarity import similarities

        d = self.dictionary
        s = similarities(part, d.parts, self._own_terms())
        k = d.assign_from_similarities(s)
        d.add_assigned(k, part, pose)
        if k == len(self.opened_by):
            self.opened_by.append(demo_id)
            self.joined.append([])
            self._self_terms.append(None)
        self.joined[k].append(demo_id)
        return k

    def planning_dictionary(self) -> PrototypeDictionary:
        """A copy of the dictionary for planning, whose usage weighs the shipped training parts
        as a prior of bounded mass: together they count as one part per shipped prototype, and
        each taught part counts one. The shipped dictionary was learned from 347 simulated parts;
        counted as they are, a prototype a demonstration opened would draw half a percent of the
        planner's proposals. Without a taught part the usage is the shipped one, unchanged."""
        out = self.dictionary.copy()
        taught = np.array([len(j) for j in self.joined], dtype=np.float64)
        if not taught.any():
            return out
        counts = out.counts.astype(np.float64)
        trained = counts[: self.n_builtin] - taught[: self.n_builtin]
        scale = self.n_builtin / trained.sum() if trained.sum() > 0 else 0.0
        prior = np.concatenate([scale * trained, np.zeros(len(self) - self.n_builtin)])
        out.concentration = out.alpha0 + prior + taught
        return out

    # -- snapshots --------------------------------------------------------------------------------
    def touched(self) -> list[int]:
        """The prototypes that have a snapshot."""
        return [k for k in range(len(self)) if self.joined[k] or self.opened_by[k] is not None]

    def snapshot(self, k: int) -> dict[str, Any]:
        """The JSON state of prototype ``k``."""
        out: dict[str, Any] = {
            "count": int(self.dictionary.counts[k]),
            "opened_by": self.opened_by[k],
            "joined": list(self.joined[k]),
        }
        if self.opened_by[k] is not None:
            out["part"] = part_payload(self.dictionary.parts[k])
            out["grasp"] = self.dictionary.grasps[k].tolist()
        return out

    def restore(self, snapshots: Mapping[str, Mapping[str, Any]]) -> None:
        """Set the touched prototypes from their snapshots (``{"<k>": state}``), fast open."""
        items = sorted((int(k), v) for k, v in snapshots.items())
        for k, data in items:
            if k < self.n_builtin:
                if data.get("opened_by") is not None:
                    raise KnowledgeBaseError(f"prototype {k} is built-in but names an opener")
            elif k != len(self):
                raise KnowledgeBaseError(f"prototype snapshots skip from {len(self)} to {k}")
            else:
                pose = np.asarray(data["grasp"], dtype=np.float64).reshape(4, 4)
                self.dictionary.add_assigned(k, part_from_payload(data["part"]), pose)
                self.opened_by.append(int(data["opened_by"]))
                self.joined.append([])
                self._self_terms.append(None)
            self.dictionary.set_count(k, int(data["count"]))
            self.joined[k] = [int(i) for i in data["joined"]]

    def rows(self) -> list[dict[str, Any]]:
        """Each prototype with its provenance and usage (for ``KnowledgeBase.prototypes``)."""
        usage = self.planning_dictionary().usage if len(self) else np.zeros(0)
        return [
            {
                "id": k,
                "origin": "builtin" if self.opened_by[k] is None else "taught",
                "opened_by": self.opened_by[k],
                "demonstrations": list(self.joined[k]),
                "count": int(self.dictionary.counts[k]),
                "usage": float(usage[k]),
                "points": len(self.dictionary.parts[k]),
            }
            for k in range(len(self))
        ]

    def copy(self) -> PrototypeBook:
        out = copy.copy(self)
        out.dictionary = self.dictionary.copy()
        out.opened_by = list(self.opened_by)
        out.joined = [list(j) for j in self.joined]
        out._self_terms = list(self._self_terms)
        return out
