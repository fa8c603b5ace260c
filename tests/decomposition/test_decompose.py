"""decompose(): regions with points, ellipses, cluster, p(g | c) and a grasp, with the shipped model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gxprob import decomposition as dec
from gxprob.decomposition.decompose import decompose, decompose_views, merge_views
from gxprob.decomposition.features import robustness_features
from gxprob.decomposition.model import DecompositionModel
from gxprob.decomposition.pose import ellipse_grasp_poses
from gxprob.decomposition.reach import collision_free, retreat_grasps
from gxprob.decomposition.robustness import shifted_areas
from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.hand import DEFAULT_GRIPPER

from .conftest import CYLINDER


@pytest.fixture(scope="module")
def model() -> DecompositionModel:
    return DecompositionModel.default()


def _grid_cylinder(radius: float = 0.03, height: float = 0.2, spacing: float = 0.002) -> np.ndarray:
    """Points on a cylinder's side, on a regular grid (m)."""
    n_t = int(2 * math.pi * radius / spacing)
    t = 2 * math.pi * np.arange(n_t) / n_t
    z = np.arange(0.0, height, spacing)
    T, Z = np.meshgrid(t, z)
    return np.column_stack([radius * np.cos(T).ravel(), radius * np.sin(T).ravel(), Z.ravel()])


def _ellipse_at(centre, u, v, half: float) -> dec.Ellipses:
    u, v = np.asarray(u, float), np.asarray(v, float)
    c = np.asarray(centre, float)
    contacts = np.stack([c + half * u, c - half * u])[None]
    return dec.Ellipses(
        pair=np.zeros(1, dtype=np.int64), contacts=contacts, centre=c[None],
        axes=np.stack([u, v, np.cross(u, v)])[None], a=np.array([half]), b=np.array([half]),
        half_span=np.array([half]), elevation=np.zeros(1), fit=np.ones(1),
        n_points=np.array([100]),
    )  # fmt: skip


def test_shifted_areas_of_a_cylinder_section_by_hand():
    """A horizontal section through a cylinder of radius r is a circle: area pi r^2 (the minimal
    enclosing ellipse centred on the axis). Moving along the axis (the grasp's y) keeps it; moving
    past the top (0.2 m) leaves no section (area 0)."""
    r = 0.03
    pts = _grid_cylinder(r, 0.2)
    el = _ellipse_at([0, 0, 0.13], [1, 0, 0], [0, 1, 0], r)
    area, shifted = shifted_areas(pts, el, step=0.04, steps=3, thickness=0.0015, reach=0.054)
    assert area[0] == pytest.approx(math.pi * r * r, rel=0.03)
    frame = ellipse_grasp_poses(el)[0]
    assert abs(frame[2, 1]) == pytest.approx(1.0)  # the grasp's y is vertical (eq. 20-21)
    down = 2 if frame[2, 1] < 0 else 3  # direction +y or -y, whichever points down
    up = 5 - down
    # up: 0.17 m still a circle, 0.21 and 0.25 m beyond the top; down: 0.09, 0.05, 0.01 circles
    assert shifted[0, up, 0] == pytest.approx(math.pi * r * r, rel=0.03)
    np.testing.assert_array_equal(shifted[0, up, 1:], 0.0)
    np.testing.assert_allclose(shifted[0, down], math.pi * r * r, rtol=0.03)
    # eq. (5) with t = 10 % of the area, eq. (1)-(4): up passes 1 step of 3, down all 3
    features, diff = robustness_features(
        pts, el, 0.1 * math.pi * r * r, step=0.04, steps=3, reach=0.054
    )
    assert features.shape == (1, 9) and diff.shape == (1, 6, 3)
    assert features[0, 3 + up] == pytest.approx(1 / 3)
    assert features[0, 3 + down] == pytest.approx(1.0)


def test_collision_free_rejects_the_support_and_the_object():
    pts = _grid_cylinder(0.03, 0.2)
    # side grasp at mid height, approach along -x towards the axis, closing along y
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = [0, 1, 0], [0, 0, -1], [-1, 0, 0]
    T[:3, 3] = [0.0, 0.0, 0.1]
    low = T.copy()
    low[2, 3] = 0.02  # the palm (7 cm high) would hit the support at z = 0
    narrow = T.copy()
    ok = collision_free(
        np.stack([T, low, narrow]), [0.08, 0.08, 0.03], pts, gripper=DEFAULT_GRIPPER
    )
    assert ok.tolist() == [True, False, False]  # 3 cm fingers close inside a 6 cm cylinder


