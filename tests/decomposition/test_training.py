"""Training of the decomposition: thresholds, clusters, SVM, the model file, and a tiny campaign."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from sklearn.svm import SVC

from gxprob.decomposition.campaign.objects import (
    CAMERA_PAIRS,
    TEST_YCB,
    TRAIN_YCB,
    camera_azimuths,
    holdout_primitives,
    training_objects,
)
from gxprob.decomposition.campaign.training import TrainingData, collect, fit, youden_threshold
from gxprob.decomposition.elevation import ElevationPrior
from gxprob.decomposition.model import DecompositionModel
from gxprob.errors import FileFormatError, ValidationError
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.ellipse_robustness import EllipseRobustness
from gxprob.sim.jobs import ObjectSpec


def test_youden_threshold_by_hand():
    # successes at 1, 2, 3, 3.2; failures at 2.5, 4, 5. "below 3.6" (midway 3.2 - 4): TPR 1,
    # FPR 1/3, J = 2/3; "below 2.25": TPR 1/2, FPR 0, J = 1/2; nothing else does better
    x = [1.0, 2.0, 3.0, 3.2, 4.0, 5.0, 2.5]
    y = [True, True, True, True, False, False, False]
    assert youden_threshold(x, y, below=True) == pytest.approx(3.6)
    # above: successes large -> threshold between the largest failure and the smallest success
    assert youden_threshold([5, 6, 1, 2], [True, True, False, False], below=False) == 3.5
    with pytest.raises(ValidationError, match="successful and failed"):
        youden_threshold([1.0, 2.0], [True, True], below=True)


def _synthetic(seed: int = 0, n: int = 120) -> TrainingData:
    """A campaign whose answers are known: success iff b < 0.03 m; sweeps fail beyond diff 1e-3."""
    rng = np.random.default_rng(seed)
    b = rng.uniform(0.01, 0.05, n)
    area = math.pi * 0.03 * b
    shifted = area[:, None, None] + rng.choice([0.0, 5e-4, 2e-3], (n, 6, 3))
    swept = np.arange(0, n, 2)
    diff = np.abs(shifted[swept] - area[swept, None, None])
    return TrainingData(
        obj=np.zeros(n, dtype=np.int64), a=np.full(n, 0.03), b=b,
        elevation=rng.uniform(0, math.pi / 2, n), colli=rng.uniform(-1.0, -0.8, n),
        angle=rng.uniform(2.5, math.pi, n), area=area, shifted=shifted, success=b < 0.03,
        swept=swept, sweep_success=diff < 1e-3, names=["synthetic"],
    )  # fmt: skip


def test_fit_learns_the_known_answers():
    data = _synthetic()
    model = fit(data, n_clusters=3, seed=0)
    # eq. (5) threshold: between the successful (<= 5e-4) and failed (2e-3) differences
    assert 5e-4 < model.t < 2e-3
    # 95 % of the successful trials pass the contact thresholds
    ok = data.success
    assert np.mean(data.colli[ok] <= model.t_colli) == pytest.approx(0.95, abs=0.02)
    assert np.mean(data.angle[ok] >= model.t_theta) == pytest.approx(0.95, abs=0.02)
    np.testing.assert_allclose(
        model.elevation_prior.probabilities,
        ElevationPrior.from_elevations(data.elevation[ok]).probabilities,
    )
    # the SVM separates b < 0.03 from b > 0.03 (a 1-D boundary, the other 8 features noise, 120
    # training ellipses; chance is 50 %): at least 85 % right on 120 fresh ellipses
    fresh = _synthetic(seed=1)
    p_dir = (np.abs(fresh.shifted - fresh.area[:, None, None]) < model.t).mean(axis=2)
    X = np.column_stack([fresh.a, fresh.b, fresh.elevation, p_dir])
    assert np.mean((model.svm_decision(X) > 0) == fresh.success) >= 0.85
    # every sweep trial updated its cluster's posterior
    assert int(model.robustness.n_trials.sum()) == data.sweep_success.size
    assert model.means.shape == (3, 9) and model.robustness.n_clusters == 3


def test_svm_in_numpy_equals_scikit_learn():
    rng = np.random.default_rng(3)
    Z = rng.normal(size=(80, 9))
    y = (Z[:, 0] ** 2 + Z[:, 1] > 0.5).astype(np.int64)
    svc = SVC(kernel="rbf", gamma="scale").fit(Z, y)
    offset, scale = rng.normal(size=9), rng.uniform(0.5, 2.0, 9)
    model = DecompositionModel(
        t=1e-3, t_colli=-0.9, t_theta=2.5, elevation_prior=ElevationPrior.uniform(),
        means=rng.normal(size=(2, 9)), scale=scale, robustness=EllipseRobustness(2),
        support_vectors=svc.support_vectors_, dual_coef=svc.dual_coef_[0],
        intercept=float(svc.intercept_[0]), gamma=float(svc._gamma), offset=offset,
    )  # fmt: skip
    X = rng.normal(size=(50, 9)) * scale + offset
    np.testing.assert_allclose(
        model.svm_decision(X), svc.decision_function((X - offset) / scale), atol=1e-9
    )


def test_model_round_trip_without_pickle(tmp_path):
    model = fit(_synthetic(), n_clusters=3, seed=0)
    model.robustness.update(0, "+x", True)
    path = model.save(tmp_path / "m")
    with np.load(path / "model.npz", allow_pickle=False) as z:  # plain arrays only
        assert all(z[k].dtype != object for k in z.files)
    json.loads((path / "model.json").read_text())
    back = DecompositionModel.load(path)
    for name in ("means", "scale", "support_vectors", "dual_coef", "offset"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert (back.t, back.t_colli, back.t_theta, back.gamma) == (
        model.t, model.t_colli, model.t_theta, model.gamma,
    )  # fmt: skip
    np.testing.assert_array_equal(back.robustness.successes, model.robustness.successes)
    with pytest.raises(FileFormatError, match="no decomposition model"):
        DecompositionModel.load(tmp_path / "missing")


def test_the_shipped_model_and_the_split():
    model = DecompositionModel.default()
    assert model is DecompositionModel.default()  # loaded once
    assert 0.0 < model.t < 0.01 and -1.0 < model.t_colli < 0.0 and 0.0 < model.t_theta <= math.pi
    assert model.robustness.n_trials.sum() > 0
    p = model.robustness.grasp_probability()
    assert p.shape == (model.robustness.n_clusters,) and np.all((p > 0) & (p < 1))
    assert not set(TEST_YCB) & set(TRAIN_YCB)
    assert not set(TEST_YCB) & set(model.info["objects"])
    train_sizes = {o.size for o in training_objects()}
    assert not {o.size for o in holdout_primitives()} & train_sizes


def test_the_camera_rig_is_two_opposite_pairs_at_x_and_y():
    np.testing.assert_allclose(camera_azimuths(1), [0.0, math.pi])  # the paper's two Kinects
    # the default (issue 5): +-x and +-y; each camera's opposite is in the rig
    assert CAMERA_PAIRS == 2
    np.testing.assert_allclose(np.sort(camera_azimuths()), np.arange(4) * math.pi / 2, atol=1e-12)
    az = camera_azimuths(3)
    assert len(az) == 6 and np.allclose(np.sort(np.mod(az + math.pi, 2 * math.pi)), np.sort(az))
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValidationError, match="positive integer"):
            camera_azimuths(bad)


def test_the_training_script_defaults_to_the_rig_and_the_model_records_it():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "scripts" / "train_decomposition.py"
    spec = importlib.util.spec_from_file_location("train_decomposition", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.make_parser().parse_args([]).camera_pairs == CAMERA_PAIRS
    assert DecompositionModel.default().info["camera_pairs"] == CAMERA_PAIRS


def test_a_tiny_campaign_in_simulation():
    """Two objects, a few ellipses each, one sweep of 2 steps: the data the fit consumes."""
    objects = [
        ObjectSpec.cylinder(0.03, 0.15, name="cyl"),
        ObjectSpec.box((0.05, 0.12, 0.04), name="wide"),
    ]
    data = collect(
        objects,
        max_ellipses=4,
        max_swept=1,
        steps=2,
        backend="local",
        seed=0,
        gripper=DEFAULT_GRIPPER,
    )
    n = len(data.success)
    assert 1 <= n <= 8 and data.shifted.shape == (n, 6, 2)
    assert data.sweep_success.shape == (len(data.swept), 6, 2) and 1 <= len(data.swept) <= 2
    assert data.names == ["cyl", "wide"]
    assert data.success.any()  # a 6 cm cylinder is graspable across its axis
    assert np.all(data.area > 0.0) and np.all((data.angle > 0) & (data.angle <= math.pi))
    assert data.seconds["n_trials"] == n + data.sweep_success.size
