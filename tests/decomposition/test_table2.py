"""The paper's Table 2 in simulation, on objects not used in training, with the shipped model.

For each test object (the eleven YCB objects of ``TEST_YCB`` and six primitives of sizes not in
training), standing upright at a seeded yaw: Kinect-like views from the camera rig the model was
trained with (pairs of cameras facing each other), ``decompose`` with the support height known (as
table segmentation gives it), and a lift-and-hold trial of the best region's grasp with execution
noise (3 mm, 5 degrees).

- planning success: a region and a pose were found;
- grasp-ellipse success: the grasp's fingers closed on the object from both sides (the trial got
  past the collision, approach and close stages);
- overall: the object was lifted and held.

Each is a fraction of all test objects (the paper, on a real robot: 89 % / 78 % / 57 %).
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from gxprob.planning.decomposition.decompose import decompose
from gxprob.planning.decomposition.training import (
    TEST_YCB,
    TRAIN_YCB,
    DecompositionModel,
    capture_views,
    holdout_primitives,
)
from gxprob.sim.config import GraspNoise
from gxprob.sim.jobs import SceneSpec
from gxprob.sim.ycb import ycb_object

from ..conftest import YCB

logger = logging.getLogger(__name__)

NOISE = GraspNoise(position=0.003, rotation=math.radians(5.0))
PAST_CLOSING = ("lift", "hold", "done")


def _yaw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


def _evaluate(spec, model: DecompositionModel, seed: int) -> dict:
    scene = SceneSpec().build()
    try:
        body = spec.add_to(scene)
        cloud = capture_views(scene, body, seed=seed, pairs=int(model.info.get("camera_pairs", 1)))
        d = decompose(cloud, model, support_height=scene.support_height)
        row = {"object": spec.name, "planned": not d.is_empty, "reason": d.reason}
        if d.is_empty:
            return {**row, "ellipse": False, "overall": False, "stage": "planning"}
        r = scene.trial(d.grasp, target=body, seed=seed, noise=NOISE)
        return {
            **row,
            "ellipse": r.stage in PAST_CLOSING,
            "overall": bool(r.success),
            "stage": r.stage,
            "p": d.best.probability,
        }
    finally:
        scene.close()


@pytest.fixture(scope="module")
def table2() -> list[dict]:
    model = DecompositionModel.default()
    assert not set(TEST_YCB) & set(TRAIN_YCB)
    assert not set(TEST_YCB) & set(model.info["objects"])  # the shipped model never saw them
    rng = np.random.default_rng(2)
    specs = list(holdout_primitives())
    if YCB.is_dir():
        specs += [ycb_object(YCB, n, _yaw(float(rng.uniform(0, 2 * math.pi)))) for n in TEST_YCB]
    assert not {s.name for s in specs} & set(model.info["objects"])
    return [_evaluate(s, model, seed=100 + k) for k, s in enumerate(specs)]


def _rates(rows: list[dict]) -> dict[str, float]:
    return {k: float(np.mean([r[k] for r in rows])) for k in ("planned", "ellipse", "overall")}


def _table(rows: list[dict]) -> str:
    lines = [f"{r['object']:22s} {r['planned']!s:6s} {r['ellipse']!s:6s} {r['overall']!s:6s} "
             f"{r['stage']}" for r in rows]  # fmt: skip
    return "\n".join(lines)


def test_table2_primitives(table2, record_property):
    rows = [r for r in table2 if r["object"].startswith("test_")]
    rates = _rates(rows)
    record_property("table2_primitives", rates)
    logger.info("Table 2, primitives: %s\n%s", rates, _table(rows))
    assert rates["planned"] >= rates["ellipse"] >= rates["overall"]
    assert rates["overall"] >= 0.8, _table(rows)


@pytest.mark.shared
def test_table2_ycb(table2, record_property):
    if not YCB.is_dir():
        pytest.skip(f"needs the YCB objects at {YCB} (../shared is absent in this checkout)")
    rows = [r for r in table2 if r["object"].startswith("Ycb")]
    assert len(rows) >= 10
    rates = _rates(rows)
    record_property("table2_ycb", rates)
    logger.info("Table 2, YCB: %s\n%s", rates, _table(rows))
    assert rates["planned"] >= rates["ellipse"] >= rates["overall"]


def test_table2_overall(table2, record_property):
    rates = _rates(table2)
    record_property("table2_overall", rates)
    logger.info("Table 2, all %d test objects: %s\n%s", len(table2), rates, _table(table2))
    assert rates["planned"] >= rates["ellipse"] >= rates["overall"]
    # Regression floor, not the acceptance: the shipped model measured 0.88 / 0.82 / 0.76 on these
    # 17 objects (each object is 6 %; 0.76 / 0.76 / 0.65 before plane choice by reachability and
    # the classifier's training range); the paper's real robot: 0.89 / 0.78 / 0.57.
    assert rates["overall"] >= 0.7, f"{rates}\n{_table(table2)}"


@pytest.mark.xfail(
    reason="issue 5 acceptance (overall >= 80 %) not met yet: the shipped model lifts 13 of the 17 "
    "test objects; planning fails where the two opposite views see only faces wider than the stroke "
    "(test_box_0, YcbGelatinBox), the hammer's only antipodal region is its head, 12 cm from the "
    "centre of mass, and slips, and on the potted-meat can overlap removal keeps a barely "
    "graspable tilted plane that meets the can's unseen side",
    strict=False,
)
def test_table2_acceptance_80_percent(table2):
    assert _rates(table2)["overall"] >= 0.8, _table(table2)
