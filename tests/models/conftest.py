"""Fixtures of the model tests: attributes built directly, prior-proposal importance sampling."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch
from pyro import poutine
from pyro.infer.importance import vectorized_importance_weights

from gxprob.attributes.registry import Attribute


def _dummy(*_: Any) -> np.ndarray:  # the real attribute functions live in gxprob.attributes
    raise AssertionError("the models never call the attribute function")


def attribute(
    name: str = "elongation",
    dim: int = 2,
    *,
    low: float = 0.0,
    high: float = 1.0,
    noise: float = 0.02,
    scale: float = 0.07,
    epsilon: float = 0.03,
    negative_scale: float | None = None,
) -> Attribute:
    """An Attribute with a dummy function and uniform per-dimension numbers."""
    return Attribute(
        name=name,
        dim=dim,
        fn=_dummy,
        low=(low,) * dim,
        high=(high,) * dim,
        noise=(noise,) * dim,
        scale=(scale,) * dim,
        epsilon=epsilon,
        negative_scale=None if negative_scale is None else (negative_scale,) * dim,
    )


@pytest.fixture
def make_attribute() -> Callable[..., Attribute]:
    return attribute


def prior_importance(
    model: Callable[..., Any], *args: Any, num_samples: int, seed: int
) -> tuple[torch.Tensor, Any, torch.Tensor]:
    """Self-normalised importance weights with the model's own prior as the proposal.

    Vectorised over particles by :func:`pyro.infer.importance.vectorized_importance_weights`; the
    guide is the model with its observed sites hidden, so the log weight is the log likelihood.
    Returns the (P,) normalised weights, the model trace and the (P,) log weights.
    """
    torch.manual_seed(seed)
    guide = poutine.block(model, hide_fn=lambda msg: msg.get("is_observed", False))
    log_w, model_trace, _ = vectorized_importance_weights(
        model, guide, *args, num_samples=num_samples, max_plate_nesting=1
    )
    return torch.softmax(log_w, 0), model_trace, log_w


@pytest.fixture
def importance() -> Callable[..., tuple[torch.Tensor, Any, torch.Tensor]]:
    return prior_importance
