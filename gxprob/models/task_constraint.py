"""Task constraints (Hjelm et al. 2014, sec. IV-B, eq. 3-5): where along the main axis to grasp for a task.

Generative model of a task's grasps, one component per demonstration n (demonstrated fraction
``f_n`` of the main axis, object main-axis length over gripper palm height ``l_n / l_g``)::

    pi ~ Dirichlet(alpha),          alpha_n = l_n / l_g            (eq. 5, as pseudo-counts)
    mu_n ~ Uniform(0, 1);  f_n | mu_n ~ N(mu_n, s_f^2)             (the demonstrated fraction)
    y | pi, mu ~ sum_n pi_n TN(y | mu_n, sigma; [0, 1])            (eq. 3-4, truncated to [0, 1])

with ``sigma = 0.10 / 1.96`` (95 % of a component's mass within +-0.10 of its mean) and ``s_f`` the
uncertainty of a demonstrated fraction (frame and hand placement). The posterior of the locations
is ``mu_n | f_n ~ TN(f_n, s_f; [0, 1])``, whose mode is the demonstrated fraction; the weights keep
their Dirichlet(alpha). The task constraint is the predictive density of a grasp with the weights
integrated out and the locations at their posterior mode::

    t(y) = E_pi[ sum_n pi_n TN(y | f_n, sigma) ]
         = sum_n (alpha_n / sum_m alpha_m) TN(y | f_n, sigma)

(the mixture is linear in pi), i.e. the paper's mixture with weights l_n / l_g normalised. A
demonstration is one entry of a dict: O(1) per update; the arrays are built lazily and cached.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ValidationError
from gxprob.models.base import StreamingPosterior

if TYPE_CHECKING:
    import torch

    from gxprob.distributions.axis_mixture import TruncatedNormalMixture

__all__ = [
    "COMPONENT_SIGMA",
    "LOCATION_NOISE",
    "MODE_GRID",
    "TaskConstraint",
    "TaskConstraintModel",
]

COMPONENT_SIGMA = 0.10 / 1.96
"""Component standard deviation: 95 % of the mass within +-0.10 of the mean (Hjelm et al. 2014, IV-B)."""

LOCATION_NOISE = 0.02
"""Standard deviation of a demonstrated fraction about the grasp location it demonstrates."""

MODE_GRID = 2001
"""Grid points of the dense search before the bounded refinement in :meth:`TaskConstraint.mode`."""

Key = str | int
FloatArray = NDArray[np.float64]


def _check_fraction(fraction: Any) -> float:
    try:
        f = float(fraction)
    except (TypeError, ValueError):
        raise ValidationError(
            f"a grasp fraction must be a number in [0, 1], got {fraction!r}"
        ) from None
    if not (math.isfinite(f) and 0.0 <= f <= 1.0):
        raise ValidationError(
            f"a grasp fraction must be in [0, 1] (0 at the bottom of the main axis, 1 at the top), "
            f"got {fraction!r}; project the grasp on the object's main axis first"
        )
    return f


def _check_ratio(length_ratio: Any) -> float:
    try:
        r = float(length_ratio)
    except (TypeError, ValueError):
        raise ValidationError(
            f"a length ratio l_o / l_g must be a number, got {length_ratio!r}"
        ) from None
    if not (math.isfinite(r) and r > 0.0):
        raise ValidationError(
            f"the length ratio l_o / l_g must be positive and finite, got {length_ratio!r}; "
            "divide the object's main-axis length by the gripper palm height"
        )
    return r


class TaskConstraint:
    """The task-constraint density t(y) on [0, 1] (eq. 3-5), an immutable value.

    Parameters
    ----------
    weights : (K,) array_like
        Component weights, for example l_n / l_g (normalised here; all > 0).
    means : (K,) array_like
        Component means in [0, 1].
    sigma : float
        Component standard deviation.
    task : str
        Name of the task.
    """

    def __init__(
        self, weights: ArrayLike, means: ArrayLike, sigma: float = COMPONENT_SIGMA, task: str = ""
    ) -> None:
        w = np.asarray(weights, dtype=np.float64).reshape(-1)
        m = np.asarray(means, dtype=np.float64).reshape(-1)
        if w.shape != m.shape:
            raise ValidationError(
                f"weights {w.shape} and means {m.shape} must have the same length"
            )
        if w.size and not (np.all(np.isfinite(w)) and np.all(w > 0)):
            raise ValidationError("task-constraint weights must be positive and finite")
        if not (np.all(np.isfinite(m)) and np.all((m >= 0) & (m <= 1))):
            raise ValidationError("task-constraint means must lie in [0, 1]")
        if not (math.isfinite(sigma) and sigma > 0):
            raise ValidationError(f"sigma must be positive, got {sigma!r}")
        self._raw = w  # kept for an exact to_dict round trip
        self._weights = w / w.sum() if w.size else w.copy()
        self._means = m
        self._weights.setflags(write=False)
        self._means.setflags(write=False)
        self.sigma = float(sigma)
        self.task = str(task)
        self._dist: TruncatedNormalMixture | None = None

    # ------------------------------------------------------------------ properties
    @property
    def weights(self) -> FloatArray:
        """(K,) normalised weights pi_n."""
        return self._weights

    @property
    def means(self) -> FloatArray:
        """(K,) component means mu_n (the demonstrated fractions)."""
        return self._means

    def __len__(self) -> int:
        return int(self._means.size)

    @property
    def components(self) -> list[tuple[float, float, float]]:
        """``[(weight, mean, sigma), ...]``, one per demonstration."""
        return [
            (float(w), float(m), self.sigma)
            for w, m in zip(self._weights, self._means, strict=True)
        ]

    def _require(self) -> TruncatedNormalMixture:
        import torch

        from gxprob.distributions.axis_mixture import TruncatedNormalMixture

        if not len(self):
            raise ValidationError(
                f"the task constraint of task {self.task!r} is empty; teach a demonstration with a "
                "grasp for this task first"
            )
        if self._dist is None:
            self._dist = TruncatedNormalMixture(
                torch.tensor(self._weights),
                torch.tensor(self._means),
                torch.full((len(self),), self.sigma, dtype=torch.float64),
                validate_args=False,
            )
        return self._dist

    @property
    def distribution(self) -> TruncatedNormalMixture:
        """The Pyro distribution of t (float64)."""
        return self._require()

    @property
    def mean(self) -> float:
        """Mean of t on [0, 1]."""
        return float(self._require().mean)

    # ------------------------------------------------------------------ queries
    def log_prob(self, y: ArrayLike) -> FloatArray:
        """``log t(y)``, vectorised: ``y (...) -> (...)``; ``-inf`` outside [0, 1].

        Raises
        ------
        ValidationError
            The constraint is empty, or ``y`` holds NaN.
        """
        import torch

        d = self._require()
        y_arr = np.array(y, dtype=np.float64)  # a writable copy for torch
        if np.any(np.isnan(y_arr)):
            raise ValidationError(
                "log_prob got NaN fractions; compute g(x, O) for valid poses only"
            )
        with torch.no_grad():
            return d.log_prob(torch.from_numpy(y_arr)).numpy()

    def sample(self, n: int, seed: int | None = None) -> FloatArray:
        """``(n,)`` fractions drawn from t with a seeded generator."""
        import torch

        d = self._require()
        if int(n) < 0:
            raise ValidationError(f"sample size must be >= 0, got {n}")
        g = torch.Generator()
        g.manual_seed(int(np.random.SeedSequence(seed).generate_state(1)[0]))
        return d.sample((int(n),), generator=g).numpy()

    def mode(self, admissible: tuple[float, float] = (0.0, 1.0)) -> float:
        """The argmax of t on ``admissible = (lo, hi)`` (intersected with [0, 1]).

        A dense grid of :data:`MODE_GRID` points, then a bounded scalar refinement (scipy) in the
        two grid cells around the best point.
        """
        self._require()
        try:
            lo, hi = (float(v) for v in admissible)
        except (TypeError, ValueError):
            raise ValidationError(
                f"admissible must be a pair (lo, hi), got {admissible!r}"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValidationError(
                f"admissible interval must be finite with lo <= hi, got {admissible!r}"
            )
        lo, hi = max(lo, 0.0), min(hi, 1.0)
        if lo > hi:
            raise ValidationError(f"admissible interval {admissible!r} does not meet [0, 1]")
        if lo == hi:
            return lo
        grid = np.linspace(lo, hi, MODE_GRID)
        lp = self.log_prob(grid)
        i = int(np.argmax(lp))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        from scipy.optimize import minimize_scalar  # lazily: 0.7 s at start

        res = minimize_scalar(
            lambda t: -float(self.log_prob(np.array([t]))[0]),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-10},
        )
        return float(res.x) if -res.fun >= lp[i] else float(grid[i])

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {
            "task": self.task,
            "sigma": self.sigma,
            "weights": [float(w) for w in self._raw],
            "means": [float(m) for m in self._means],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TaskConstraint:
        """Inverse of :meth:`to_dict`."""
        return cls(data["weights"], data["means"], data["sigma"], data.get("task", ""))

    def __repr__(self) -> str:
        return f"TaskConstraint(task={self.task!r}, components={len(self)}, sigma={self.sigma:.4f})"


class TaskConstraintModel(StreamingPosterior):
    """The incremental task-constraint posterior of one task (see the module docstring).

    Parameters
    ----------
    task : str
    sigma : float
        Component standard deviation (default :data:`COMPONENT_SIGMA`).
    location_noise : float
        ``s_f``, uncertainty of a demonstrated fraction (default :data:`LOCATION_NOISE`).
    """

    def __init__(
        self,
        task: str = "",
        *,
        sigma: float = COMPONENT_SIGMA,
        location_noise: float = LOCATION_NOISE,
    ) -> None:
        for name, v in (("sigma", sigma), ("location_noise", location_noise)):
            if not (math.isfinite(v) and v > 0):
                raise ValidationError(f"{name} must be positive, got {v!r}")
        self.task = str(task)
        self.sigma = float(sigma)
        self.location_noise = float(location_noise)
        self._components: dict[Key, tuple[float, float]] = {}
        self._cache: tuple[FloatArray, FloatArray] | None = None

    def __len__(self) -> int:
        return len(self._components)

    def __contains__(self, key: object) -> bool:
        return key in self._components

    def __iter__(self) -> Iterator[Key]:
        return iter(list(self._components))

    def keys(self) -> list[Key]:
        """Keys of the demonstrations."""
        return list(self._components)

    def update(self, key: Key, fraction: float, length_ratio: float) -> None:
        """Add (or supersede) the component of demonstration ``key`` in O(1).

        Parameters
        ----------
        key : str or int
            The demonstration.
        fraction : float
            Demonstrated grasp fraction of the main axis in [0, 1].
        length_ratio : float
            ``l_n / l_g``: main-axis length of the object over the gripper palm height (> 0).
        """
        if isinstance(key, bool) or not isinstance(key, str | int):
            raise ValidationError(f"a demonstration key must be a str or an int, got {key!r}")
        self._components[key] = (_check_fraction(fraction), _check_ratio(length_ratio))
        self._cache = None

    def remove(self, key: Key) -> tuple[float, float]:
        """Withdraw demonstration ``key``; returns its ``(fraction, length_ratio)``."""
        try:
            out = self._components.pop(key)
        except (KeyError, TypeError):
            raise ValidationError(
                f"task {self.task!r} has no demonstration {key!r}; "
                f"known: {list(self._components)[:10]}"
            ) from None
        self._cache = None
        return out

    def merge(self, other: TaskConstraintModel) -> TaskConstraintModel:
        """A new model over the demonstrations of both (a shared key must hold the same values)."""
        self._check_same_kind(other)
        if (other.sigma, other.location_noise) != (self.sigma, self.location_noise):
            raise ValidationError(
                "cannot merge task-constraint models with different sigma or noise"
            )
        for k, v in other._components.items():
            if k in self._components and self._components[k] != v:
                raise ValidationError(
                    f"cannot merge: demonstration {k!r} differs between the models"
                )
        out = TaskConstraintModel(self.task, sigma=self.sigma, location_noise=self.location_noise)
        out._components = {**self._components, **other._components}
        return out

    def _arrays(self) -> tuple[FloatArray, FloatArray]:
        """(fractions (N,), length ratios (N,)) in a canonical order (sorted by value), cached."""
        if self._cache is None:
            arr = np.array(list(self._components.values()), dtype=np.float64).reshape(-1, 2)
            order = np.lexsort((arr[:, 1], arr[:, 0]))
            self._cache = (arr[order, 0].copy(), arr[order, 1].copy())
        return self._cache

    @property
    def concentration(self) -> FloatArray:
        """(N,) Dirichlet concentration alpha_n = l_n / l_g, in the order of :meth:`get`."""
        return self._arrays()[1].copy()

    def location_posterior(self, key: Key) -> tuple[float, float, float]:
        """Location posterior ``mu_n | f_n ~ TN(f_n, s_f; [0, 1])``: ``(mode, mean, std)``."""
        if key not in self._components:
            raise ValidationError(f"task {self.task!r} has no demonstration {key!r}")
        import torch

        from gxprob.distributions.axis_mixture import TruncatedNormalMixture

        f = self._components[key][0]
        d = TruncatedNormalMixture(
            torch.ones(1, dtype=torch.float64),
            torch.tensor([f], dtype=torch.float64),
            self.location_noise,
            validate_args=False,
        )
        return f, float(d.mean), float(d.variance.sqrt())

    def get(self) -> TaskConstraint:
        """The task constraint t(y) (an empty one when nothing was demonstrated)."""
        f, alpha = self._arrays()
        return TaskConstraint(alpha, f, self.sigma, self.task)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot."""
        return {
            "kind": "task_constraint",
            "task": self.task,
            "sigma": self.sigma,
            "location_noise": self.location_noise,
            "components": [[k, f, r] for k, (f, r) in self._components.items()],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TaskConstraintModel:
        """Restore :meth:`to_dict` output exactly."""
        if data.get("kind") != "task_constraint":
            raise ValidationError(f"not a task-constraint snapshot (kind={data.get('kind')!r})")
        out = cls(data["task"], sigma=data["sigma"], location_noise=data["location_noise"])
        for k, f, r in data["components"]:
            out.update(k, f, r)
        return out

    # ------------------------------------------------------------------ Pyro model
    def model(self, fractions: torch.Tensor | None = None, n_grasps: int = 1) -> torch.Tensor:
        """The generative model as a Pyro program over the stored demonstrations (float64).

        Sites: ``"weights"`` (Dirichlet), ``"loc"`` and ``"fraction"`` in the plate
        ``"demonstrations"`` (canonical order), and ``"grasp"``, ``n_grasps`` new grasp fractions
        in the plate ``"grasps"``. Pass ``fractions`` to condition on the demonstrations.
        """
        import pyro
        import pyro.distributions as dist
        import torch

        from gxprob.distributions.axis_mixture import TruncatedNormalMixture

        f, alpha = self._arrays()
        if not f.size:
            raise ValidationError(f"task {self.task!r} has no demonstrations; teach one first")
        f64 = torch.float64
        pi = pyro.sample("weights", dist.Dirichlet(torch.as_tensor(alpha, dtype=f64)))
        with pyro.plate("demonstrations", f.size, dim=-1):
            zero, one = torch.zeros((), dtype=f64), torch.ones((), dtype=f64)
            mu = pyro.sample("loc", dist.Uniform(zero, one))
            pyro.sample("fraction", dist.Normal(mu, self.location_noise * one), obs=fractions)
        mix = TruncatedNormalMixture(pi, mu.unsqueeze(-2), self.sigma, validate_args=False)
        with pyro.plate("grasps", n_grasps, dim=-1):
            return pyro.sample("grasp", mix)

    def __repr__(self) -> str:
        return f"TaskConstraintModel(task={self.task!r}, demonstrations={len(self)})"
