"""Checks of the inputs of the kernel densities: (N, 3) rows, unit normals, positive scalars and
weights, each failing with a typed error that says what to give instead."""

from __future__ import annotations

import math

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from gxprob.errors import ShapeError, ValidationError
from gxprob.geometry import sphere

__all__ = ["as_rows", "as_weights", "check_unit", "positive", "query_rows"]

FloatArray = NDArray[np.float64]


def as_rows(x: ArrayLike | torch.Tensor, name: str) -> FloatArray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(
            f"{name} must be a numeric (N, 3) array, got {type(x).__name__}"
        ) from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ShapeError(f"expected {name} of shape (N, 3), actual shape = {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(f"{name} contains NaN or inf; give finite values")
    return arr


def check_unit(n: FloatArray, name: str) -> None:
    err = np.abs(np.linalg.norm(n, axis=-1) - 1.0)
    if err.size and float(err.max()) > sphere.UNIT_NORM_ATOL:
        raise ValidationError(
            f"{name} must be unit vectors (max | |n| - 1 | = {float(err.max()):.3g} > "
            f"{sphere.UNIT_NORM_ATOL:g}); normalise them first"
        )


def positive(x: object, name: str, unit: str) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be a positive number ({unit}), got {x!r}") from exc
    if not (math.isfinite(v) and v > 0.0):
        raise ValidationError(f"{name} must be positive and finite ({unit}), got {x!r}")
    return v


def as_weights(w: ArrayLike | torch.Tensor | None, n: int) -> FloatArray:
    if w is None:
        return np.ones(n)
    if isinstance(w, torch.Tensor):
        w = w.detach().cpu().numpy()
    arr = np.asarray(w, dtype=np.float64)
    if arr.shape != (n,):
        raise ShapeError(f"expected weights of shape ({n},), actual shape = {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValidationError("weights must be finite and non-negative")
    return arr


def query_rows(
    points: ArrayLike | torch.Tensor, normals: ArrayLike | torch.Tensor, validate: bool
) -> tuple[FloatArray, FloatArray, tuple[int, ...]]:
    """Query points and normals ``(..., 3)`` as ``(M, 3)`` rows and their leading shape; with
    ``validate``, finite values and unit normals are checked."""

    def rows(x: ArrayLike | torch.Tensor, name: str) -> FloatArray:
        if isinstance(x, torch.Tensor):
            x = x.detach().cpu().numpy()
        try:
            return np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"{name} must be a numeric (..., 3) array") from exc

    q, n = rows(points, "points"), rows(normals, "normals")
    if q.ndim < 1 or q.shape[-1] != 3 or n.shape != q.shape:
        raise ShapeError(
            "expected points and normals of the same shape (M, 3) (or (..., 3)), actual shapes = "
            f"{q.shape}, {n.shape}"
        )
    shape = q.shape[:-1]
    q, n = q.reshape(-1, 3), n.reshape(-1, 3)
    if validate:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(n))):
            raise ValidationError("points or normals contain NaN or inf; give finite values")
        check_unit(n, "query normals")
    return q, n, shape
