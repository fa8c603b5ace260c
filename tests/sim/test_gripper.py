"""The shipped hand: its URDF matches the GripperSpec, and its fingers obey the grasp-frame convention."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gxprob.geometry import se3
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec
from gxprob.sim.gripper import default_urdf_path, gripper_urdf
from gxprob.sim.scene import Scene


def _boxes(root: ET.Element) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """link name -> (collision box size (3,), its origin (3,))."""
    out = {}
    for link in root.iter("link"):
        col = link.find("collision")
        size = np.array(col.find("geometry/box").get("size").split(), dtype=float)
        origin = np.array(col.find("origin").get("xyz").split(), dtype=float)
        out[link.get("name")] = (size, origin)
    return out


def test_shipped_urdf_is_the_one_generated_from_the_default_spec():
    assert default_urdf_path().read_text() == gripper_urdf(DEFAULT_GRIPPER)


def test_shipped_urdf_dimensions_match_the_spec():
    spec = DEFAULT_GRIPPER
    root = ET.parse(default_urdf_path()).getroot()
    boxes = _boxes(root)
    np.testing.assert_allclose(
        boxes["palm"][0], (spec.palm_width, spec.palm_height, spec.palm_depth)
    )
    for side in ("finger_left", "finger_right"):
        np.testing.assert_allclose(
            boxes[side][0], (spec.finger_thickness, spec.finger_width, spec.finger_length)
        )
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, sign in (("finger_left_joint", -1.0), ("finger_right_joint", 1.0)):
        limit = joints[name].find("limit")
        assert joints[name].get("type") == "prismatic"
        assert float(limit.get("upper")) * 2 == pytest.approx(
            spec.stroke
        )  # both fingers open stroke / 2
        assert float(limit.get("effort")) == pytest.approx(spec.max_force)
        np.testing.assert_allclose(
            np.array(joints[name].find("axis").get("xyz").split(), dtype=float), [sign, 0, 0]
        )
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert sum(masses) == pytest.approx(spec.mass)
    # pads end pad_depth / 2 ahead of the grasp origin; the palm sits finger_length behind the tips
    z_joint = float(joints["finger_left_joint"].find("origin").get("xyz").split()[2])
    assert z_joint + spec.finger_length / 2 == pytest.approx(spec.pad_depth / 2)
    assert boxes["palm"][1][2] + spec.palm_depth / 2 == pytest.approx(
        spec.pad_depth / 2 - spec.finger_length
    )


def test_fingers_open_symmetrically_about_the_grasp_origin_along_x():
    with Scene(seed=0) as scene:
        grip = scene.gripper
        pose = se3.matrix_from_rotation_translation(
            se3.rotation_about_axis([0, 0, 1], np.array(0.7)), [0.1, 0.2, 0.5]
        )
        grip.teleport(pose, 0.05)
        np.testing.assert_allclose(grip.pose(), pose, atol=1e-9)
        assert grip.opening() == pytest.approx(0.05)
        c = scene.client
        inner = []
        for j, sign in zip(grip.fingers, (-1.0, 1.0), strict=True):
            lo, hi = np.asarray(c.call("getAABB", grip.body, j))
            centre = (lo + hi) / 2 - pose[:3, 3]
            # the finger centre lies on the closing axis, half a finger thickness beyond the pad face
            expected = sign * (0.025 + DEFAULT_GRIPPER.finger_thickness / 2) * pose[:3, 0]
            np.testing.assert_allclose(centre[:2], expected[:2], atol=2e-3)  # AABB margin
            inner.append(centre)
        assert np.linalg.norm(inner[0] - inner[1]) == pytest.approx(
            0.05 + DEFAULT_GRIPPER.finger_thickness, abs=1e-6
        )


def test_a_custom_spec_gets_its_own_generated_urdf(tmp_path):
    spec = GripperSpec(stroke=0.12, palm_height=0.05, name="wide")
    with Scene(seed=0, gripper=spec, cache=tmp_path) as scene:
        scene.gripper.teleport(scene.park_pose, 0.12)
        assert scene.gripper.opening() == pytest.approx(0.12)
        assert list((tmp_path / "grippers").glob("*.urdf"))


def test_closing_force_is_limited_by_the_spec():
    """Squeezing a fixed block, the finger motors push with the force limit and no more."""
    with Scene(seed=0) as scene:
        body = scene.add_box((0.04, 0.04, 0.04), position=(0.0, 0.0, 1.0), mass=1.0)
        c = scene.client
        c.call("changeDynamics", body, -1, mass=0.0)  # pin the block in place
        grip = scene.gripper
        pose = se3.matrix_from_rotation_translation(np.eye(3), [0.0, 0.0, 1.0])
        grip.teleport(pose, 0.07)
        grip.close(force=25.0)
        for _ in range(120):
            c.call("stepSimulation")
        motor = [abs(c.call("getJointState", grip.body, j)[3]) for j in grip.fingers]
        squeeze = [
            sum(pt[9] for pt in c.call("getContactPoints", grip.body, body, j))
            for j in grip.fingers
        ]
        assert max(motor) == pytest.approx(25.0, rel=1e-6)  # the motor saturates at the limit
        # each pad presses on the block with about the limit: the finger coupling shares a few percent
        np.testing.assert_allclose(squeeze, 25.0, rtol=0.1)
        assert grip.opening() == pytest.approx(0.04, abs=2e-3)


def test_teleport_puts_the_hand_at_each_pose_with_its_quaternions_reused_or_evicted():
    """Twelve rotations, each twice: more than the few the hand keeps converted, so some come from
    its cache and some are converted again; every pose is reached."""
    rng = np.random.default_rng(3)
    axes, angles = rng.standard_normal((12, 3)), rng.uniform(-np.pi, np.pi, 12)
    rotations = se3.rotation_about_axis(axes, angles)
    with Scene(seed=0) as scene:
        hand = scene.gripper
        for R in [*rotations, *rotations[::-1]]:
            pose = se3.matrix_from_rotation_translation(
                R, np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.5, 0.5, 3)
            )
            hand.teleport(pose, 0.05)
            np.testing.assert_allclose(hand.pose(), pose, atol=1e-6)  # float round trips
        assert len(hand._quats) <= 8


def _boxes_of_urdf(text: str) -> np.ndarray:
    """The palm, right and left finger boxes ``[lo, hi]`` of a generated URDF, fingers closed."""
    robot = ET.fromstring(text)
    joint_z = {
        j.find("child").get("link"): float(j.find("origin").get("xyz").split()[2])
        for j in robot.iter("joint")
    }
    out = []
    for name in ("palm", "finger_right", "finger_left"):
        link = next(k for k in robot.iter("link") if k.get("name") == name)
        box = link.find("collision")
        c = np.array([float(v) for v in box.find("origin").get("xyz").split()])
        c[2] += joint_z.get(name, 0.0)
        half = 0.5 * np.array([float(v) for v in box.find("geometry/box").get("size").split()])
        out.append([c - half, c + half])
    return np.array(out)


@pytest.mark.parametrize(
    "spec",
    [DEFAULT_GRIPPER, GripperSpec(stroke=0.08, max_force=70.0, name="franka-hand")],
    ids=["default", "franka"],
)
def test_urdf_links_are_the_hand_model(spec):
    from gxprob.hand import hand_boxes

    np.testing.assert_allclose(_boxes_of_urdf(gripper_urdf(spec)), hand_boxes(spec, 0.0), atol=1e-9)
    assert f'upper="{spec.stroke / 2.0:.6g}"' in gripper_urdf(spec)


def test_a_narrow_hands_bare_pose_opens_to_its_own_stroke():
    """A bare pose in a scene with an 8 cm hand opens to 0.08 m, not the default 0.11 m."""
    from gxprob import sim

    franka = GripperSpec(stroke=0.08, max_force=70.0, name="franka-hand")
    with sim.Scene(seed=0, gripper=franka) as scene:
        body = sim.ObjectSpec.box((0.05, 0.05, 0.1)).add_to(scene)
        pose = np.eye(4)
        pose[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # approach along +x
        pose[:3, 3] = scene.pose(body)[:3, 3]
        result = scene.trial(pose, target=body)
        assert result.width == pytest.approx(0.08)
        job = sim.TrialJob(
            sim.ObjectSpec.box((0.05, 0.05, 0.1)), pose, scene=sim.SceneSpec(gripper=franka)
        )
        assert job.grasp.width == pytest.approx(0.08)
        assert sim.TrialJob(job.object, pose).grasp.width == pytest.approx(DEFAULT_GRIPPER.stroke)
