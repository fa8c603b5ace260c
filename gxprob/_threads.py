"""The threads of gxprob's numerical libraries: one by default, chosen library-wide (issue 15).

gxprob's heavy work (the object density's ``log_prob``, the collision and contact tests in
torch; the poses and point blocks in numpy) runs on arrays of a few thousand points, where a
thread per core gains little, and two such processes on a 2-core machine, or one beside any other
busy process, slow each other down many times over: the threads of one process spin-wait for a
core that another holds (``docs/architecture.md``, "Threads: one by default"). gxprob therefore
sets one thread for

- torch's intra-op pool (``torch.set_num_threads``), when torch is imported into a process that
  has imported gxprob, or at ``import gxprob`` when torch came first;
- the BLAS pools of numpy and scipy (OpenBLAS, through ``threadpoolctl``), likewise when numpy or
  ``scipy.linalg`` is imported, or at ``import gxprob`` for those already imported.

``import gxprob`` imports none of them itself. The choice is the user's to change:

- the environment variable ``GXPROB_THREADS``: a positive integer (that many threads in each
  pool), or ``auto`` to leave the libraries their own defaults (a thread a core, or
  ``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS``);
- :func:`set_threads` (``gxprob.set_threads``) at run time, with the same values; ``auto`` then
  restores the counts gxprob found.

The pools belong to the process, so the choice applies to the whole process (the user's own torch
and numpy calls included). open3d's and PyBullet's threads are left alone.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import logging
import os
import sys
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

from gxprob.errors import ValidationError

__all__ = ["DEFAULT_THREADS", "ENV", "get_threads", "install", "set_threads"]

ENV = "GXPROB_THREADS"
"""The environment variable that sets the choice: a positive integer or ``auto``."""
DEFAULT_THREADS = 1
"""Threads of each pool when ``GXPROB_THREADS`` is not set."""

_log = logging.getLogger(__name__)
_state: dict[str, Any] = {"limiters": []}
"""``"threads"``: the chosen count (None: the libraries' own); ``"torch_default"``: torch's count
before gxprob first changed it; ``"limiters"``: the threadpoolctl limits gxprob applied, newest
last (restored by ``auto``)."""


def _parse(value: Any, source: str) -> int | None:
    """The thread count ``value`` names (None for ``auto``), or a ValidationError saying what to
    give."""
    if isinstance(value, str) and value.strip().lower() == "auto":
        return None
    n: int | None = None
    if isinstance(value, int) and not isinstance(value, bool):
        n = value
    elif isinstance(value, str) and value.strip().isdigit():
        n = int(value.strip())
    if n is None or n < 1:
        raise ValidationError(
            f"{source} must be a positive integer (the threads of torch and of the BLAS, e.g. 1) "
            f"or 'auto' (the libraries' own defaults), got {value!r}"
        )
    return n


def _from_environment() -> int | None:
    value = os.environ.get(ENV, "").strip()
    return DEFAULT_THREADS if value == "" else _parse(value, f"the environment variable {ENV}")


def get_threads() -> int | None:
    """The chosen number of threads of each pool (None: the libraries' own defaults)."""
    return _state.get("threads", DEFAULT_THREADS)


def _apply_torch(torch: ModuleType) -> None:
    """Give torch's intra-op pool the chosen count."""
    if not hasattr(torch, "set_num_threads"):  # pragma: no cover - a torch still importing
        return
    threads = get_threads()
    if threads is None:
        default = _state.get("torch_default")
        if default is not None and torch.get_num_threads() != default:
            torch.set_num_threads(default)
        return
    _state.setdefault("torch_default", int(torch.get_num_threads()))
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
        _log.debug("torch intra-op threads set to %d", threads)


def _apply_blas(_module: ModuleType | None = None) -> None:
    """Give the loaded BLAS libraries (numpy's, scipy's) the chosen count."""
    threads = get_threads()
    limiters: list[Any] = _state["limiters"]
    if threads is None:
        while limiters:  # newest first, so that the first one's originals come back last
            limiters.pop().restore_original_limits()
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        _log.debug("threadpoolctl is missing: the BLAS keeps its own threads")
        return
    limiters.append(threadpool_limits(limits=threads, user_api="blas"))


_HOOKS: dict[str, Callable[[ModuleType], None]] = {
    "torch": _apply_torch,
    "numpy": _apply_blas,
    "scipy.linalg": _apply_blas,
}
"""Module -> what to apply once it is imported (``scipy.linalg`` loads scipy's own BLAS)."""


def _apply_loaded() -> None:
    """Apply the choice to the hooked modules already imported."""
    blas = False
    for name, apply in _HOOKS.items():
        module = sys.modules.get(name)
        if module is not None and apply is _apply_torch:
            apply(module)
        blas = blas or (module is not None and apply is _apply_blas)
    if blas or _state["limiters"]:
        _apply_blas()


def set_threads(n: int | str) -> None:
    """Choose the threads of torch's intra-op pool and of the BLAS for the whole process.

    Parameters
    ----------
    n : int or "auto"
        A positive number of threads for each pool (gxprob's default is 1, see
        :mod:`gxprob._threads`), or ``"auto"`` to give the libraries back their own defaults
        (a thread a core, or ``OMP_NUM_THREADS``). Applied at once to the libraries already
        imported, to the others when they are.

    Raises
    ------
    ValidationError
        ``n`` is neither a positive integer nor ``"auto"``.
    """
    _state["threads"] = _parse(n, "set_threads(n)")
    _apply_loaded()


class _ImportHook(importlib.abc.MetaPathFinder):
    """Finds the modules of :data:`_HOOKS` with the other finders and applies the choice once
    each is executed; leaves ``sys.meta_path`` when all are imported."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        apply = _HOOKS.get(fullname)
        if apply is None:
            return None
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            if finder is self or find is None:
                continue
            spec = find(fullname, path, target)
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        execute = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            try:
                execute(module)
            finally:
                del loader.exec_module  # the loader's own method again
                if all(name in sys.modules for name in _HOOKS) and self in sys.meta_path:
                    sys.meta_path.remove(self)
            apply(module)

        try:
            loader.exec_module = exec_module  # type: ignore[method-assign]
        except (AttributeError, TypeError):  # pragma: no cover - a loader with __slots__
            _log.debug("the loader of %s takes no hook; its threads stay as they are", fullname)
        return spec


def install() -> None:
    """Read ``GXPROB_THREADS`` and apply the choice to the libraries imported, and to the others
    on their import. Called by ``import gxprob``; imports none of them.

    Raises
    ------
    ValidationError
        ``GXPROB_THREADS`` is neither a positive integer nor ``auto``.
    """
    _state.setdefault("threads", _from_environment())
    _apply_loaded()
    pending = any(name not in sys.modules for name in _HOOKS)
    if pending and not any(isinstance(f, _ImportHook) for f in sys.meta_path):
        sys.meta_path.insert(0, _ImportHook())
