"""gx.show: one test a kind of input (the figure's traces: counts, colours, hover text, the hand's
vertices against hand_boxes at the grasp pose), the offline HTML, the PNG and the open3d backend."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import DependencyError, ValidationError
from gxprob.geometry import se3
from gxprob.grasp import Grasp, GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec, hand_boxes
from gxprob.sim.result import TrialResult, nested


def _pose(centre, yaw: float) -> np.ndarray:
    # approach horizontal (towards -y turned by yaw), closing along x turned by yaw
    c, s = math.cos(yaw), math.sin(yaw)
    x, z = np.array([c, s, 0.0]), np.array([s, -c, 0.0])
    return se3.matrix_from_rotation_translation(np.stack([x, np.cross(z, x), z], axis=-1), centre)


def _grasps(k: int = 4) -> GraspSet:
    poses = np.stack([_pose([0.0, 0.0, 0.03 + 0.02 * i], 0.3 * i) for i in range(k)])
    scores = np.linspace(0.9, 0.2, k)
    return GraspSet(
        poses, scores, np.ones(k), scores, np.linspace(0.2, 0.8, k), np.arange(7, 7 + k),
        width=0.08,
    )  # fmt: skip


def _corners(pose: np.ndarray, width: float, gripper: GripperSpec) -> np.ndarray:
    """(24, 3) world corners of hand_boxes at the pose, the expected vertex order (box, corner
    with x, y, z from bits 0, 1, 2)."""
    boxes = hand_boxes(gripper, width)
    out = []
    for lo, hi in boxes:
        for c in range(8):
            bits = np.array([(c >> 0) & 1, (c >> 1) & 1, (c >> 2) & 1])
            local = np.where(bits, hi, lo)
            out.append(pose[:3, :3] @ local + pose[:3, 3])
    return np.array(out)


@pytest.fixture
def cloud() -> gx.PointCloud:
    rng = np.random.default_rng(0)
    return gx.PointCloud(rng.uniform([-0.03, -0.03, 0.0], [0.03, 0.03, 0.12], (500, 3)))


def test_a_cloud_is_coloured_by_height_with_a_colour_bar(cloud):
    fig = gx.show(cloud).figure
    assert len(fig.data) == 1
    (trace,) = fig.data
    assert trace.type == "scatter3d" and len(trace.x) == 500
    np.testing.assert_allclose(trace.marker.color, cloud.points[:, 2])
    assert trace.marker.showscale and trace.marker.colorbar.title.text == "height z (m)"
    scene = fig.layout.scene  # one scale on the three axes, every point inside
    spans = [np.diff(getattr(scene, f"{a}axis").range)[0] for a in "xyz"]
    assert scene.aspectmode == "cube" and np.allclose(spans, spans[0])
    for k, a in enumerate("xyz"):
        lo, hi = getattr(scene, f"{a}axis").range
        assert lo <= cloud.points[:, k].min() and cloud.points[:, k].max() <= hi


def test_a_big_cloud_is_drawn_as_a_seeded_subset():
    pts = np.random.default_rng(1).normal(size=(5000, 3))
    a = gx.show(gx.PointCloud(pts), max_points=1000, seed=3).figure.data[0]
    b = gx.show(gx.PointCloud(pts), max_points=1000, seed=3).figure.data[0]
    assert len(a.x) == 1000 and np.array_equal(a.x, b.x)
    assert "5000 points" in a.name


def test_a_grasp_set_draws_the_hand_model_at_each_pose_coloured_by_score(cloud):
    grasps = _grasps(4)
    fig = gx.show(cloud, grasps).figure
    kinds = [t.type for t in fig.data]
    assert kinds == ["scatter3d", "mesh3d", "scatter3d"]
    points, mesh, centres = fig.data
    assert points.marker.color == "#9a9a9a", "beside grasps the cloud is grey: one colour bar"
    vertices = np.stack([mesh.x, mesh.y, mesh.z], axis=1)
    assert vertices.shape == (4 * 24, 3) and len(mesh.i) == 4 * 36
    for n, pose in enumerate(grasps.poses):
        expected = _corners(pose, 0.08, DEFAULT_GRIPPER)
        np.testing.assert_allclose(vertices[24 * n : 24 * (n + 1)], expected, atol=1e-12)
    np.testing.assert_allclose(mesh.intensity, np.repeat(grasps.scores, 24))
    assert mesh.showscale and mesh.colorbar.title.text == "score f1·f2"
    assert (mesh.cmin, mesh.cmax) == pytest.approx((0.2, 0.9))
    assert "prototype 8" in centres.hovertext[1] and "fraction 0.40" in centres.hovertext[1]
    assert "prototype 10" in mesh.hovertext[3 * 24] and "fraction 0.80" in mesh.hovertext[3 * 24]


def test_a_grasp_set_draws_its_best_grasps_with_the_given_hand():
    narrow = GripperSpec(stroke=0.05, palm_width=0.1)
    g = GraspSet(_grasps(5).poses, np.linspace(1, 0.1, 5), np.ones(5), np.ones(5),
                 np.full(5, 0.5), np.zeros(5, int))  # fmt: skip
    mesh = gx.show(g, gripper=narrow, max_grasps=2).figure.data[0]
    vertices = np.stack([mesh.x, mesh.y, mesh.z], axis=1)
    assert len(vertices) == 2 * 24 and "best 2 of 5" in mesh.name
    # no width in the set: the hand opens to its stroke
    np.testing.assert_allclose(vertices[:24], _corners(g.poses[0], 0.05, narrow), atol=1e-12)


def test_one_grasp_is_drawn_at_its_pose():
    pose = _pose([0.1, 0.0, 0.05], 0.7)
    mesh = gx.show(Grasp(pose, width=0.06)).figure.data[0]
    vertices = np.stack([mesh.x, mesh.y, mesh.z], axis=1)
    np.testing.assert_allclose(vertices, _corners(pose, 0.06, DEFAULT_GRIPPER), atol=1e-12)


def _trial(success: bool, stage: str, executed: np.ndarray | None) -> TrialResult:
    grasp = _pose([0.0, 0.0, 0.06], 0.0)
    return TrialResult(success, stage, "pour", "box", 0, nested(grasp), 0.07,
                       None if executed is None else nested(executed), lift_height=0.1)  # fmt: skip


def test_a_trial_draws_the_executed_pose_in_the_colour_of_its_outcome():
    moved = _pose([0.003, 0.0, 0.06], 0.05)
    ok = gx.show(_trial(True, "done", moved)).figure.data
    assert [t.type for t in ok] == ["mesh3d", "mesh3d"]  # executed, and the requested ghost
    assert ok[0].color == "#2ca02c" and "success" in ok[0].name
    vertices = np.stack([ok[0].x, ok[0].y, ok[0].z], axis=1)
    np.testing.assert_allclose(vertices, _corners(moved, 0.07, DEFAULT_GRIPPER), atol=1e-12)
    assert ok[1].name == "requested pose" and ok[1].opacity < 0.5
    failed = gx.show(_trial(False, "lift", None)).figure.data
    assert len(failed) == 1 and failed[0].color == "#d62728"
    assert "failed at lift" in failed[0].name and "lifted 0.100 m" in failed[0].hovertext[0]


def test_a_decomposition_has_a_colour_and_a_legend_entry_a_region():
    from gxprob.decomposition.campaign.objects import camera_azimuths
    from gxprob.geometry.synthetic import Primitive, primitive_view

    box = Primitive("box", (0.05, 0.07, 0.12))
    with gx.KnowledgeBase.open(":memory:") as kb:
        for azimuth in camera_azimuths():  # notebook 04's box, seen by the training rig
            view = primitive_view(box, elevation=math.radians(20), azimuth=azimuth, seed=1)
            kb.observe(view, "box")
        d = kb.decompose("box")
    assert len(d.regions) >= 2, d
    fig = gx.show(d).figure
    regions = [t for t in fig.data if t.type == "scatter3d" and t.mode == "markers"][1:]
    assert len(regions) == len(d.regions)
    assert len({t.marker.color for t in regions}) == len(regions), "one colour a region"
    for t, r in zip(regions, d.regions, strict=True):
        assert t.showlegend and f"p(g|c) = {r.probability:.2f}" in t.name
    outlines = [t for t in fig.data if t.type == "scatter3d" and t.mode == "lines"]
    for t in outlines:  # the ellipses take their region's colour and legend entry
        assert t.line.color in {r.marker.color for r in regions} and not t.showlegend
    assert fig.data[-1].type == "mesh3d" and fig.data[-1].name == "grasp of region 1"


def test_an_object_of_the_knowledge_base_shows_its_view_axis_range_and_task_constraint():
    with gx.KnowledgeBase.open(":memory:") as kb:
        kb.load_pack("paper2014", scenario="fig5")
        name = "cleaning spray cylinder"
        fig = gx.show(kb, name, task="pour").figure
        record, tc = kb.object(name), kb.task_constraint("pour")
        view, axis, ends, mode = fig.data
        assert (
            len(view.x) == len(kb.view(name)) and view.marker.colorbar.title.text == "t(y) for pour"
        )
        y = np.linspace(0, 1, 101)
        np.testing.assert_allclose(axis.line.color, np.exp(tc.log_prob(y)))
        np.testing.assert_allclose(
            np.stack([axis.x, axis.y, axis.z], 1), record.frame.position_at(y)
        )
        lo, hi = record.admissible_fractions(kb.gripper)
        assert f"[{lo:.2f}, {hi:.2f}]" in ends.name
        np.testing.assert_allclose(
            np.stack([ends.x, ends.y, ends.z], 1), record.frame.position_at([lo, hi])
        )
        assert f"{kb.infer_fraction(name, 'pour'):.2f}" in mode.name
        plain = gx.show(record, kb=kb).figure.data  # no task: coloured by the fraction
        assert (
            plain[0].marker.colorbar.title.text == "fraction of the main axis" and len(plain) == 3
        )


def test_the_html_renders_offline(tmp_path, cloud):
    out = gx.show(cloud, _grasps(2), title="offline").save(tmp_path / "x.html")
    html = out.read_text()
    assert '<script src="http' not in html
    assert not re.search(r"<script[^>]*\bsrc=", html), "no script is loaded from elsewhere"
    assert "plotly.js v" in html and len(html) > 3_000_000, "plotly.js is inside the file"
    assert "Plotly.newPlot" in html and "offline" in html


def test_inline_display_carries_plotly_json_and_html(cloud):
    bundle = gx.show(cloud)._repr_mimebundle_()
    assert bundle["application/vnd.plotly.v1+json"]["data"][0]["type"] == "scatter3d"
    assert "Plotly.newPlot" in bundle["text/html"]


def test_a_png_is_drawn_from_the_same_geometry(tmp_path, cloud):
    from matplotlib.image import imread

    out = gx.show(cloud, _grasps(3)).save(tmp_path / "x.png")
    img = imread(out)
    assert img.shape[0] > 400 and img[..., :3].std() > 0.05, "not a blank picture"
    with pytest.raises(ValidationError, match=r"\.html, \.png"):
        gx.show(cloud).save(tmp_path / "x.jpg")


def test_grasps_convert_to_open3d_and_trimesh():
    grasps = _grasps(3)
    meshes = grasps.to_open3d()
    assert len(meshes) == 3
    for mesh, pose in zip(meshes, grasps.poses, strict=True):
        np.testing.assert_allclose(np.asarray(mesh.vertices), _corners(pose, 0.08, DEFAULT_GRIPPER))
        assert len(mesh.triangles) == 36
    best, worst = (np.asarray(m.vertex_colors)[0] for m in (meshes[0], meshes[-1]))
    assert not np.allclose(best, worst), "coloured by score"
    scene = grasps.to_trimesh()
    assert sorted(scene.geometry) == ["grasp_000", "grasp_001", "grasp_002"]
    g1 = scene.geometry["grasp_001"]
    np.testing.assert_allclose(g1.vertices, _corners(grasps.poses[1], 0.08, DEFAULT_GRIPPER))
    assert g1.metadata["prototype"] == 8 and g1.is_watertight


def test_the_open3d_backend_needs_a_display(monkeypatch, cloud):
    geometries = gx.show(cloud, _grasps(2)).to_open3d()
    assert [type(g).__name__ for g in geometries] == ["PointCloud", "TriangleMesh", "PointCloud"]
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(DependencyError, match="no display"):
        gx.show(cloud, backend="open3d")


def test_show_refuses_what_it_cannot_draw(cloud):
    with pytest.raises(ValidationError, match="needs something to draw"):
        gx.show()
    with pytest.raises(ValidationError, match="got dict"):
        gx.show({"points": 1})
    with pytest.raises(ValidationError, match="knowledge base first"):
        gx.show("salt cylinder")
    with pytest.raises(ValidationError, match="max_points"):
        gx.show(cloud, max_points=0)
    with pytest.raises(ValidationError, match="backend"):
        gx.show(cloud, backend="vtk")


@pytest.mark.slow
def test_the_html_draws_in_a_browser_without_network(tmp_path, cloud):
    # a real headless Chromium, every host name unresolvable: plotly.js runs from the file and
    # draws the scene (its SVG layers and the WebGL container exist only once it has run)
    import shutil
    import subprocess

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no Chromium (Debian: apt-get install chromium) to open the page with")
    page = gx.show(cloud, _grasps(2)).save(tmp_path / "x.html")
    out = subprocess.run(
        [browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--host-resolver-rules=MAP * ~NOTFOUND",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--dump-dom",
         page.as_uri()],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert 'class="main-svg"' in out.stdout and "gl-container" in out.stdout
