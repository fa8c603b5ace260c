"""The planner (eq. 8-11 by importance sampling), the Monte Carlo baseline, GraspSet and the bad
inputs, on the paper2014 pack's views with the built-in dictionary."""

from __future__ import annotations

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import CloudError, UnknownTaskError, ValidationError
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.grasp import Grasp, GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.knowledge.planning import plan
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.planning.baseline import plan_monte_carlo
from gxprob.planning.collision import closing_contacts, collision_free
from gxprob.planning.config import (
    DensityConfig,
    EscalationConfig,
    FeasibilityConfig,
    PlannerConfig,
    ProposalConfig,
    SelectionConfig,
)
from gxprob.planning.planner import Planner
from tests.planning.conftest import cylinder_view, side_grasp

OBJECT = "cleaning spray cylinder"


@pytest.fixture(scope="module")
def kb():
    k = gx.KnowledgeBase.open(":memory:")
    k.load_pack("paper2014")
    yield k
    k.close()


@pytest.mark.parametrize("task", ["store", "pour", "shake"])
def test_the_task_matters(kb, task) -> None:
    rec = kb.object(OBJECT)
    mode = kb.task_constraint(task).mode(rec.admissible_fractions(kb.gripper))
    gs = plan(kb, OBJECT, task, k=3, seed=0)
    assert abs(gs.fractions[0] - mode) <= 0.05
    assert gs.f1[0] > 0 and gs.f2[0] > 0 and gs.scores[0] == pytest.approx(gs.f1[0] * gs.f2[0])
    assert 1.0 <= gs.ess <= gs.info["proposals"] and np.isfinite(gs.log_normalizer)


def test_without_a_task_plans_spread_along_the_object(kb) -> None:
    gs = plan(kb, OBJECT, None, k=5, seed=0)
    assert len(gs) == 5 and np.all(gs.f1 == 1.0)
    assert np.ptp(gs.fractions) > 0.2
    ranking = np.asarray(gs.info["ranking"])  # f2 averaged over jittered poses, best first
    assert ranking.shape == (5,) and np.all(np.diff(ranking) <= 1e-12 * ranking[0])


def test_plans_are_seeded_and_clear_the_cloud_and_floor(kb) -> None:
    a = plan(kb, OBJECT, "pour", k=3, seed=4)
    b = plan(kb, OBJECT, "pour", k=3, seed=4)
    np.testing.assert_array_equal(a.poses, b.poses)
    view = kb.view(OBJECT)
    # the open hand clears the planner's completed cloud (the view and its guessed far side,
    # without flying pixels) at the grasp and at the pre-grasp, and the floor
    cfg = PlannerConfig().feasibility
    planner = Planner(
        view, kb.object(OBJECT).frame, PrototypeDictionary.builtin(), gripper=kb.gripper
    )
    back = a.poses.copy()
    back[:, :3, 3] -= cfg.pregrasp * back[:, :3, :3][:, :, 2]
    for poses in (a.poses, back):
        free = collision_free(
            poses,
            planner.model.points,
            planner.model.plane_z,
            kb.gripper,
            margin=-cfg.hand_clearance,
            finger_clearance=cfg.finger_clearance,
            min_hits=cfg.min_hits,
        )
        assert free.all()
    # and the pads close on visible surface
    count, _, _ = closing_contacts(a.poses, view.points, view.normals, kb.gripper)
    assert np.all(count > 0)


def test_importance_planner_against_monte_carlo_at_equal_budget(kb) -> None:
    # best f1 f2 found with 1024 scored poses (no escalation), mean of 2 seeds, on the four pack
    # objects (pour). IS is never much worse (>= 0.7) and better overall.
    d = PrototypeDictionary.builtin()
    once = PlannerConfig(escalation=EscalationConfig(escalate=0))
    ratios = []
    for rec in kb.objects():
        planner = Planner(
            kb.view(rec), rec.frame, d, kb.task_constraint("pour"), gripper=kb.gripper, config=once
        )
        best_is = np.mean([planner.plan(1, 1024, seed=s).info["best_f1f2"] for s in range(2)])
        best_mc = np.mean(
            [plan_monte_carlo(planner, 1, 1024, seed=s).info["best_f1f2"] for s in range(2)]
        )
        ratios.append(best_is / best_mc)
    assert min(ratios) >= 0.7 and np.mean(ratios) > 1.0


