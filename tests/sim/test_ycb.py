"""Acceptance on real objects: centred side grasps on three YCB objects (needs ../shared)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob.sim.config import GraspNoise
from gxprob.sim.scene import Scene

from .conftest import grasp_pose, side_grasp

pytestmark = pytest.mark.shared

NOISE = GraspNoise(position=0.003, rotation=math.radians(5.0))


@pytest.mark.parametrize("name", ["YcbMustardBottle", "YcbTomatoSoupCan", "YcbCrackerBox"])
def test_centred_side_grasp_on_ycb_objects_succeeds_in_95_percent_of_40_noisy_trials(ycb_dir, name):
    with Scene(seed=0) as scene:
        body = scene.add_urdf(ycb_dir / name / "model.urdf")
        assert scene.objects[name].mass > 0.3  # the URDF's own mass (0.35 - 0.60 kg)
        assert scene.objects[name].mass == scene.client.call("getDynamicsInfo", body, -1)[0]
        pose = side_grasp(scene, body)
        results = [scene.trial(pose, seed=k, noise=NOISE) for k in range(40)]
    rate = np.mean([r.success for r in results])
    assert rate >= 0.95, [r.stage for r in results if not r.success]  # acceptance: >= 95 % of 40
    assert all(r.object_name == name for r in results)
    assert np.median([r.lift_height for r in results if r.success]) > 0.10  # lifted, not dragged


def test_a_ycb_scan_loaded_as_a_mesh_is_decomposed_and_graspable(ycb_dir, tmp_path):
    """The raw visual scan (15k triangles) through add_mesh: VHACD hulls, default mass, a grasp."""
    mesh = ycb_dir / "YcbTomatoSoupCan" / "textured_simple_reoriented.obj"
    with Scene(seed=0, cache=tmp_path) as scene:
        body = scene.add_mesh(mesh, name="can")
        lo, hi = scene.aabb(body)
        # the README's extents 0.065 x 0.066 x 0.102 m, plus the hulls' collision margin
        np.testing.assert_allclose(hi - lo, (0.065, 0.066, 0.102), atol=0.012)
        assert len(list((tmp_path / "vhacd").glob("*.obj"))) == 1
        results = [scene.trial(side_grasp(scene, body), seed=k, noise=NOISE) for k in range(5)]
    assert (
        sum(r.success for r in results) >= 4
    )  # 5 seeded trials; the 40-trial rate is tested above


def test_ycb_folders_without_a_visual_mesh_load_with_their_collision_mesh(ycb_dir):
    from gxprob import sim
    from gxprob.sim.ycb import ycb_object

    missing = [
        p.parent.name
        for p in sorted(ycb_dir.glob("*/model.urdf"))
        if not any(p.parent.glob("textured*.obj"))
    ]
    assert "YcbChipsCan" in missing  # the README's list: six folders have no visual mesh
    with sim.Scene(seed=0) as scene:
        for name in missing:
            body = ycb_object(ycb_dir, name).add_to(scene)
            lo, hi = scene.aabb(body)
            assert np.all(hi - lo > 0.01), name  # a real, solid body


def test_store_judges_an_object_by_its_contacts_with_the_board_not_its_inflated_aabb(ycb_dir):
    """The gelatin box's convex decomposition has an AABB about 2 cm larger than the box below
    its base: lowered and judged by that AABB, every store trial failed. Grasped from above
    (the box's extent from a merged four-view capture, not the AABB), it is set down on the board
    and rests there."""
    from gxprob.sim.ycb import ycb_object

    with Scene(seed=0, shelf=True) as scene:
        body = ycb_object(ycb_dir, "YcbGelatinBox").add_to(scene)
        scene.reset()
        lo, _ = scene.aabb(body)
        assert lo[2] < scene.support_height - 0.01  # the inflated AABB this test is about
        c = scene.pose(body)[:3, 3]
        eyes = c + np.array(
            [[0.5 * math.cos(a), 0.5 * math.sin(a), 0.4] for a in (0, 1.57, 3.14, 4.71)]
        )
        pts = scene.camera.capture_views(eyes, c, body, normals=False).points
        mid, ext = (pts.min(0) + pts.max(0)) / 2.0, pts.max(0) - pts.min(0)
        closing = np.array([1.0, 0.0, 0.0]) if ext[0] <= ext[1] else np.array([0.0, 1.0, 0.0])
        centre = np.array([mid[0], mid[1], pts[:, 2].max() - 0.02])
        pose = grasp_pose(centre, closing, np.array([0.0, 0.0, -1.0]))
        results = [scene.trial(pose, task="store", seed=k) for k in range(3)]
    assert all(r.success for r in results), [r.stage for r in results]
