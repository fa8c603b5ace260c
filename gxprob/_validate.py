"""Small argument checks shared by the library's public boundaries (typed errors, no coercion)."""

from __future__ import annotations

import math

import numpy as np

from gxprob.errors import ValidationError

__all__ = [
    "MAX_JSON_DEPTH",
    "MAX_SEED",
    "json_shape",
    "optional_count",
    "optional_name",
    "positive_number",
    "seed_value",
]

MAX_JSON_DEPTH = 32
"""The deepest nesting of lists and objects a JSON value the knowledge base stores may have (its
own payloads nest four or five deep); deeper values are refused before any recursive code (the
JSON encoder, SQLAlchemy's, a key check) meets them."""

MAX_SEED = 2**63 - 1
"""The largest seed a public function takes (numpy's generators take any non-negative int)."""


def positive_number(value: object, name: str) -> float:
    """``value`` as a float when it is a real number (not a bool, not text), finite and > 0.

    Raises
    ------
    ValidationError
        Naming ``name`` and the value it got.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValidationError(f"{name} must be a positive number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValidationError(f"{name} must be a positive number, got {value!r}")
    return x


def seed_value(value: object, name: str = "seed") -> int:
    """``value`` as an int when it is an integer (not a bool) in ``[0, MAX_SEED]``.

    Raises
    ------
    ValidationError
        Naming ``name``, the value it got and what to give.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValidationError(f"{name} must be a non-negative integer, got {value!r}")
    if not 0 <= int(value) <= MAX_SEED:
        raise ValidationError(f"{name} must lie in [0, 2**63 - 1], got {value!r}")
    return int(value)


def optional_count(value: object, name: str) -> int | None:
    """``value`` as an int when it is None or an integer (not a bool) >= 0."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 0:
        raise ValidationError(f"{name} must be None or an integer >= 0, got {value!r}")
    return int(value)


def optional_name(value: object, name: str) -> str | None:
    """``value`` when it is None or a non-empty string."""
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ValidationError(f"{name} must be None or a non-empty name, got {value!r}")
    return value


def json_shape(value: object, what: str, max_depth: int = MAX_JSON_DEPTH) -> None:
    """Refuse ``value`` unless it is JSON that keeps its meaning when stored: objects with text
    keys, lists (or tuples), text, booleans, None and finite numbers, nested at most ``max_depth``
    deep. Checked without recursion, so a value nested thousands deep is refused, not a
    RecursionError.

    Raises
    ------
    ValidationError
        Naming ``what`` and the first thing that is not so.
    """
    stack: list[tuple[object, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list | tuple):
            if depth >= max_depth:
                raise ValidationError(
                    f"{what} is not JSON the knowledge base stores: it nests lists and objects "
                    f"more than {max_depth} deep; store flat data"
                )
            if isinstance(item, dict):
                for key, child in item.items():
                    if not isinstance(key, str):
                        raise ValidationError(f"{what} is not JSON: its key {key!r} is not text")
                    stack.append((child, depth + 1))
            else:
                stack.extend((child, depth + 1) for child in item)
        elif isinstance(item, float) and not math.isfinite(item):
            raise ValidationError(f"{what} is not JSON: it holds {item!r}; JSON numbers are finite")
        elif item is not None and not isinstance(item, str | bool | int | float):
            raise ValidationError(
                f"{what} is not JSON: it holds a {type(item).__name__}; JSON holds text, numbers, "
                "booleans, null, lists and objects"
            )
