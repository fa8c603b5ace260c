"""The planner's parts (target, samplers, selection, grouped config) and the names of release 0.2
they replace, which keep working for one release with a DeprecationWarning."""

from __future__ import annotations

import dataclasses
import importlib
import sys

import numpy as np
import pytest

from gxprob.distributions.cross_correlation import CrossCorrelation
from gxprob.geometry.frame import ObjectFrame
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.prototypes import PrototypeDictionary
from gxprob.planning.baseline import plan_monte_carlo
from gxprob.planning.config import (
    EscalationConfig,
    FeasibilityConfig,
    PlannerConfig,
    ProposalConfig,
    SelectionConfig,
)
from gxprob.planning.planner import Planner
from gxprob.planning.proposal import kernel_sds, log_proposal, perturb
from gxprob.planning.samplers import (
    ImportanceSampler,
    MonteCarloSampler,
    Particles,
    Sampler,
)
from gxprob.planning.selection import robust_log_f2, select
from gxprob.planning.target import PlanTarget
from tests.planning.conftest import cylinder_view


@pytest.fixture(scope="module")
def planner() -> Planner:
    view = cylinder_view()
    d = PrototypeDictionary.builtin()
    return Planner(view, ObjectFrame.from_cloud(view), d, gripper=DEFAULT_GRIPPER)


def test_flat_config_construction_and_reads_warn_and_work() -> None:
    with pytest.warns(DeprecationWarning, match="flat PlannerConfig"):
        flat = PlannerConfig(pregrasp=0.04, escalate=0, rounds=2)
    grouped = PlannerConfig(
        proposal=ProposalConfig(rounds=2),
        feasibility=FeasibilityConfig(pregrasp=0.04),
        escalation=EscalationConfig(escalate=0),
    )
    assert flat == grouped and flat.selection == SelectionConfig()
    with pytest.warns(DeprecationWarning, match=r"PlannerConfig\.feasibility\.pregrasp"):
        assert grouped.pregrasp == 0.04
    with pytest.raises(AttributeError):
        grouped.no_such_setting  # noqa: B018
    with pytest.raises(TypeError, match="no_such_setting"):
        PlannerConfig(no_such_setting=1)
    # flat settings apply on top of the groups given; replace works on groups
    with pytest.warns(DeprecationWarning):
        both = PlannerConfig(proposal=ProposalConfig(rounds=2), shrink=0.25)
    assert both.proposal == ProposalConfig(rounds=2, shrink=0.25)
    lever = dataclasses.replace(grouped, selection=SelectionConfig(lever_scale=0.0))
    assert lever.selection.lever_scale == 0.0 and lever.proposal == grouped.proposal
    assert dataclasses.asdict(grouped)["feasibility"]["pregrasp"] == 0.04


def test_moved_modules_and_names_warn_and_resolve() -> None:
    from gxprob.knowledge import planning as kb_planning

    sys.modules.pop("gxprob.planning.api", None)
    with pytest.warns(DeprecationWarning, match="gxprob.knowledge.planning"):
        api = importlib.import_module("gxprob.planning.api")
    assert api is kb_planning and api.plan is kb_planning.plan
    import gxprob.planning as planning

    planning.__dict__.pop("plan", None)
    with pytest.warns(DeprecationWarning, match="gxprob.planning.plan"):
        assert planning.plan is kb_planning.plan
    import gxprob.planning.scores as scores

    with pytest.warns(DeprecationWarning, match="cross_correlation"):
        assert scores.CrossCorrelation is CrossCorrelation


def test_planner_without_gripper_warns_and_uses_the_reference_hand() -> None:
    view = cylinder_view()
    with pytest.warns(DeprecationWarning, match="gripper="):
        p = Planner(view, ObjectFrame.from_cloud(view), PrototypeDictionary.builtin())
    assert p.gripper == DEFAULT_GRIPPER