def test_a_round_section_wider_than_the_stroke_gets_no_plan_and_says_so(kb) -> None:
    # the salt cylinder, 7.9 cm across, in an 8 cm hand (a Franka Hand): the open pads cannot
    # clear it by finger_clearance, the planner says why, and plain Monte Carlo finds nothing
    rec = kb.object("salt cylinder")
    narrow = GripperSpec(stroke=0.08, max_force=70.0, name="franka-hand")
    planner = Planner(
        kb.view(rec),
        rec.frame,
        PrototypeDictionary.builtin(),
        kb.task_constraint("pour"),
        gripper=narrow,
    )
    with pytest.raises(ValidationError, match=r"round section is about 0\.0[78]\d m"):
        planner.plan(1, 1024, seed=0)
    tilt = PlannerConfig().proposal.task_tilt
    x, ids, _ = planner.target.pair_centres(1024, np.random.default_rng(0), tilt=tilt)
    assert not np.isfinite(np.add(*planner.target.evaluate(x, ids))).any()


def test_a_thin_search_escalates_its_budget_until_the_task_is_met(kb) -> None:
    # Planner.plan doubles its budget while the top grasp's log f1 lies more than escalate_f1
    # below the best admissible log f1, keeps the run with the highest top f1, and stops once a
    # run is near enough; with escalate=0 it never runs again
    rec = kb.object("salt cuboid")
    args = (kb.view(rec), rec.frame, PrototypeDictionary.builtin(), kb.task_constraint("shake"))
    adm = rec.admissible_fractions(kb.gripper)

    def planner(**changes) -> Planner:
        cfg = PlannerConfig(escalation=EscalationConfig(**changes))
        return Planner(*args, gripper=kb.gripper, admissible=adm, config=cfg)

    # the mode 0.46 is inside the admissible range: no grasp lands within 1e-9 nats of it
    gs = planner(escalate_f1=1e-9).plan(1, 256, seed=0)
    assert gs.info["escalations"] == 2 and gs.info["proposals_total"] == 256 + 512 + 1024
    # each run is reproducible alone: the kept one has the highest top f1 of the three
    tops = [planner(escalate=0).plan(1, n, seed=0) for n in (256, 512, 1024)]
    best = int(np.argmax([t.f1[0] for t in tops]))
    assert gs.f1[0] == tops[best].f1[0] and gs.info["proposals"] == (256, 512, 1024)[best]
    assert np.log(gs.f1[0]) <= planner().best_log_f1() + 1e-3  # the grid's resolution
    # a bar of 50 nats is met at once; escalate=0 never runs again
    easy = planner(escalate_f1=50.0).plan(1, 256, seed=0)
    assert easy.info["escalations"] == 0 and easy.info["proposals_total"] == 256
    assert easy.f1[0] == tops[0].f1[0]
    assert planner(escalate=0, escalate_f1=1e-9).plan(1, 256, seed=0).info["escalations"] == 0
    # the best admissible log f1 by brute force over the admissible fractions
    f = np.linspace(*adm, 2001)
    brute = float(np.max(kb.task_constraint("shake").log_prob(f)))
    assert planner().best_log_f1() == pytest.approx(brute, abs=1e-3)


def test_graspset_indexing(kb) -> None:
    gs = plan(kb, OBJECT, "shake", k=3, seed=0)
    g = gs[0]
    assert (
        isinstance(g, Grasp) and g.score == gs.scores[0] and g.info["prototype"] == gs.prototypes[0]
    )
    sub = gs[1:]
    assert isinstance(sub, GraspSet) and len(sub) == len(gs) - 1 and sub.ess == gs.ess
    assert sub.info["ranking"] == gs.info["ranking"][1:]
    with pytest.raises(IndexError):
        gs[10]
    assert gs.to_dict()["poses"][0] == gs.poses[0].tolist()