def test_retreat_grasps_by_hand():
    # a top grasp (approach -z, closing x) centred 5 mm above the support: the fingertips, half a
    # pad (1 cm) ahead of the centre, are 5 mm below it; clearing by 2 mm takes a 7 mm retreat
    top = np.eye(4)
    top[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
    top[:3, 3] = [0.0, 0.0, 0.005]
    out = retreat_grasps(top[None], [0.05], 0.0, rotation_error=0.0, gripper=DEFAULT_GRIPPER)
    assert out[0, 2, 3] == pytest.approx(0.012)
    # under a rotation error e the lowest corner, a fingertip at (w/2 + 1.2 cm, 1 cm, 1 cm) from
    # the centre (r = 3.96 cm), may sink e r deeper: 5 degrees need 3.5 mm more, beyond half a pad
    r = math.sqrt((0.025 + 0.012) ** 2 + 0.01**2 + 0.01**2)
    e = math.radians(5.0)
    np.testing.assert_array_equal(
        retreat_grasps(top[None], [0.05], 0.0, gripper=DEFAULT_GRIPPER)[0], top
    )
    out = retreat_grasps(top[None], [0.05], 0.0, max_retreat=0.02, gripper=DEFAULT_GRIPPER)
    assert out[0, 2, 3] == pytest.approx(0.005 + 0.007 + e * r)
    # a side grasp (approach +x, closing y) of a box spanning x in [-0.04, 0.04], centred at
    # x = 0.008: the palm face, 4.4 cm behind the centre (finger 5.4 cm - half pad 1 cm), is at
    # x = -0.036, 4 mm inside the box: retreat 4 mm, plus the 3 mm margin collision_free keeps
    # and 0.1 mm to clear the face's points
    side = np.eye(4)
    side[:3, :3] = np.column_stack([[0, 1, 0], [0, 0, -1], [1, 0, 0]])
    side[:3, 3] = [0.008, 0.0, 0.1]
    g = np.mgrid[-0.04:0.0401:0.004, -0.02:0.0201:0.004, 0.06:0.1401:0.004].reshape(3, -1).T
    out = retreat_grasps(side[None], [0.06], 0.0, g, rotation_error=0.0, gripper=DEFAULT_GRIPPER)
    assert out[0, 0, 3] == pytest.approx(0.008 - 0.004 - 0.003 - 1e-4)
    assert collision_free(out, [0.06], g, support_height=0.0, gripper=DEFAULT_GRIPPER)[0]
    # more than half a pad (1 cm) is out of reach: unchanged, and still not free
    deep = side.copy()
    deep[0, 3] = 0.03  # the palm 2.6 cm inside
    out = retreat_grasps(deep[None], [0.06], 0.0, g, rotation_error=0.0, gripper=DEFAULT_GRIPPER)
    np.testing.assert_array_equal(out[0], deep)
    assert not collision_free(out, [0.06], g, support_height=0.0, gripper=DEFAULT_GRIPPER)[0]


def test_decompose_a_two_view_cylinder(cylinder_pair_view, model):
    d = decompose(cylinder_pair_view, model, gripper=DEFAULT_GRIPPER)
    assert d.reason == "" and len(d) >= 1
    probs = [r.probability for r in d]
    assert probs == sorted(probs, reverse=True)
    best = d.best
    assert best is not None and best.grasp is d.grasp
    assert 0.0 <= best.probability <= 1.0
    np.testing.assert_allclose(best.probability, model.robustness.grasp_probability()[best.cluster])
    assert len(best.points) > 0 and len(best.ellipses) >= 1
    # the grasp centres inside the cylinder, within its height, between contacts on its surface
    g = best.grasp
    radius = CYLINDER.radius
    assert np.linalg.norm(g.position[:2]) < radius and 0.0 < g.position[2] < CYLINDER.height
    c = best.ellipses.contacts[best.middle]
    np.testing.assert_allclose(np.linalg.norm(c[:, :2], axis=1), radius, atol=0.006)
    assert g.width <= 0.08 + 1e-9 and g.info["planner"] == "decomposition"
    assert d.features.shape == (len(d.candidates.ellipses), 9)
    assert np.all(d.cluster[~d.graspable] == -1)
    # a compact repr (issue 19): the counts, then a line a region (at most five)
    lines = repr(d).splitlines()
    assert lines[0].startswith(f"Decomposition({len(d)} regions of {len(d.cloud)} points")
    assert len(lines) == 1 + min(len(d), 5) + (len(d) > 5)
    assert f"p(g|c)={best.probability:.3f}" in lines[1] and "grasp at (" in lines[1]
    empty = decompose(cylinder_pair_view.select(np.arange(5)), model, gripper=DEFAULT_GRIPPER)
    assert "empty" in repr(empty) and "\n" not in repr(empty)


def test_decompose_views_equals_decompose_of_the_merged_cloud(model):
    views = [
        primitive_view(Primitive.cylinder(0.03, 0.16), distance=0.6, azimuth=az, seed=k)
        for k, az in enumerate((0.0, math.pi))
    ]
    merged = merge_views(views)
    assert merged.has_normals and len(merged) == sum(len(v) for v in views)
    a, b = (
        decompose_views(views, model, gripper=DEFAULT_GRIPPER),
        decompose(merged, model, gripper=DEFAULT_GRIPPER),
    )
    assert len(a) == len(b) >= 1
    np.testing.assert_array_equal(a.grasp.pose, b.grasp.pose)


def test_empty_decompositions_carry_their_reason(box_single_view, model):
    # one view of a box shows no two opposite faces: nothing graspable (depending on the learned
    # thresholds, no pair passes them, or the few that pass at noisy edges are unreachable)
    d = decompose(box_single_view, model, gripper=DEFAULT_GRIPPER)
    assert d.is_empty and d.best is None and d.grasp is None
    assert "no antipodal pair" in d.reason or "reachable" in d.reason, d.reason
    # one flat face, seen from its front: all normals are parallel, so no pair is antipodal
    g = np.linspace(-0.05, 0.05, 60)
    y, z = np.meshgrid(g, g + 0.06)
    face = np.column_stack([np.zeros(y.size), y.ravel(), z.ravel()])
    d = decompose(PointCloud(face, viewpoint=[0.6, 0.0, 0.1]), model, gripper=DEFAULT_GRIPPER)
    assert d.is_empty and "no antipodal pair" in d.reason
    sparse = PointCloud(np.random.default_rng(0).uniform(-1, 1, (15, 3)), viewpoint=[0, 0, 3])
    d = decompose(sparse, model, gripper=DEFAULT_GRIPPER)
    assert d.is_empty and "too sparse" in d.reason
    assert decompose(
        [PointCloud(np.zeros((0, 3)), viewpoint=[0, 0, 1])], model, gripper=DEFAULT_GRIPPER
    ).is_empty


def test_bad_input_is_a_typed_error(cylinder_pair_view, model):
    with pytest.raises(ValidationError, match="DecompositionModel"):
        decompose(cylinder_pair_view, model="default", gripper=DEFAULT_GRIPPER)
    with pytest.raises(ValidationError, match="no normals and no viewpoint"):
        decompose(PointCloud(cylinder_pair_view.points), model, gripper=DEFAULT_GRIPPER)
    with pytest.raises(ValidationError, match="list of PointCloud"):
        decompose_views([], model, gripper=DEFAULT_GRIPPER)
    with pytest.raises(ValidationError, match="support_height"):
        decompose(cylinder_pair_view, model, support_height=float("nan"), gripper=DEFAULT_GRIPPER)
    with pytest.raises(ValidationError, match="approach"):
        decompose(cylinder_pair_view, model, approach=-0.1, gripper=DEFAULT_GRIPPER)


def test_plots_like_fig_2_and_fig_8(cylinder_pair_view, model, tmp_path):
    from gxprob.decomposition.plot import plot_decomposition, plot_stages, save

    d = decompose(cylinder_pair_view, model, gripper=DEFAULT_GRIPPER)
    fig = plot_decomposition(d)
    assert len(fig.axes) == 1 and "regions" in fig.axes[0].get_title()
    # one outline per region ellipse, plus the grasp frame (3 axes) and the hand (3 lines)
    n_ellipses = sum(len(r.ellipses) for r in d)
    assert len(fig.axes[0].lines) == n_ellipses + 6
    stages = plot_stages(d)
    assert [ax.get_title() for ax in stages.axes] == [
        "input", "supervoxel normals", "contact pairs", "grasp ellipses", "regions",
    ]  # fmt: skip
    assert len(stages.axes[2].lines) == len(d.candidates.pairs)
    assert len(stages.axes[3].lines) == len(d.candidates.ellipses)
    for name, f in (("fig2.png", fig), ("fig8.png", stages)):
        out = save(f, tmp_path / name)
        assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"
    empty = plot_decomposition(
        decompose(PointCloud(np.zeros((0, 3)), viewpoint=[0, 0, 1]), model, gripper=DEFAULT_GRIPPER)
    )
    assert "no region" in empty.axes[0].get_title()
    with pytest.raises(ValidationError, match="Decomposition"):
        plot_decomposition(cylinder_pair_view)
