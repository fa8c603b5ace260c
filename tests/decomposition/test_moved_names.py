"""Old names of the decomposition's modules and objects (issue 13): each warns and gives the new one."""

from __future__ import annotations

import importlib
import sys

import pytest

from gxprob.decomposition import (
    campaign,
    ellipses,
    features,
    model,
    pose,
    reach,
    regions,
    robustness,
)
from gxprob.decomposition.campaign import evaluation, objects, training
from gxprob.decomposition.candidates import Candidates, candidate_ellipses
from gxprob.models import ellipse_robustness
from gxprob.sim import perturbation

# the package exports the function decompose(), which hides its module of the same name
decompose = importlib.import_module("gxprob.decomposition.decompose")

MOVED_MODULES = [
    ("gxprob.decomposition.training", training),
    ("gxprob.decomposition.evaluation", evaluation),
    ("gxprob.models.robustness", ellipse_robustness),
    ("gxprob.sim.robustness", perturbation),
    ("gxprob.planning.decomposition.training", training),
]

MOVED_OBJECTS = [
    (decompose, "collision_free", reach.collision_free),
    (decompose, "retreat_grasps", reach.retreat_grasps),
    (decompose, "ROTATION_ERROR", reach.ROTATION_ERROR),
    (decompose, "ellipse_grasp_poses", pose.ellipse_grasp_poses),
    (decompose, "shifted_areas", robustness.shifted_areas),
    (decompose, "robustness_features", features.robustness_features),
    (ellipses, "Candidates", Candidates),
    (ellipses, "candidate_ellipses", candidate_ellipses),
    (ellipses, "ellipse_membership", regions.ellipse_membership),
    (training, "DecompositionModel", model.DecompositionModel),  # imported there, no warning
]


@pytest.mark.parametrize(("old", "new"), MOVED_MODULES, ids=[m for m, _ in MOVED_MODULES])
def test_an_old_module_name_warns_and_is_the_new_module(old, new):
    for name in [n for n in sys.modules if n == old or n.startswith(old + ".")]:
        del sys.modules[name]
    with pytest.warns(DeprecationWarning, match="moved to"):
        module = importlib.import_module(old)
    assert module is new


@pytest.mark.parametrize(
    ("module", "name", "new"), MOVED_OBJECTS, ids=[f"{m.__name__}.{n}" for m, n, _ in MOVED_OBJECTS]
)
def test_an_old_object_name_warns_and_is_the_new_object(module, name, new):
    if name in vars(module):  # still imported by the module that uses it: no warning needed
        assert getattr(module, name) is new
        return
    with pytest.warns(DeprecationWarning, match=f"{name} moved to"):
        assert getattr(module, name) is new


@pytest.mark.parametrize(
    "name",
    ["TRAIN_YCB", "TEST_YCB", "training_objects", "holdout_primitives", "camera_azimuths"],
)
def test_the_old_training_module_still_gives_the_objects_of_the_campaign(name):
    with pytest.warns(DeprecationWarning, match=f"{name} moved to"):
        assert getattr(training, name) is getattr(objects, name)
    with pytest.warns(DeprecationWarning, match="MODEL_FILES moved to"):
        assert training.MODEL_FILES == model.MODEL_FILES


def test_the_package_exports_and_the_campaign_exports_still_work():
    import gxprob.decomposition as dec

    assert dec.DecompositionModel is model.DecompositionModel
    assert dec.candidate_ellipses is candidate_ellipses and dec.Candidates is Candidates
    assert dec.ellipse_membership is regions.ellipse_membership
    assert set(dec.__all__) <= set(dir(dec)) | {"DecompositionModel"}
    assert campaign.table2 is evaluation.table2
    assert campaign.train is training.train and campaign.capture_views is objects.capture_views


def test_only_the_campaign_imports_the_simulator():
    import ast
    from pathlib import Path

    root = Path(model.__file__).parent
    for path in root.rglob("*.py"):
        if "campaign" in path.parts:
            continue
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [m for m in names if m.startswith("gxprob.sim")], path
