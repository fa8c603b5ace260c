"""The 2014 paper's experiment on the shipped pack: Fig. 3 (attributes), Fig. 4 (induction),
Fig. 5 (task-constraint modes) and Fig. 6 (inferred grasp fractions), paper values beside ours."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

import gxprob as gx

POTATO, SPRAY, SALT_CYL, SALT_BOX = (
    "mashed potato cuboid",
    "cleaning spray cylinder",
    "salt cylinder",
    "salt cuboid",
)

# Fig. 3 of the paper: (b/a, c/a) and l_o / l_g.
FIG3 = {
    POTATO: ((0.76, 0.28), 2.76),
    SPRAY: ((0.34, 0.19), 2.75),
    SALT_CYL: ((0.46, 0.16), 2.02),
    SALT_BOX: ((0.54, 0.26), 1.93),
}

# Fig. 5: demonstrated fractions (store, pour, shake).
FIG5 = {
    POTATO: (0.21, 0.80, 0.51),
    SPRAY: (0.20, 0.81, 0.44),
    SALT_CYL: (0.29, 0.66, 0.46),
    SALT_BOX: (0.28, 0.69, 0.45),
}
SIGMA = 0.10 / 1.96


def kb_with(scenario: str) -> gx.KnowledgeBase:
    kb = gx.KnowledgeBase.open(":memory:")
    kb.load_pack("paper2014", scenario=scenario)
    return kb


@pytest.fixture(scope="module")
def fig4():
    with kb_with("fig4") as kb:
        yield kb


def test_fig3_elongation_and_size_measured_from_one_view():
    with kb_with("none") as kb:
        rows = {o.name: o for o in kb.objects()}
        assert set(rows) == set(FIG3)
        for name, (elong, size) in FIG3.items():
            ours = rows[name].attributes
            # issue tolerance: elongation within 0.03 of the figure; l_o / l_g within 2 %
            assert ours["elongation"] == pytest.approx(elong, abs=0.03), name
            assert ours["size"][0] == pytest.approx(size, rel=0.02), name


def test_fig3_roundness_tells_the_salt_cylinder_from_the_salt_cuboid():
    with kb_with("none") as kb:
        cyl = kb.object(SALT_CYL).attributes["roundness"][0]
        box = kb.object(SALT_BOX).attributes["roundness"][0]
        assert cyl - box > 0.4, (cyl, box)


def test_fig4_induction_for_pour(fig4):
    cyl = fig4.affords(SALT_CYL, "pour")
    assert cyl.rule_decision
    assert cyl.probability > 0.5 and cyl.decision
    potato = fig4.affords(POTATO, "pour")
    assert not potato.rule_decision
    assert potato.probability < 0.5 and not potato.decision
    # the potato's own example is the nearest negative (distance 0)
    assert potato.evidence["elongation"].nearest_negative == pytest.approx(0.0)
    assert fig4.verify() == []


def test_fig4_relabelling_the_potato_disproves_elongation_for_pour(views):
    with kb_with("fig4") as kb:
        before = kb.affords(POTATO, "pour").evidence["elongation"]
        assert not before.irrelevant_by_rule
        kb.teach(gx.Demonstration(task="pour", object=POTATO, afforded=True))
        after = kb.affords(POTATO, "pour")
        assert after.evidence["elongation"].irrelevant_by_rule
        assert after.evidence["elongation"].relevance < 0.5
        assert after.evidence["elongation"].relevance < before.relevance
        # a box that is not elongated (a 12 cm cube-like carton) now affords pour by the rule
        kb.observe(views("box", (0.10, 0.11, 0.12), 25.0), "squat box")
        squat = kb.affords("squat box", "pour")
        assert kb.object("squat box").attributes["elongation"][0] > 0.8
        assert squat.rule_decision
        assert kb.verify() == []


def brute_force_mode(fractions, weights):
    y = np.linspace(0.0, 1.0, 100_001)
    mass = norm.cdf(1, fractions, SIGMA) - norm.cdf(0, fractions, SIGMA)
    t = (
        np.asarray(weights)[:, None]
        / mass[:, None]
        * norm.pdf(y[None], np.asarray(fractions)[:, None], SIGMA)
    ).sum(0)
    return float(y[np.argmax(t)])


@pytest.mark.parametrize("task_index, task", [(0, "store"), (1, "pour"), (2, "shake")])
def test_fig5_task_constraint_modes(task_index, task):
    with kb_with("fig5") as kb:
        fractions = [FIG5[o][task_index] for o in FIG5]
        weights = [FIG3[o][1] for o in FIG5]  # pi_n proportional to the paper's l_n / l_g
        expected = brute_force_mode(fractions, weights)
        assert kb.task_constraint(task).mode() == pytest.approx(expected, abs=0.03)
        assert len(kb.task_constraint(task).components) == 4
        assert kb.verify() == []


# Fig. 6: the paper's inferred ("Per.") fractions beside ours. Ours is the single demonstration's
# fraction clipped to where a 7 cm palm stays on the object. Each difference, explained:
FIG6_INFERRED = {
    # potato, shake: 44 % in the paper, 46 % ours (the salt cylinder's shake demonstration). The
    # paper reports the executed grasp, which the part-based planner moved to where the box's
    # local shape matched a prototype; our figure is the task constraint alone.
    (POTATO, "shake"): 0.44,
    # spray, store: 31 % in the paper, 21 % ours. The paper names the arm: grasping low meant
    # moving "so as to not crash into the table", which pushed the executed grasp up.
    (SPRAY, "store"): 0.31,
    # spray, shake: 50 % in the paper, 46 % ours; the planner's shape match, as for the potato.
    (SPRAY, "shake"): 0.50,
    # salt cylinder, store: 58 % in the paper, 25 % ours: 21 % is clipped to l_g / (2 a) on this
    # short object; the paper's arm could not reach that low without touching the table.
    (SALT_CYL, "store"): 0.58,
    # salt cylinder, pour: 50 % in the paper, 64 % ours; the same reach limit near the top.
    (SALT_CYL, "pour"): 0.50,
}
FIG6_OBSERVED = {(POTATO, "store"): 0.21, (SPRAY, "pour"): 0.64, (SALT_CYL, "shake"): 0.46}
"""The demonstrated (observed) fractions of Fig. 6 that the inferred ones come from."""


def test_fig6_inferred_fractions_are_the_clipped_task_modes():
    with kb_with("fig6") as kb:
        assert not kb.affords(POTATO, "pour").rule_decision  # the X of Fig. 6
        for (obj, task), fraction in FIG6_OBSERVED.items():  # the demonstrations, as taught
            (demo,) = [d for d in kb.demonstrations(task) if d["object"] == obj]
            assert demo["fraction"] == pytest.approx(fraction, abs=1e-9)
        for (obj, task), paper in FIG6_INFERRED.items():
            record = kb.object(obj)
            # the admissible range by hand: the palm (l_g) stays on the main axis (length a)
            half = kb.gripper.palm_height / (2.0 * record.frame.extents[0])
            lo, hi = record.admissible_fractions(kb.gripper)
            assert (lo, hi) == pytest.approx((half, 1.0 - half), abs=1e-12)
            # the mode by brute force: t(y) on a dense grid of the admissible range (not the
            # implementation's clipped closed form)
            y = np.linspace(lo, hi, 200_001)
            expected = float(y[np.argmax(kb.task_constraint(task).log_prob(y))])
            ours = kb.infer_fraction(obj, task)
            assert ours == pytest.approx(expected, abs=1e-4), (obj, task, ours, expected, paper)
        assert kb.verify() == []


def test_load_pack_is_idempotent():
    with kb_with("fig6") as kb:
        snapshot = kb.stored_snapshots()
        n_events = len(kb.history())
        again = kb.load_pack("paper2014", scenario="fig6")
        assert again == {"objects": 0, "views": 0, "demonstrations": 0}
        assert kb.stored_snapshots() == snapshot
        assert len(kb.history()) == n_events
