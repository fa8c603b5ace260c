"""The old names of moved modules and objects (issue 13) work for one release and warn."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import gxprob as gx
from gxprob._compat import MOVED_MODULES


@pytest.fixture(autouse=True)
def _forget_old_names():
    # an old name stays in sys.modules once imported: drop them, so that every test (here and in
    # other files) imports them afresh and sees the warning
    def forget() -> None:
        for name in [n for n in sys.modules if any(n.startswith(o) for o in MOVED_MODULES)]:
            del sys.modules[name]

    forget()
    yield
    forget()


@pytest.mark.parametrize(("old", "new"), sorted(MOVED_MODULES.items()))
def test_an_old_module_name_warns_and_is_the_new_module(old: str, new: str) -> None:
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)
    assert module.__spec__.name == new  # the module keeps its own identity


def test_a_submodule_of_a_moved_package_resolves() -> None:
    with pytest.warns(DeprecationWarning):
        from gxprob.planning.decomposition.regions import cluster_grasp_probability
    from gxprob.decomposition.regions import cluster_grasp_probability as new

    assert cluster_grasp_probability is new


def test_the_hand_in_constants_warns_and_is_the_hand() -> None:
    import gxprob.constants as constants
    import gxprob.hand as hand

    with pytest.warns(DeprecationWarning, match=r"gxprob\.hand\.GripperSpec"):
        assert constants.GripperSpec is hand.GripperSpec
    with pytest.warns(DeprecationWarning, match=r"gxprob\.hand\.DEFAULT_GRIPPER"):
        assert constants.DEFAULT_GRIPPER is hand.DEFAULT_GRIPPER
    with pytest.raises(AttributeError):
        constants.NotAName  # noqa: B018


def test_the_public_api_keeps_its_names_without_warning() -> None:
    code = (
        "import warnings; warnings.simplefilter('error')\n"
        "import gxprob as gx\n"
        "from gxprob import sim\n"
        "names = ['KnowledgeBase', 'Demonstration', 'PointCloud', 'GripperSpec', 'DEFAULT_GRIPPER',"
        " 'Grasp', 'GraspSet', 'TaskConstraint', 'AffordanceBelief', 'se3', 'tol', 'errors']\n"
        "assert all(getattr(gx, n) is not None for n in names)\n"
        "assert all(getattr(sim, n) is not None for n in sim.__all__)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
    assert gx.Grasp.__module__ == "gxprob.grasp"
