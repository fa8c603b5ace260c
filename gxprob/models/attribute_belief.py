"""Attribute belief: the posterior over an object's latent attribute vectors, updated view by view.

Generative model (Hjelm et al. 2014, sec. III-A: attributes A_k measured on partial views), per attribute k
with range ``[low, high]`` and per-view noise ``sigma_k`` (``Attribute.noise``), independently per
dimension::

    z_k ~ N(m0_k, s0_k^2 I)           m0_k = (low + high) / 2,  s0_k = high - low
    a_kv | z_k ~ N(z_k, sigma_k^2 I)  one measurement per view v = 1..V

The prior is deliberately weak (its std is the whole range width), so a single view dominates it.
The Normal-Normal posterior ``z_k | a_k1..a_kV`` depends on the views only through
``(V, sum_v a_kv)``: ``update`` adds a view in O(1), ``remove`` subtracts it exactly, ``merge``
adds the statistics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from gxprob.attributes.registry import Attribute
from gxprob.errors import ValidationError
from gxprob.models.base import (
    AttributeSpec,
    FloatArray,
    NormalStats,
    StreamingPosterior,
    Values,
    as_values,
    cached_specs,
    check_specs,
    normal_posterior,
)

if TYPE_CHECKING:
    import torch

__all__ = ["AttributeBelief"]


class AttributeBelief(StreamingPosterior):
    """Posterior over one object's latent attribute vectors from its views.

    Parameters
    ----------
    attributes : sequence of Attribute
        The attributes measured on each view (their range gives the prior, their noise the
        measurement model).

    Examples
    --------
    >>> belief = AttributeBelief([elongation])            # doctest: +SKIP
    >>> belief.update({"elongation": [0.34, 0.19]})       # doctest: +SKIP
    >>> mean, std = belief.get()["elongation"]            # doctest: +SKIP
    """

    def __init__(self, attributes: Sequence[Attribute]) -> None:
        self._attributes = list(attributes)
        self._specs = cached_specs(self._attributes)[0]
        self._stats = {s.name: NormalStats(s.dim) for s in self._specs}
        self._n_views = 0
        #: the posterior of :meth:`get`, computed once per change of the statistics
        self._cached: dict[str, tuple[FloatArray, FloatArray]] | None = None
        self._cached_stats = self._stats  # a merge or a restore replaces the statistics

    # ------------------------------------------------------------------ contract
    @property
    def attributes(self) -> list[Attribute]:
        """The attributes of the belief, in order."""
        return list(self._attributes)

    @property
    def n_views(self) -> int:
        """Number of views the belief is conditioned on."""
        return self._n_views

    def update(self, measurement: Mapping[str, ArrayLike]) -> None:
        """Condition on one view's measurement ``{name: (dim,) array}`` (O(1), in place)."""
        values = as_values(measurement, self._specs, "measurement")
        for name, v in values.items():
            self._stats[name].add(v)
        self._n_views += 1
        self._cached = None

    def remove(self, measurement: Mapping[str, ArrayLike]) -> None:
        """Exactly undo :meth:`update` with the same measurement (a view withdrawn)."""
        if self._n_views == 0:
            raise ValidationError("the attribute belief has no views to remove; update it first")
        values = as_values(measurement, self._specs, "measurement")
        for name, v in values.items():
            self._stats[name].sub(v)
        self._n_views -= 1
        self._cached = None

    def merge(self, other: AttributeBelief) -> AttributeBelief:
        """A new belief conditioned on the views of both beliefs (same attributes)."""
        self._check_same_kind(other)
        if other._specs != self._specs:
            raise ValidationError("cannot merge attribute beliefs over different attributes")
        out = AttributeBelief(self._attributes)
        out._stats = {k: self._stats[k] + other._stats[k] for k in self._stats}
        out._n_views = self._n_views + other._n_views
        return out

    def get(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Posterior ``{name: (mean (dim,), std (dim,))}`` of each latent attribute vector."""
        return {name: (m.copy(), sd.copy()) for name, (m, sd) in self._posteriors().items()}

    @property
    def mean(self) -> Values:
        """Posterior means ``{name: (dim,) float64}``: the object's attribute values."""
        return {name: ms[0].copy() for name, ms in self._posteriors().items()}

    @property
    def std(self) -> Values:
        """Posterior standard deviations ``{name: (dim,) float64}``."""
        return {name: ms[1].copy() for name, ms in self._posteriors().items()}

    @property
    def frozen_mean(self) -> Values:
        """:attr:`mean` as read-only arrays shared with the belief's cache (no copy; what the
        knowledge base passes to the affordance models at every teach)."""
        return {name: ms[0] for name, ms in self._posteriors().items()}

    def _posteriors(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """The cached posterior, read-only (recomputed after an update or a removal)."""
        if self._cached is None or self._cached_stats is not self._stats:
            cached = {s.name: self._posterior(s) for s in self._specs}
            for mean, std in cached.values():
                mean.flags.writeable = std.flags.writeable = False
            self._cached, self._cached_stats = cached, self._stats
        return self._cached

    def _posterior(self, s: AttributeSpec) -> tuple[FloatArray, FloatArray]:
        return normal_posterior(self._stats[s.name], s.midpoint, s.width, np.asarray(s.noise))

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot (attribute specs and sufficient statistics)."""
        return {
            "kind": "attribute_belief",
            "attributes": [s.to_dict() for s in self._specs],
            "n_views": self._n_views,
            "stats": {name: st.to_dict() for name, st in self._stats.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], attributes: Sequence[Attribute]) -> AttributeBelief:
        """Restore :meth:`to_dict` output with the same ``attributes`` (others are an error)."""
        if data.get("kind") != "attribute_belief":
            raise ValidationError(f"not an attribute-belief snapshot (kind={data.get('kind')!r})")
        out = cls(attributes)
        if list(data["attributes"]) != cached_specs(out._attributes)[1]:
            check_specs(data["attributes"], out._specs, "attribute belief")  # raises
        out._stats = {
            s.name: NormalStats.from_dict(data["stats"][s.name], s.dim) for s in out._specs
        }
        out._n_views = int(data["n_views"])
        return out

    # ------------------------------------------------------------------ Pyro model
    def model(
        self, measurements: Mapping[str, torch.Tensor] | None = None, n_views: int | None = None
    ) -> dict[str, torch.Tensor]:
        """The generative model as a Pyro program (float64).

        Parameters
        ----------
        measurements : dict name -> (V, dim) tensor, optional
            Observed views; None samples ``n_views`` views.
        n_views : int, optional
            Number of views when ``measurements`` is None.

        Returns
        -------
        dict name -> (..., dim) tensor
            The latent attribute vectors (sample sites named after the attributes; the views are
            sites ``"<name>_view"`` in the plate ``"views"``).
        """
        import pyro
        import pyro.distributions as dist
        import torch

        if measurements is None:
            n = 1 if n_views is None else int(n_views)
        else:
            n = int(next(iter(measurements.values())).shape[0])
        latent: dict[str, torch.Tensor] = {}
        views = pyro.plate("views", n, dim=-1)
        for s in self._specs:
            m0 = torch.as_tensor(s.midpoint, dtype=torch.float64)
            s0 = torch.as_tensor(s.width, dtype=torch.float64)
            noise = torch.as_tensor(s.noise, dtype=torch.float64)
            z = pyro.sample(s.name, dist.Normal(m0, s0).to_event(1))
            obs = None if measurements is None else measurements[s.name]
            with views:
                pyro.sample(f"{s.name}_view", dist.Normal(z, noise).to_event(1), obs=obs)
            latent[s.name] = z
        return latent

    def __repr__(self) -> str:
        return (
            f"AttributeBelief(attributes={[s.name for s in self._specs]}, n_views={self._n_views})"
        )