def test_old_planner_methods_warn_and_match_the_parts(planner) -> None:
    t, cfg = planner.target, planner.config.proposal
    with pytest.warns(DeprecationWarning, match="target.pair_centres"):
        old = planner.pair_centres(40, np.random.default_rng(1))
    new = t.pair_centres(40, np.random.default_rng(1), tilt=cfg.task_tilt)
    for a, b in zip(old, new, strict=True):
        np.testing.assert_array_equal(a, b)
    x, ids, anchors = new
    with pytest.warns(DeprecationWarning, match="target.evaluate"):
        ev = planner.evaluate(x, ids)
    np.testing.assert_array_equal(ev[0], t.evaluate(x, ids)[0])
    np.testing.assert_array_equal(ev[1], t.evaluate(x, ids)[1])
    with pytest.warns(DeprecationWarning, match="perturb"):
        px = planner.perturb(x, 0.003, 0.08, np.random.default_rng(2), anchors)
    np.testing.assert_array_equal(
        px, perturb(cfg, x, 0.003, 0.08, np.random.default_rng(2), anchors)
    )
    with pytest.warns(DeprecationWarning, match="log_proposal"):
        lq = planner.log_proposal(px, ids, x, ids, 0.003, 0.08, anchors)
    np.testing.assert_array_equal(lq, log_proposal(cfg, px, ids, x, ids, 0.003, 0.08, anchors))
    with pytest.warns(DeprecationWarning, match="kernel_sds"):
        sds = planner._sigmas(0.003, 0.08)
    np.testing.assert_array_equal(sds[1], kernel_sds(cfg, 0.003, 0.08)[1])
    lf2 = t.evaluate(x, ids)[1]
    with pytest.warns(DeprecationWarning, match="robust_log_f2"):
        r = planner.robust_log_f2(x, ids, lf2, np.random.default_rng(3))
    np.testing.assert_array_equal(r, robust_log_f2(t, x, ids, lf2, np.random.default_rng(3)))
    with pytest.raises(AttributeError):
        planner.no_such_method  # noqa: B018


def test_relaxing_returns_a_new_target_and_leaves_the_shared_one_alone(planner) -> None:
    t = planner.target
    relaxed = t.relax()
    assert relaxed is not t and relaxed.relaxed and not t.relaxed
    assert relaxed.model is t.model and relaxed.f2 is t.f2  # the heavy parts are shared
    x, _, _ = t.pair_centres(200, np.random.default_rng(4), tilt=0.0)
    np.testing.assert_array_equal(relaxed.feasible(x), t.feasible(x, relaxed=True))
    np.testing.assert_array_equal(t.feasible(x), relaxed.feasible(x, relaxed=False))
    strict, loose = t.feasible(x), relaxed.feasible(x)
    assert np.all(loose[strict]) and loose.sum() >= strict.sum()  # relaxed asks less


def test_samplers_are_interchangeable_behind_one_call(planner) -> None:
    t = planner.target
    for sampler in (ImportanceSampler(), MonteCarloSampler()):
        assert isinstance(sampler, Sampler)
        rng = np.random.default_rng(0)
        p = sampler.sample(t, 192, rng)
        assert isinstance(p, Particles) and len(p) == 192 and p.found
        assert p.poses.shape == (192, 4, 4) and p.ids.shape == p.log_f1.shape == (192,)
        assert p.best == float(np.max(p.log_f1 + p.log_f2))
        again = sampler.sample(t, 192, np.random.default_rng(0))
        np.testing.assert_array_equal(again.poses, p.poses)
    # the importance sampler weighs its particles (pooled rounds), plain Monte Carlo does not
    p_is = ImportanceSampler().sample(t, 192, np.random.default_rng(0))
    assert p_is.log_weights is not None and len(p_is.rounds) == 3
    assert MonteCarloSampler().sample(t, 64, np.random.default_rng(0)).log_weights is None
    # any sampler plugs into the facade; an unweighted one reports no ESS
    view = cylinder_view()
    mc = Planner(
        view,
        ObjectFrame.from_cloud(view),
        PrototypeDictionary.builtin(),
        gripper=DEFAULT_GRIPPER,
        sampler=MonteCarloSampler(),
    ).plan(2, 256, seed=0)
    assert mc.info["planner"] == "monte-carlo" and np.isnan(mc.ess) and len(mc) >= 1
    # the baseline takes the planner or its target
    a, b = plan_monte_carlo(planner, 2, 128, seed=5), plan_monte_carlo(t, 2, 128, seed=5)
    np.testing.assert_array_equal(a.poses, b.poses)


def test_select_of_release_02_warns_and_matches(planner) -> None:
    t = planner.target
    rng = np.random.default_rng(6)
    p = ImportanceSampler().sample(t, 192, rng)
    state = rng.bit_generator.state
    new = select(t, p, 2, rng)
    rng.bit_generator.state = state
    with pytest.warns(DeprecationWarning, match="select"):
        old = select(planner, p.poses, p.ids, p.log_f1, p.log_f2, 2, rng)
    np.testing.assert_array_equal(new.poses, old.poses)
    np.testing.assert_array_equal(new.ranking, old.ranking)


