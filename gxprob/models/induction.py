"""The paper's TRANSFER BY ATTRIBUTE rule (Hjelm et al. 2014, sec. III-B), with its epsilon-irrelevance.

O_s affords T iff for every relevant attribute i, ``D(nearest positive_i, s_i) <= D(nearest negative_i, s_i)``.
An attribute is irrelevant (skipped by the forall) when some current positive example lies within
``Attribute.epsilon`` of an example that was shown as a negative for T, including a negative that
was later relabelled positive: that is how the paper disproves elongation for pouring, by
relabelling the mashed potato. With no negatives every relevant attribute passes; with no
positives nothing is afforded.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gxprob.attributes.registry import Attribute
from gxprob.errors import ValidationError
from gxprob.models.base import (
    Key,
    StreamingPosterior,
    Values,
    as_values,
    check_key,
    check_label,
    check_specs,
    specs_from_attributes,
)

__all__ = ["Example", "Key", "RuleDecision", "TransferByAttribute", "transfer_by_attribute"]


def _values_to_json(x: Values) -> dict[str, list[float]]:
    return {k: [float(v) for v in a] for k, a in x.items()}


@dataclass(frozen=True)
class Example:
    """One labelled example: attribute values, current label, and whether it was ever negative."""

    x: Values
    afforded: bool
    ever_negative: bool


@dataclass(frozen=True)
class RuleDecision:
    """The outcome of TRANSFER BY ATTRIBUTE for one query.

    Attributes
    ----------
    affords : bool
        The rule's decision.
    nearest_positive, nearest_negative : dict name -> float
        Distance from the query to the nearest current positive / negative example (inf when none).
    irrelevant : dict name -> bool
        Attributes skipped by the forall (epsilon-irrelevance).
    """

    affords: bool
    nearest_positive: dict[str, float]
    nearest_negative: dict[str, float]
    irrelevant: dict[str, bool]


# ------------------------------------------------------------------------------------------------
# The rule
# ------------------------------------------------------------------------------------------------
class TransferByAttribute(StreamingPosterior):
    """The TRANSFER BY ATTRIBUTE rule over a keyed set of labelled examples.

    Examples are stored in growing arrays (one row per key, removal swaps in the last row), so an
    update is O(1) amortised. Per attribute the rule keeps the count of (current positive,
    ever-negative) pairs within epsilon; the attribute is irrelevant while that count is positive.
    Each update counts the pairs its row forms in one vectorised distance pass, or, with
    ``deferred_counts``, the rows added since the irrelevance was last read are counted together
    when it is next read: the count is a function of the current example set only, so both give
    the same integers. A query is one vectorised nearest-neighbour pass per attribute.

    The rule remembers which keys were ever shown as negatives, across :meth:`remove`: a relabel
    done as ``remove(key)`` then ``update(key, x, True)`` still knows the object was a negative
    (``remove(key, forget=True)`` drops that memory too).

    Parameters
    ----------
    attributes : sequence of Attribute
        Their ``distance`` and ``epsilon`` define the rule.
    deferred_counts : bool
        Count the pairs of new rows when the irrelevance is next read rather than at each update
        (the same counts; a knowledge base replaying its log computes no distance until asked).
    """

    def __init__(self, attributes: Sequence[Attribute], *, deferred_counts: bool = False) -> None:
        self._attributes = list(attributes)
        self._specs = specs_from_attributes(self._attributes)
        self._deferred = bool(deferred_counts)
        self._cap = 8
        self._n = 0
        self._X = {s.name: np.zeros((self._cap, s.dim)) for s in self._specs}
        self._pos = np.zeros(self._cap, dtype=bool)
        self._neg_ever = np.zeros(self._cap, dtype=bool)
        #: rows whose pairs are in ``_pairs`` (the others were added since the last count)
        self._counted = np.zeros(self._cap, dtype=bool)
        self._keys: list[Key] = []
        self._row: dict[Key, int] = {}
        self._pairs = {s.name: 0 for s in self._specs}
        self._shown_negative: dict[Key, None] = {}  # an ordered set of keys ever shown as negative

    # ------------------------------------------------------------------ storage
    def __len__(self) -> int:
        return self._n

    def __contains__(self, key: object) -> bool:
        return key in self._row

    def __iter__(self) -> Iterator[Key]:
        return iter(list(self._keys))

    def keys(self) -> list[Key]:
        """Keys of the stored examples (in storage order)."""
        return list(self._keys)

    def example(self, key: Key) -> Example:
        """The stored example of ``key``."""
        r = self._row_of(key)
        return Example(
            {s.name: self._X[s.name][r].copy() for s in self._specs},
            bool(self._pos[r]),
            bool(self._neg_ever[r]),
        )

    @property
    def n_positive(self) -> int:
        """Number of examples currently labelled afforded."""
        return int(self._pos[: self._n].sum())

    @property
    def n_negative(self) -> int:
        """Number of examples currently labelled not afforded."""
        return self._n - self.n_positive

    def _row_of(self, key: Key) -> int:
        try:
            return self._row[key]
        except (KeyError, TypeError):
            raise ValidationError(
                f"no example with key {key!r} for this task; known keys: {self._keys[:10]}"
            ) from None

    def _grow(self) -> None:
        self._cap *= 2
        for name, X in self._X.items():
            self._X[name] = np.concatenate([X, np.zeros_like(X)])
        self._pos = np.concatenate([self._pos, np.zeros_like(self._pos)])
        self._neg_ever = np.concatenate([self._neg_ever, np.zeros_like(self._neg_ever)])
        self._counted = np.concatenate([self._counted, np.zeros_like(self._counted)])

    def _pair_delta(
        self, x: Values, pos: bool, neg_ever: bool, exclude: int | None
    ) -> dict[str, int]:
        """Coinciding (positive, ever-negative) pairs that one example forms with the counted
        rows."""
        counted = self._counted[: self._n]
        mask_pos = self._pos[: self._n] & counted
        mask_neg = self._neg_ever[: self._n] & counted
        if exclude is not None:
            mask_pos[exclude] = mask_neg[exclude] = False
        out = {}
        for a, s in zip(self._attributes, self._specs, strict=True):
            close = np.asarray(a.distance(self._X[s.name][: self._n], x[s.name])) <= s.epsilon
            out[s.name] = (
                (int(np.count_nonzero(close & mask_neg)) if pos else 0)
                + (int(np.count_nonzero(close & mask_pos)) if neg_ever else 0)
                + int(pos and neg_ever)
            )
        return out

    # ------------------------------------------------------------------ contract
    def update(
        self, key: Key, x: Mapping[str, ArrayLike], afforded: bool, *, was_negative: bool = False
    ) -> None:
        """Store (or supersede) the example ``key``.

        Parameters
        ----------
        key : str or int
            The object the example is about; a key already stored is superseded. A key once
            shown as a negative stays flagged as such (see the class docstring).
        x : dict name -> (dim,) array
            The object's attribute values.
        afforded : bool
            Its label for the task.
        was_negative : bool
            The object was shown as a negative for the task before (to rebuild from a history).
        """
        key = check_key(key)
        values = as_values(x, self._specs, "attribute values")
        self._store(key, values, check_label(afforded), bool(was_negative))

    def _store(self, key: Key, values: Values, afforded: bool, was_negative: bool) -> None:
        """:meth:`update` with a checked key, values and label."""
        neg_ever = (not afforded) or was_negative or key in self._shown_negative
        if key in self._row:
            self.remove(key)
        if neg_ever:
            self._shown_negative[key] = None
        if self._n == self._cap:
            self._grow()
        r = self._n
        for name, v in values.items():
            self._X[name][r] = v
        self._pos[r] = afforded
        self._neg_ever[r] = neg_ever
        self._counted[r] = False
        if not self._deferred:  # count its pairs now (else when the irrelevance is next read)
            for name, d in self._pair_delta(values, afforded, neg_ever, None).items():
                self._pairs[name] += d
            self._counted[r] = True
        self._keys.append(key)
        self._row[key] = r
        self._n += 1

    def remove(self, key: Key, *, forget: bool = False) -> Example:
        """Withdraw the example ``key`` and return it.

        This exactly undoes :meth:`update` for every decision; the memory that ``key`` was shown
        as a negative survives unless ``forget`` is True (then the state is exactly as before).
        """
        r = self._row_of(key)
        ex = self.example(key)
        if self._counted[r]:
            for name, d in self._pair_delta(ex.x, ex.afforded, ex.ever_negative, r).items():
                self._pairs[name] -= d
        last = self._n - 1
        if r != last:
            for X in self._X.values():
                X[r] = X[last]
            self._pos[r] = self._pos[last]
            self._neg_ever[r] = self._neg_ever[last]
            self._counted[r] = self._counted[last]
            moved = self._keys[last]
            self._keys[r] = moved
            self._row[moved] = r
        for X in self._X.values():
            X[last] = 0.0
        self._pos[last] = self._neg_ever[last] = self._counted[last] = False
        self._keys.pop()
        del self._row[key]
        self._n = last
        if forget:
            self._shown_negative.pop(key, None)
        return ex

    def merge(self, other: TransferByAttribute) -> TransferByAttribute:
        """A new rule over the examples of both (a key in both must hold the same example)."""
        self._check_same_kind(other)
        if other._specs != self._specs:
            raise ValidationError("cannot merge rules over different attributes")
        out = TransferByAttribute.from_dict(self.to_dict(), self._attributes)
        for key in other._keys:
            ex = other.example(key)
            if key in out:
                mine = out.example(key)
                same = mine.afforded == ex.afforded and all(
                    np.array_equal(mine.x[k], ex.x[k]) for k in ex.x
                )
                if not same:
                    raise ValidationError(f"cannot merge: key {key!r} holds different examples")
                continue
            out.update(key, ex.x, ex.afforded, was_negative=ex.ever_negative)
        for key in other._shown_negative:
            out._shown_negative[key] = None
            if key in out and not out._neg_ever[out._row[key]]:
                ex = out.example(key)  # now known to have been a negative: re-file it
                out.update(key, ex.x, ex.afforded)
        return out

    def get(self) -> dict[str, bool]:
        """Irrelevance of each attribute ``{name: bool}`` (the state the rule has learned)."""
        return self.irrelevant

    @property
    def irrelevant(self) -> dict[str, bool]:
        """``{name: True}`` for attributes skipped by the forall (epsilon-irrelevance)."""
        self._count_pending()
        return {name: c > 0 for name, c in self._pairs.items()}

    def _count_pending(self) -> None:
        """Add the pairs of the rows not yet counted, in vectorised passes per attribute.

        The count is a function of the current example set only (ordered pairs ``(i, j)``,
        ``i != j``, of a current positive ``i`` and an ever-negative ``j`` within epsilon, plus
        the rows that are both), so counting the pending rows ``A`` at once against the counted
        rows ``C`` gives the integer that counting one row at a time does: the pairs of a pending
        positive with every ever-negative, those of a counted positive with a pending
        ever-negative, and the pending rows that are both. ``distance`` is symmetric (as every
        attribute's is: ``euclidean`` of ``a - b`` and ``b - a`` agree to the bit)."""
        n = self._n
        pending = ~self._counted[:n]
        if not pending.any():
            return
        pos, neg = self._pos[:n], self._neg_ever[:n]
        blocks = (
            (np.flatnonzero(pending & pos), np.flatnonzero(neg)),
            (np.flatnonzero(~pending & pos), np.flatnonzero(pending & neg)),
        )
        for a, s in zip(self._attributes, self._specs, strict=True):
            X = self._X[s.name]
            count = int(np.count_nonzero(pending & pos & neg))
            for rows, cols in blocks:
                if rows.size == 0 or cols.size == 0:
                    continue
                chunk = max(1, 2**20 // cols.size)
                for start in range(0, rows.size, chunk):
                    r = rows[start : start + chunk]
                    d = np.asarray(a.distance(X[cols][None, :, :], X[r][:, None, :]))
                    close = (d <= s.epsilon) & (r[:, None] != cols[None, :])
                    count += int(np.count_nonzero(close))
            self._pairs[s.name] += count
        self._counted[:n] = True

    def decide(self, x: Mapping[str, ArrayLike]) -> RuleDecision:
        """Apply the rule to the query ``x`` (one vectorised distance pass per attribute)."""
        values = as_values(x, self._specs, "query attribute values")
        pos = self._pos[: self._n]
        irrelevant = self.irrelevant
        near_pos: dict[str, float] = {}
        near_neg: dict[str, float] = {}
        ok = self._n > 0 and bool(pos.any())
        for a, s in zip(self._attributes, self._specs, strict=True):
            d = np.asarray(a.distance(self._X[s.name][: self._n], values[s.name]), dtype=np.float64)
            near_pos[s.name] = float(d[pos].min()) if pos.any() else math.inf
            near_neg[s.name] = float(d[~pos].min()) if (~pos).any() else math.inf
            ok = ok and (irrelevant[s.name] or near_pos[s.name] <= near_neg[s.name])
        return RuleDecision(bool(ok), near_pos, near_neg, irrelevant)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """Snapshot of the examples (keys, values, labels, ever-negative flags)."""
        return {
            "kind": "transfer_by_attribute",
            "attributes": [s.to_dict() for s in self._specs],
            "shown_negative": list(self._shown_negative),
            "examples": [
                {
                    "key": k,
                    "x": _values_to_json(self.example(k).x),
                    "afforded": bool(self._pos[r]),
                    "ever_negative": bool(self._neg_ever[r]),
                }
                for r, k in enumerate(self._keys)
            ],
        }

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], attributes: Sequence[Attribute]
    ) -> TransferByAttribute:
        """Restore :meth:`to_dict` output with the same ``attributes``."""
        out = cls(attributes)
        check_specs(data["attributes"], out._specs, "rule")
        out._shown_negative = dict.fromkeys(data.get("shown_negative", []))
        for e in data["examples"]:
            out.update(e["key"], e["x"], bool(e["afforded"]), was_negative=bool(e["ever_negative"]))
        return out


def transfer_by_attribute(
    query: Mapping[str, ArrayLike],
    positives: Sequence[Mapping[str, ArrayLike]],
    negatives: Sequence[Mapping[str, ArrayLike]],
    attributes: Sequence[Attribute],
    *,
    former_negatives: Sequence[Mapping[str, ArrayLike]] = (),
) -> RuleDecision:
    """TRANSFER BY ATTRIBUTE (Hjelm et al. 2014, sec. III-B) on explicit lists of examples.

    Parameters
    ----------
    query : dict name -> (dim,) array
        Attribute values of O_s.
    positives, negatives : sequence of dict name -> (dim,) array
        Examples observed during T and during not-T.
    attributes : sequence of Attribute
    former_negatives : sequence of dict, optional
        Positives that were shown as negatives before (relabelled); they count as positives and as
        shown negatives for the epsilon-irrelevance.
    """
    rule = TransferByAttribute(attributes)
    for i, x in enumerate(positives):
        rule.update(f"p{i}", x, True)
    for i, x in enumerate(negatives):
        rule.update(f"n{i}", x, False)
    for i, x in enumerate(former_negatives):
        rule.update(f"f{i}", x, True, was_negative=True)
    return rule.decide(query)
