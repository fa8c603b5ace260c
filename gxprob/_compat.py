"""Old names of moved modules and objects, kept for one release with a ``DeprecationWarning``.

A module that moved (``gxprob.planning.decomposition`` is ``gxprob.decomposition`` now) is found
under its old name by :class:`MovedModuleFinder`, which :mod:`gxprob` puts first on
``sys.meta_path``: importing the old name warns and returns the new module itself, so
``isinstance`` checks and module state are shared. A moved object is returned by :func:`moved`,
which a module's ``__getattr__`` calls for its old names.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any

__all__ = ["MOVED_MODULES", "MovedModuleFinder", "install", "moved", "moved_names"]

MOVED_MODULES: dict[str, str] = {
    "gxprob.planning.decomposition": "gxprob.decomposition",
    "gxprob.planning.grasp": "gxprob.grasp",
    "gxprob.planning.graspset": "gxprob.grasp",
    "gxprob.planning.se3_kernel": "gxprob.planning.pose_kernels",
    "gxprob.planning.api": "gxprob.knowledge.planning",
    "gxprob.decomposition.evaluation": "gxprob.decomposition.campaign.evaluation",
    "gxprob.decomposition.training": "gxprob.decomposition.campaign.training",
    "gxprob.models.robustness": "gxprob.models.ellipse_robustness",
    "gxprob.sim.robustness": "gxprob.sim.perturbation",
}
"""Old module name (or package prefix) -> new module name; removed in the release after 0.2."""


def _target(fullname: str) -> str | None:
    """The new name of the old module ``fullname``, or None when it did not move."""
    for old, new in MOVED_MODULES.items():
        if fullname == old or fullname.startswith(old + "."):
            return new + fullname[len(old) :]
    return None


class _AliasLoader(importlib.abc.Loader):
    """Loads an old module name as the new module object."""

    def __init__(self, new: str) -> None:
        self.new = new
        self.spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"gxprob module {spec.name} moved to {self.new}; import it from there "
            "(the old name goes in the next release)",
            DeprecationWarning,
            stacklevel=3,
        )
        module = importlib.import_module(self.new)
        self.spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # the new module is already executed; the import system set its __spec__ to the old
        # name's, which is put back so that the module keeps its own identity
        module.__spec__ = self.spec


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of :data:`MOVED_MODULES`."""

    def find_spec(
        self, fullname: str, path: Any = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = _target(fullname)
        if new is None:
            return None
        is_pkg = importlib.util.find_spec(new) is not None and _is_package(new)
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new), is_package=is_pkg)


def _is_package(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    return spec is not None and spec.submodule_search_locations is not None


def install() -> None:
    """Put one :class:`MovedModuleFinder` first on ``sys.meta_path`` (idempotent)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())


def moved(old: str, new: str) -> Any:
    """The object at the dotted path ``new``, with a ``DeprecationWarning`` naming ``old``."""
    warnings.warn(
        f"{old} moved to {new}; use the new name (the old one goes in the next release)",
        DeprecationWarning,
        stacklevel=3,
    )
    module, _, attr = new.rpartition(".")
    return getattr(importlib.import_module(module), attr)


def moved_names(old_module: str, targets: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for names that left ``old_module``: ``targets`` maps each old name
    to the dotted path of the object now (:func:`moved` warns); other names raise
    ``AttributeError`` as usual.

    Examples
    --------
    >>> __getattr__ = moved_names(__name__, {"hand_boxes": "gxprob.hand.hand_boxes"})
    """
    table = dict(targets)

    def __getattr__(name: str) -> Any:  # noqa: N807 (a module's __getattr__)
        if name in table:
            return moved(f"{old_module}.{name}", table[name])
        raise AttributeError(f"module {old_module!r} has no attribute {name!r}")

    return __getattr__