def test_plan_target_factors(planner) -> None:
    t: PlanTarget = planner.target
    x, ids, _ = t.pair_centres(100, np.random.default_rng(7), tilt=0.0)
    lf1, lf2 = t.evaluate(x, ids)
    np.testing.assert_array_equal(lf1, t.log_f1(x))  # no task: 0 everywhere
    ok = np.isfinite(lf2)
    assert ok.any() and not ok.all()
    np.testing.assert_array_equal(lf2[ok], t.log_f2(x[ok], ids[ok]))
    assert np.all(t.feasible(x[ok]))


def _top_grasp(x: float, z: float, tilt: float = 0.0) -> np.ndarray:
    """A hand coming down (approach -z, tilted by ``tilt`` about y), closing along x."""
    c, s = np.cos(tilt), np.sin(tilt)
    T = np.eye(4)
    T[:3, 2] = (s, 0.0, -c)
    T[:3, 0] = (c, 0.0, s)
    T[:3, 1] = np.cross(T[:3, 2], T[:3, 0])
    T[:3, 3] = (x, 0.0, z)
    return T


def test_hands_meeting_the_support_are_lifted_clear_and_lowered_onto_it(planner) -> None:
    from gxprob.planning.collision import collision_free

    target = planner.target
    plane = target.model.plane_z
    tip = 0.5 * planner.gripper.pad_depth  # the fingertips lie half a pad ahead of the origin
    poses = np.stack(
        [
            _top_grasp(0.3, plane + tip - 0.005),  # 5 mm into the table: lifted
            _top_grasp(0.3, plane + tip - 0.03),  # 3 cm into it: beyond max_lift, as it was
            _top_grasp(0.3, plane + tip + 0.02),  # 2 cm above it: as it was
            _top_grasp(0.3, plane + tip + 0.005, tilt=0.3),  # its finger corner dips in
        ]
    )
    up = target.lifted(poses, max_lift=0.02)
    # the brute-force plane test of the collision module: the lifted hands clear it, by 1 mm
    # more than its 3 mm; the one too deep and the one above it did not move
    empty = np.zeros((0, 3))
    assert collision_free(up[[0, 3]], empty, plane, planner.gripper).all()
    assert not collision_free(up[[0, 3]], empty, plane + 0.0015, planner.gripper).any()
    np.testing.assert_array_equal(up[[1, 2]], poses[[1, 2]])
    np.testing.assert_allclose(up[:, :3, :3], poses[:, :3, :3])
    np.testing.assert_allclose(up[0, :3, 3] - poses[0, :3, 3], [0.0, 0.0, 0.005 + 0.004])
    assert target.plane_margin(up[[0, 3]]) == pytest.approx([0.0, 0.0], abs=1e-12)
    # down to the support keeps the fraction: on this upright cylinder a hand from above stays
    np.testing.assert_allclose(target.down_to_support(poses[[2]], 0.1), poses[[2]], atol=1e-4)
    # on the cylinder lying along y, the hand 2 cm above goes down its approach until it
    # stands clear; max_advance bounds the move, a side approach does not move
    turn = np.eye(4)
    turn[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]  # +z onto +y
    view = cylinder_view().transformed(turn)
    lying = Planner(
        view, ObjectFrame.from_cloud(view), PrototypeDictionary.builtin(), gripper=DEFAULT_GRIPPER
    ).target
    high = _top_grasp(0.0, lying.model.plane_z + tip + 0.02)[None]
    down = lying.down_to_support(high, max_advance=0.1)
    assert lying.plane_margin(down)[0] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(down[0, :2, 3], high[0, :2, 3], atol=1e-4)
    short = lying.down_to_support(high, max_advance=0.01)
    assert short[0, 2, 3] == pytest.approx(high[0, 2, 3] - 0.01)
    side = np.eye(4)
    side[:3, :3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]  # approach +x
    side[:3, 3] = (0.2, 0.0, 0.1)
    np.testing.assert_array_equal(lying.down_to_support(side[None], 0.1)[0], side)


def test_an_object_is_low_when_it_stands_lower_than_the_pads_are_deep(planner) -> None:
    # the 16 cm upright cylinder is not low; a 1.2 cm rod lying along y (its top 1.2 cm above
    # the support, the pads 2 cm deep) is
    assert not planner.target.low
    turn = np.eye(4)
    turn[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]  # +z onto +y
    turn[2, 3] = 0.006  # the rod's axis 6 mm above the plane
    view = cylinder_view(radius=0.006, height=0.2, spacing=0.002).transformed(turn)
    rod = Planner(
        view, ObjectFrame.from_cloud(view), PrototypeDictionary.builtin(), gripper=DEFAULT_GRIPPER
    ).target
    assert rod.low
