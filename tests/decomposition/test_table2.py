"""The paper's Table 2 in simulation, on objects not used in training, with the shipped model.

The evaluation is :func:`gxprob.decomposition.campaign.evaluation.table2` (notebook 04 runs the
same): the eleven YCB objects of ``TEST_YCB`` and six primitives of sizes not in training, each
standing upright at a seeded yaw, seen by the camera rig the model was trained with (two pairs of
opposite cameras, +-x and +-y, the default since issue 5; the paper used one pair), decomposed
with the support height known, and a lift-and-hold trial of the best region's grasp with execution
noise (3 mm, 5 degrees). Planning / grasp-ellipse / overall success are fractions of all test
objects (the paper, on a real robot: 89 % / 78 % / 57 %). Each object is 1/17 = 5.9 % of the
overall figures, so the floors below sit one object under the measured figures.
"""

from __future__ import annotations

import logging

import pytest

from gxprob.decomposition.campaign.evaluation import Table2, holdout_objects, table2
from gxprob.decomposition.campaign.objects import (
    CAMERA_PAIRS,
    TEST_YCB,
    TRAIN_YCB,
    training_objects,
)
from gxprob.decomposition.model import DecompositionModel
from gxprob.errors import ValidationError

from ..conftest import YCB

logger = logging.getLogger(__name__)


@pytest.fixture(scope="module")
def result() -> Table2:
    model = DecompositionModel.default()
    assert model.info["camera_pairs"] == CAMERA_PAIRS  # the shipped model uses the default rig
    assert not set(TEST_YCB) & set(TRAIN_YCB)
    assert not set(TEST_YCB) & set(model.info["objects"])  # the shipped model never saw them
    specs = holdout_objects(YCB if YCB.is_dir() else None)
    assert not {s.name for s in specs} & set(model.info["objects"])
    return table2(specs, model, seed=100)


def test_table2_primitives(result, record_property):
    rates = result.rates("test_")
    record_property("table2_primitives", rates)
    logger.info("Table 2, primitives: %s\n%s", rates, result.table())
    assert rates["planned"] >= rates["ellipse"] >= rates["overall"]
    # measured 1.00 / 1.00 / 1.00 on the six primitives; floor: 5 of 6 (one object is 17 %)
    assert rates["overall"] >= 0.8, result.table()


@pytest.mark.shared
def test_table2_ycb(result, record_property):
    if not YCB.is_dir():
        pytest.skip(f"needs the YCB objects at {YCB} (../shared is absent in this checkout)")
    rates = result.rates("Ycb")
    assert len([r for r in result.rows if r.object.startswith("Ycb")]) == len(TEST_YCB)
    record_property("table2_ycb", rates)
    logger.info("Table 2, YCB: %s\n%s", rates, result.table())
    assert rates["planned"] >= rates["ellipse"] >= rates["overall"]
    # a regression floor, not a measure of generality: these objects chose the four-camera rig
    # (the generality claim is tests/evaluation/test_headline.py, on objects that chose nothing).
    # Measured 10 of 11 lifted and held (the gelatin box fails at the close); floor 8 of 11.
    assert rates["overall"] >= 8 / 11 - 1e-9, f"{rates}\n{result.table()}"


def test_table2_overall(result, record_property):
    rates = result.rates()
    record_property("table2_overall", rates)
    logger.info("Table 2, all %d test objects: %s\n%s", len(result.rows), rates, result.table())
    assert rates["planned"] >= rates["ellipse"] >= rates["overall"]
    if not YCB.is_dir():
        pytest.skip(f"the floors are on the 17 objects; needs the YCB objects at {YCB}")
    assert len(result.rows) == 17
    # Regression floors, one object (1/17 = 5.9 %) under the figures the shipped model measured
    # on these 17 objects with four cameras: 1.00 / 0.94 / 0.94 (17, 16, 16 of 17; YcbGelatinBox
    # fails at the close stage). With the paper's two cameras (+-x) the previous model measured
    # 0.88 / 0.82 / 0.76; the paper's real robot: 0.89 / 0.78 / 0.57.
    assert rates["planned"] >= 0.94, f"{rates}\n{result.table()}"  # 16 / 17
    assert rates["ellipse"] >= 0.88, f"{rates}\n{result.table()}"  # 15 / 17
    assert rates["overall"] >= 0.88, f"{rates}\n{result.table()}"  # 15 / 17


@pytest.mark.shared
def test_table2_acceptance_80_percent(result):
    """Issue 5's acceptance: overall success >= 80 % on the 17 held-out objects (paper: 57 %)."""
    if not YCB.is_dir():
        pytest.skip(f"the acceptance is on the 17 objects; needs the YCB objects at {YCB}")
    assert len(result.rows) == 17
    assert result.rates()["overall"] >= 0.8, result.table()


def test_table2_refuses_training_objects():
    model = DecompositionModel.default()
    with pytest.raises(ValidationError, match="training objects"):
        table2(training_objects()[:1], model)
    with pytest.raises(ValidationError, match="at least one"):
        table2([], model)
    with pytest.raises(ValidationError, match="select"):
        table2(holdout_objects(), model, select=[6])


def test_table2_select_keeps_the_seeds_of_the_whole_table(result):
    """A selection (notebook 04's small mode) gives the same rows as the whole table."""
    model = DecompositionModel.default()
    specs = holdout_objects(YCB if YCB.is_dir() else None)
    part = table2(specs, model, seed=100, select=[3, 5])
    assert part.rows == (result.rows[3], result.rows[5])
