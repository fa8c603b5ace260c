"""Which robustness cell a grasp trial tested, so that a recorded trial updates ``p(g | m_i, c)``.

The graspability paper learns, per ellipse cluster ``c`` and movement direction ``m_i``, the probability that a
grasp moved along ``m_i`` still succeeds; gxprob keeps it as a Beta-Bernoulli posterior
(:class:`~gxprob.models.ellipse_robustness.EllipseRobustness`). The shipped model holds the posterior of the
training campaign; every trial recorded in a knowledge base (``kb.record_trial``) that says which
cell it tested adds one Bernoulli observation to that cell, and ``kb.decompose`` then ranks regions
by the updated ``p(g | c)``.

A trial says so in ``TrialResult.info["decomposition"]`` (a JSON dict, :func:`trial_tag`)::

    {"model": <DecompositionModel.key>, "n_clusters": C, "cluster": c, "direction": "+x", "step": j}

``step`` counts from 1 (``j`` steps of the model's ``step`` along ``direction`` of the grasp frame).
A trial of the unmoved grasp (``direction`` None, ``step`` 0) is stored with its tag but updates no
cell: it is evidence for the grasp, not for a movement. The grasps of
:func:`~gxprob.decomposition.decompose.decompose` carry ``model``, ``n_clusters`` and
``cluster`` in their ``info``, so :func:`tag_trial` and :func:`tag_sweep` tag the trials of a region's
grasp from the grasp alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from gxprob.errors import ValidationError
from gxprob.models.ellipse_robustness import DIRECTIONS

__all__ = ["TAG", "check_tag", "tag_sweep", "tag_trial", "trial_tag"]

TAG = "decomposition"
"""Key of the tag in ``TrialResult.info``."""


def _int(value: object, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValidationError(f"the trial tag's {name} must be an integer >= {low}, got {value!r}")
    return int(value)


def check_tag(tag: object) -> dict[str, Any]:
    """A validated copy of a trial tag (see the module docstring); raises ValidationError."""
    if not isinstance(tag, Mapping):
        raise ValidationError(
            f"info[{TAG!r}] of a trial must be a dict naming model, n_clusters, cluster, "
            f"direction and step, got {type(tag).__name__}"
        )
    missing = sorted({"model", "n_clusters", "cluster", "direction", "step"} - set(tag))
    if missing:
        raise ValidationError(f"the trial tag lacks {missing}; build it with trial_tag()")
    model = tag["model"]
    if not isinstance(model, str) or not model:
        raise ValidationError(
            f"the trial tag's model must be DecompositionModel.key, got {model!r}"
        )
    n_clusters = _int(tag["n_clusters"], "n_clusters", 1)
    cluster = _int(tag["cluster"], "cluster", 0)
    if cluster >= n_clusters:
        raise ValidationError(f"cluster {cluster} is out of range for {n_clusters} clusters")
    direction = tag["direction"]
    step = _int(tag["step"], "step", 0)
    if direction is None:
        if step != 0:
            raise ValidationError("a trial without a direction is the unmoved grasp: step 0")
    elif direction not in DIRECTIONS:
        raise ValidationError(f"unknown direction {direction!r}; use one of {DIRECTIONS} or None")
    elif step == 0:
        raise ValidationError(f"a trial moved along {direction} has a step >= 1")
    return {"model": model, "n_clusters": n_clusters, "cluster": cluster,
            "direction": direction, "step": step}  # fmt: skip


def trial_tag(
    model: Any, cluster: int, direction: str | None = None, step: int = 0
) -> dict[str, Any]:
    """The tag of a trial of an ellipse of ``cluster`` moved ``step`` steps along ``direction``.

    Parameters
    ----------
    model : DecompositionModel
        The model whose clusters ``cluster`` counts in.
    cluster : int
    direction : str or None
        One of :data:`~gxprob.models.ellipse_robustness.DIRECTIONS` (the grasp frame's axes), None for the
        unmoved grasp.
    step : int
        Steps moved (>= 1 with a direction, 0 without).
    """
    return check_tag(
        {"model": model.key, "n_clusters": model.robustness.n_clusters, "cluster": cluster,
         "direction": direction, "step": step}
    )  # fmt: skip


def _grasp_tag(grasp: Any, direction: str | None, step: int) -> dict[str, Any]:
    info = getattr(grasp, "info", None)
    if not isinstance(info, Mapping) or not {"model", "n_clusters", "cluster"} <= set(info):
        raise ValidationError(
            "the grasp does not come from decompose (its info lacks model, n_clusters and "
            "cluster); tag the trial with trial_tag(model, cluster, direction, step)"
        )
    return check_tag(
        {"model": info["model"], "n_clusters": info["n_clusters"], "cluster": info["cluster"],
         "direction": direction, "step": step}
    )  # fmt: skip


def tag_trial(result: Any, grasp_or_tag: Any, direction: str | None = None, step: int = 0) -> Any:
    """A copy of ``result`` (a :class:`~gxprob.sim.result.TrialResult`) whose ``info`` names the
    cell it tested: from a tag of :func:`trial_tag`, or from a decomposed grasp moved ``step``
    steps along ``direction``."""
    if isinstance(grasp_or_tag, Mapping):
        tag = check_tag(grasp_or_tag)
    else:
        tag = _grasp_tag(grasp_or_tag, direction, step)
    if not dataclasses.is_dataclass(result) or not hasattr(result, "info"):
        raise ValidationError(f"tag_trial takes a TrialResult, got {type(result).__name__}")
    return dataclasses.replace(result, info={**dict(result.info), TAG: tag})


def tag_sweep(results: Sequence[Any], grasp: Any, steps: int, repeats: int = 1) -> list[Any]:
    """Tag the trials of a robustness sweep of a decomposed grasp (:func:`gxprob.sim.perturbation.sweep`
    or ``sweep_jobs``: direction-major, then step, then repeat)."""
    if len(results) != len(DIRECTIONS) * steps * repeats:
        raise ValidationError(
            f"a sweep of {len(DIRECTIONS)} directions x {steps} steps x {repeats} repeats has "
            f"{len(DIRECTIONS) * steps * repeats} trials, got {len(results)}"
        )
    per_dir = steps * repeats
    return [
        tag_trial(r, grasp, DIRECTIONS[k // per_dir], (k % per_dir) // repeats + 1)
        for k, r in enumerate(results)
    ]