def test_collision_check_hand_boxes() -> None:
    cloud = cylinder_view()
    T = side_grasp(0.08)
    inside = T.copy()
    inside[:3, 3] = (-0.03, 0.0, 0.08)  # palm face 1.6 cm behind the front of the cylinder
    low = side_grasp(0.02)  # palm reaches 1.5 cm below the floor
    ok = collision_free(np.array([T, inside, low]), cloud.points, 0.0, DEFAULT_GRIPPER)
    assert ok.tolist() == [True, False, False]


def test_bad_input(kb) -> None:
    hand = kb.gripper
    with pytest.raises(ValidationError, match="empty"):
        plan(kb, OBJECT, "pour", dictionary=PrototypeDictionary(gripper=DEFAULT_GRIPPER))
    with pytest.raises(UnknownTaskError, match="teach"):
        plan(kb, OBJECT, "juggle")
    cloud = cylinder_view()
    frame = ObjectFrame.from_cloud(cloud)
    bare = PointCloud(cloud.points)
    with pytest.raises(CloudError, match="no normals"):
        Planner(bare, frame, PrototypeDictionary.builtin(), gripper=hand)
    # with a viewpoint, normals are estimated and planning works
    seen = PointCloud(cloud.points, viewpoint=(1.0, 0.0, 0.08))
    assert (
        len(Planner(seen, frame, PrototypeDictionary.builtin(), gripper=hand).plan(2, 256, 0)) >= 1
    )
    tiny = PointCloud(cloud.points[:5], normals=cloud.normals[:5])
    with pytest.raises(CloudError, match="kernels"):
        Planner(tiny, frame, PrototypeDictionary.builtin(), gripper=hand)
    with pytest.raises(ValidationError, match="k must"):
        plan(kb, OBJECT, "pour", k=0)


@pytest.mark.parametrize(
    ("group", "bad"),
    [
        (EscalationConfig, {"escalate": -1}),
        (EscalationConfig, {"escalate": 1.5}),
        (EscalationConfig, {"escalate": True}),
        (SelectionConfig, {"align_max": "0.4"}),
        (SelectionConfig, {"advance_step": None}),
        (ProposalConfig, {"sigma_t": "3 mm"}),
        (EscalationConfig, {"escalate_f1": 0.0}),
        (SelectionConfig, {"align_max": -0.1}),
        (SelectionConfig, {"align_max": 1.6}),
        (SelectionConfig, {"advance_steps": -1}),
        (SelectionConfig, {"advance_steps": 2.0}),
        (SelectionConfig, {"advance_step": 0.0}),
        (SelectionConfig, {"robust_infeasible": 0.0}),
        (SelectionConfig, {"lever_scale": -0.01}),
        (ProposalConfig, {"rounds": 0}),
        (FeasibilityConfig, {"axis_snap": 0.8}),
        (DensityConfig, {"score_points": 2.5}),
    ],
)
def test_planner_config_refuses_bad_settings(group, bad) -> None:
    key = next(iter(bad))
    with pytest.raises(ValidationError, match=key):
        group(**bad)
    with pytest.warns(DeprecationWarning), pytest.raises(ValidationError, match=key):
        PlannerConfig(**bad)  # the flat form of release 0.2 validates the same


def test_planner_config_takes_numpy_numbers_and_no_view_limit() -> None:
    cfg = PlannerConfig(
        escalation=EscalationConfig(escalate=np.int64(1)),
        selection=SelectionConfig(advance_step=np.float32(0.005)),
        feasibility=FeasibilityConfig(max_view_angle=None),
    )
    assert cfg.escalation.escalate == 1 and cfg.feasibility.max_view_angle is None
