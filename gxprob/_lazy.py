"""Lazy imports of heavy optional libraries: ``import gxprob`` must not load open3d or pybullet."""

from __future__ import annotations

import importlib
from functools import cache
from types import ModuleType

from gxprob.errors import DependencyError

__all__ = ["open3d", "pybullet"]


@cache
def _load(name: str, hint: str) -> ModuleType:
    try:
        return importlib.import_module(name)
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise DependencyError(f"{name} could not be imported ({exc}). {hint}") from exc


def open3d() -> ModuleType:
    """Return the open3d module, imported on first use."""
    return _load(
        "open3d",
        "Install open3d-cpu (pip install open3d-cpu); on Debian it needs `apt-get install libusb-1.0-0`.",
    )


def pybullet() -> ModuleType:
    """Return the pybullet module, imported on first use."""
    return _load("pybullet", "Install pybullet (pip install pybullet).")
