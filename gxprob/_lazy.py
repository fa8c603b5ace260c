"""Lazy imports of heavy optional libraries: ``import gxprob`` must not load open3d or pybullet."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import cache
from types import ModuleType
from typing import Any

from gxprob.errors import DependencyError

__all__ = ["lazy_exports", "open3d", "pybullet"]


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


def lazy_exports(
    package: str, exports: dict[str, str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for a package whose public names load on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict
        Public name -> module that defines it (a name equal to the module's last component
        exports the module itself).
    namespace : dict
        The package's ``globals()``; a resolved name is cached there.
    """

    def module_getattr(name: str) -> Any:
        module_name = exports.get(name)
        if module_name is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = importlib.import_module(module_name)
        value = module if module_name.endswith("." + name) else getattr(module, name)
        namespace[name] = value
        return value

    def module_dir() -> list[str]:
        return sorted(exports)

    return module_getattr, module_dir
