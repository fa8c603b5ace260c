"""kb.practice in PyBullet: plan with exploration, try, record; the knowledge base learns from it,
and the upgrade of a knowledge base written before the learning loop (issue 14)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

import gxprob as gx

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def test_practice_records_every_trial_and_draws_its_curve(tmp_path) -> None:
    from gxprob import sim

    kb = gx.KnowledgeBase.open(tmp_path / "practice.sqlite")
    kb.load_pack("paper2014")
    spec = sim.ObjectSpec.cylinder(0.03, 0.16, mass=0.3)
    with sim.Scene(seed=3) as scene:
        kb.observe(scene.camera.capture(spec.add_to(scene)), "bottle", simulated=spec)
    seen = []
    result = kb.practice("bottle", "shake", trials=3, seed=5, proposals=512,
                         progress=lambda done, n: seen.append((done, n)))  # fmt: skip
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert [t["index"] for t in result.trials] == [0, 1, 2]
    assert len({round(t["yaw"], 6) for t in result.trials}) == 3  # three placements
    recorded = kb.trials(object="bottle")
    assert [t["id"] for t in recorded] == [t["trial_id"] for t in result.trials]
    assert all(t["info"]["provenance"]["task"] == "shake" for t in recorded)
    assert np.array_equal(result.successes, [t["success"] for t in recorded])
    np.testing.assert_allclose(result.curve[-1], result.successes.mean())
    tried, _ = kb.grasp_success().tried(kb.object("bottle").id, "shake")
    assert tried.shape == (3, 6)
    assert kb.object("bottle").n_views == 4  # the first view and one per trial
    assert kb.verify() == []
    png = tmp_path / "curve.png"
    result.plot(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_knowledge_base_from_before_the_learning_loop_opens_and_plans_as_before(tmp_path):
    copy = tmp_path / "old.gxkb"
    shutil.copy(FIXTURES / "kb_pre_learning.gxkb", copy)
    expected = json.loads((FIXTURES / "kb_pre_learning.json").read_text())
    with gx.KnowledgeBase.open(copy) as kb:
        assert kb.verify() == []
        rows = kb.prototypes()  # it started from the built-in dictionary, untouched
        assert all(r["origin"] == "builtin" and not r["demonstrations"] for r in rows)
        for key, want in expected["plans"].items():
            name, task, seed = key.split("/")
            gs = kb.plan(name, task, k=3, seed=int(seed))
            poses = hashlib.sha256(np.ascontiguousarray(gs.poses).tobytes()).hexdigest()
            assert poses == want["poses"], key  # the grasps to the bit
            # the scores to 1e-12: their last bits follow the installed numpy / BLAS build (the old
            # code itself, c4bae09, no longer reproduces the first run's digest in a fresh venv)
            np.testing.assert_allclose(gs.scores, want["scores_values"], rtol=1e-12, err_msg=key)
        # and it learns from now on
        salt = kb.object("salt cylinder")
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = (0, 1, 0), (0, 0, 1), (1, 0, 0)
        pose[:3, 3] = salt.frame.position_at(0.5)  # a side grasp across the middle
        kb.teach(gx.Demonstration(task="shake", object=salt, grasp=pose))
        assert sum(len(r["demonstrations"]) for r in kb.prototypes()) == 1
        assert kb.verify() == []


def test_practice_in_batches_on_a_process_pool(tmp_path) -> None:
    from gxprob import sim

    kb = gx.KnowledgeBase.open(tmp_path / "pool.sqlite")
    kb.load_pack("paper2014")
    spec = sim.ObjectSpec.box([0.05, 0.05, 0.14], mass=0.2)
    with sim.Scene(seed=2) as scene:
        kb.observe(scene.camera.capture(spec.add_to(scene)), "box", simulated=spec)
    result = kb.practice("box", "shake", trials=4, workers=2, seed=3, proposals=512)
    assert [t["index"] for t in result.trials] == [0, 1, 2, 3]
    recorded = kb.trials(object="box")
    assert [t["id"] for t in recorded] == [t["trial_id"] for t in result.trials]
    assert all(t["stage"] != "error" for t in result.trials), result.trials
    assert len({t["seed"] for t in result.trials}) == 4  # four placements and noise seeds
    assert all(t["info"]["provenance"]["task"] == "shake" for t in recorded)  # through the pool
    assert kb.verify() == []
