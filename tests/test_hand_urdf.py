"""Grippers from robot descriptions (issue 19 item 4): ``GripperSpec.from_urdf`` on the hands of
pybullet_data (the Franka Panda's hand inside its arm's URDF, the WSG 50's SDF), checked against
the meshes and against PyBullet's own loading of the same files; the spec's round trip through a
knowledge base; bad descriptions refused with typed errors; a plan and a PyBullet trial with each
hand."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from gxprob.errors import FileFormatError, ValidationError
from gxprob.geometry import se3
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec, hand_boxes

DATA = Path(pybullet_data.getDataPath())
PANDA = DATA / "franka_panda" / "panda.urdf"
WSG50 = DATA / "gripper" / "wsg50_one_motor_gripper_new_free_base.sdf"


@pytest.fixture(scope="module")
def panda() -> GripperSpec:
    return GripperSpec.from_urdf(PANDA, palm_link="panda_hand")


@pytest.fixture(scope="module")
def wsg50() -> GripperSpec:
    return GripperSpec.from_urdf(WSG50, max_force=80.0)


def _grasp_in_palm(spec: GripperSpec) -> np.ndarray:
    assert spec.grasp_in_palm is not None
    return se3.matrix_from_pos_quat(spec.grasp_in_palm[:3], spec.grasp_in_palm[3:])


def _boxes_in_palm(spec: GripperSpec, width: float) -> np.ndarray:
    """(3, 2, 3) the hand's boxes (palm, right, left finger) mapped into the palm link's frame (the
    grasp frame is an axis permutation of it for these hands, so the boxes stay boxes)."""
    G = _grasp_in_palm(spec)
    corners = se3.apply(G, hand_boxes(spec, width).reshape(-1, 3)).reshape(3, 2, 3)
    return np.stack([corners.min(axis=1), corners.max(axis=1)], axis=1)


def test_the_panda_hand_closes_along_its_y_and_approaches_along_its_z(panda):
    G = _grasp_in_palm(panda)
    np.testing.assert_allclose(G[:3, 0], [0, 1, 0], atol=1e-12)  # closing: panda_hand's y
    np.testing.assert_allclose(G[:3, 2], [0, 0, 1], atol=1e-12)  # approach: its z
    assert panda.palm_link == "panda_hand" and panda.name == "panda/panda_hand"
    # two fingers of 0.04 m travel each; the finger mesh reaches 0.13 mm past its joint's plane
    assert panda.stroke == pytest.approx(0.08 - 2 * 0.000133, abs=2e-6)
    assert (panda.max_force, panda.mass) == (20.0, pytest.approx(1.01))  # effort; hand + fingers
    # the finger mesh's extents: 26.5 mm thick (y), 21 mm wide (x), 53.7 mm long (z)
    dims = (panda.finger_thickness, panda.finger_width, panda.finger_length)
    np.testing.assert_allclose(dims, (0.02654, 0.02097, 0.05372), atol=2e-5)
    # the palm is the hand mesh's box, kept off-centre (its y from -0.104 to 0.1004 m)
    palm = _boxes_in_palm(panda, panda.stroke)[0]
    np.testing.assert_allclose(
        palm, [[-0.03164, -0.10399, -0.02592], [0.03162, 0.10043, 0.06596]], atol=2e-5
    )
    # the pads' middle lies 1 cm behind the tips (pad_depth 0.02): the finger's joint at 0.0584 m,
    # its mesh's tip 0.053849 m beyond
    tip = 0.0584 + 0.053849
    assert G[2, 3] == pytest.approx(tip - 0.01, abs=1e-6)
    at_tcp = GripperSpec.from_urdf(PANDA, palm_link="panda_hand", tcp_link="panda_grasptarget")
    assert at_tcp.grasp_in_palm[2] == pytest.approx(0.105)
    assert at_tcp.pad_depth == pytest.approx(2 * (tip - 0.105), abs=1e-6)


def test_the_palm_link_defaults_to_the_finger_joints_parent(panda):
    assert GripperSpec.from_urdf(PANDA) == panda


def _pybullet_boxes(path: Path, palm: str, opened: dict[str, float]) -> dict[str, np.ndarray]:
    """PyBullet's own reading: link -> (2, 3) AABB in the palm link's frame, with the body turned
    so that the palm link's axes are the world's (the joints in ``opened``, the rest at zero)."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        if path.suffix == ".sdf":
            body = p.loadSDF(str(path), physicsClientId=cid)[0]
        else:
            body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=cid)
        names = {
            p.getJointInfo(body, j, physicsClientId=cid)[12].decode(): j
            for j in range(p.getNumJoints(body, physicsClientId=cid))
        }
        joints = {
            p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j for j in names.values()
        }
        for name, q in opened.items():
            p.resetJointState(body, joints[name], q, physicsClientId=cid)
        pos, quat = p.getLinkState(body, names[palm], physicsClientId=cid)[4:6]
        base_pos, base_quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        # turn the base so that the palm link's frame becomes the world's axes at the origin
        T_palm = se3.matrix_from_pos_quat(pos, quat)
        T_new = se3.invert(T_palm) @ se3.matrix_from_pos_quat(base_pos, base_quat)
        new_pos, new_quat = se3.pos_quat_from_matrix(T_new)
        p.resetBasePositionAndOrientation(
            body, new_pos.tolist(), new_quat.tolist(), physicsClientId=cid
        )
        return {n: np.asarray(p.getAABB(body, j, physicsClientId=cid)) for n, j in names.items()}
    finally:
        p.disconnect(cid)


def test_the_panda_boxes_agree_with_pybullets_reading_of_the_arm(panda):
    aabb = _pybullet_boxes(
        PANDA, "panda_hand", {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    )
    ours = _boxes_in_palm(panda, panda.stroke)
    grow = np.array([[-1.0], [1.0]]) * 0.004  # PyBullet's meshes carry a 4 mm collision margin
    np.testing.assert_allclose(ours[0] + grow, aabb["panda_hand"], atol=1e-5)
    fingers = sorted([aabb["panda_leftfinger"], aabb["panda_rightfinger"]], key=lambda b: -b[0, 1])
    # the right finger lies on +y; both are centred on one line (the finger mesh is 15 um off)
    np.testing.assert_allclose(ours[1] + grow, fingers[0], atol=2e-5)
    np.testing.assert_allclose(ours[2] + grow, fingers[1], atol=2e-5)


def test_the_wsg50_sdf_agrees_with_pybullets_loadsdf(wsg50):
    # its joints open with q falling: -0.01 m is the widest (12.4 cm between the pads)
    assert wsg50.stroke == pytest.approx(0.124, abs=1e-6)
    assert wsg50.max_force == 80.0 and wsg50.mass == pytest.approx(2.3)
    assert GripperSpec.from_urdf(WSG50).max_force == 1.0  # the SDF's effort limit, unless given
    assert (wsg50.finger_length, wsg50.finger_thickness) == pytest.approx((0.15, 0.02), abs=1e-6)
    opened = {"gripper_left_hinge_joint": -0.01, "gripper_right_hinge_joint": -0.01}
    aabb = _pybullet_boxes(WSG50, "base_link", opened)
    ours = _boxes_in_palm(wsg50, wsg50.stroke)
    fingers = sorted([aabb["finger_left"], aabb["finger_right"]], key=lambda b: -b[0, 0])
    grow = np.array([[-1.0], [1.0]]) * 0.001  # PyBullet's boxes carry a 1 mm collision margin
    np.testing.assert_allclose(ours[1] + grow, fingers[0], atol=1e-5)  # the right finger: on +x
    np.testing.assert_allclose(ours[2] + grow, fingers[1], atol=1e-5)
    # the palm has no collision element: its visual mesh (0.146 x 0.05 x 0.0725 m) stands in
    np.testing.assert_allclose(ours[0], [[-0.073, -0.025, 0.0], [0.073, 0.025, 0.0725]], atol=1e-6)
    visual = GripperSpec.from_urdf(WSG50, geometry="visual", max_force=80.0)
    assert visual.finger_thickness > wsg50.finger_thickness  # the visual tip mesh, not the box
    with pytest.raises(ValidationError, match="no collision geometry"):
        GripperSpec.from_urdf(WSG50, geometry="collision")


def test_specs_round_trip_and_old_dicts_load(panda, wsg50, tmp_path):
    import gxprob as gx

    for spec in (panda, wsg50, DEFAULT_GRIPPER):
        again = GripperSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
        assert again == spec and hash(again) == hash(spec)
    old = {k: v for k, v in DEFAULT_GRIPPER.to_dict().items()}
    assert set(old) == {
        "stroke", "palm_height", "palm_width", "palm_depth", "finger_length", "finger_width",
        "finger_thickness", "pad_depth", "max_force", "mass", "name",
    }  # fmt: skip
    assert GripperSpec.from_dict(old) == DEFAULT_GRIPPER
    assert "palm_box" not in repr(DEFAULT_GRIPPER) and "palm_box" in repr(panda)
    path = tmp_path / "panda.db"
    with gx.KnowledgeBase.open(path, gripper=panda) as kb:
        assert kb.gripper == panda
    with gx.KnowledgeBase.open(path) as kb:
        assert kb.gripper == panda
        np.testing.assert_array_equal(hand_boxes(kb.gripper), hand_boxes(panda))


def test_the_palm_box_places_the_palm_and_sweeps_back(panda):
    lo, hi = np.reshape(panda.palm_box, (2, 3))
    boxes = hand_boxes(panda, np.array([0.03, 0.05]), sweep=0.05)
    np.testing.assert_array_equal(boxes[:, 0, 1], np.broadcast_to(hi, (2, 3)))
    np.testing.assert_array_equal(boxes[:, 0, 0], np.broadcast_to(lo - [0, 0, 0.05], (2, 3)))
    assert boxes[1, 1, 0, 0] == pytest.approx(0.025)  # the fingers: as for any hand
    with pytest.raises(ValidationError, match="extents"):
        GripperSpec(palm_box=(-0.1, -0.03, -0.1, 0.1, 0.03, -0.05))  # not the default's 0.2 x 0.07
    with pytest.raises(ValidationError, match="palm link"):
        DEFAULT_GRIPPER.palm_pose(np.eye(4))
    T = se3.matrix_from_rotation_translation(se3.rotation_about_axis([1, 0, 0], 0.3), [0.1, 0, 0.5])
    np.testing.assert_allclose(panda.palm_pose(T) @ _grasp_in_palm(panda), T, atol=1e-12)


def test_the_planners_collision_test_reads_the_palm_box(panda):
    """The Panda's palm reaches 7.5 mm past its fingers' root (the finger guides): a point there,
    between the open fingers, collides with the hand as read, not with a palm centred behind the
    fingers."""
    import dataclasses

    from gxprob.planning.collision import collision_free

    root = 0.5 * panda.pad_depth - panda.finger_length  # the fingers' root, z
    point = np.array([[0.0, 0.0, root + 0.004]])
    kw = dict(margin=0.0, finger_clearance=0.0, min_hits=1)
    assert not collision_free(np.eye(4)[None], point, None, panda, **kw)[0]
    centred = dataclasses.replace(panda, palm_box=None)
    assert collision_free(np.eye(4)[None], point, None, centred, **kw)[0]


def test_bad_descriptions_are_refused_saying_what_to_do(tmp_path):
    with pytest.raises(FileFormatError, match="no robot description"):
        GripperSpec.from_urdf(tmp_path / "absent.urdf")
    with pytest.raises(ValidationError, match=r"unknown options.*'palm_lnk'"):
        GripperSpec.from_urdf(PANDA, palm_lnk="panda_hand")
    with pytest.raises(ValidationError, match="0 prismatic joint"):  # a finger alone
        GripperSpec.from_urdf(DATA / "gripper" / "wsg50_one_motor_gripper_left_finger.urdf")
    with pytest.raises(ValidationError, match="prismatic"):  # fingers on revolute hinges
        GripperSpec.from_urdf(DATA / "gripper" / "wsg50_one_motor_gripper.sdf")
    with pytest.raises(ValidationError, match="'panda_palm' is not in"):
        GripperSpec.from_urdf(PANDA, palm_link="panda_palm")
    with pytest.raises(ValidationError, match="finger_joints"):
        GripperSpec.from_urdf(PANDA, finger_joints=("panda_joint1", "panda_finger_joint2"))
    for bad in ((0.0, 1.0, 0.0), "up", (1.0, 0.0)):  # along the closing axis; not a direction
        with pytest.raises(ValidationError, match="approach"):
            GripperSpec.from_urdf(PANDA, approach=bad)
    turned = GripperSpec.from_urdf(PANDA, approach=(1.0, 0.0, 0.0))  # asked: the hand's x
    np.testing.assert_allclose(_grasp_in_palm(turned)[:3, 2], [1, 0, 0], atol=1e-12)
    copy = tmp_path / "panda.urdf"
    shutil.copy(PANDA, copy)  # without its meshes
    with pytest.raises(
        FileFormatError, match=r"mesh 'package://meshes/collision/hand\.obj'.*package_dirs"
    ):
        GripperSpec.from_urdf(copy, palm_link="panda_hand")
    found = GripperSpec.from_urdf(
        copy, palm_link="panda_hand", package_dirs={"meshes": PANDA.parent / "meshes"}
    )
    assert found.stroke == GripperSpec.from_urdf(PANDA).stroke
    (tmp_path / "bad.urdf").write_text("<robot><link name='a'")
    with pytest.raises(FileFormatError, match="not well-formed"):
        GripperSpec.from_urdf(tmp_path / "bad.urdf")
    sdf = WSG50.read_text().replace(
        "<pose>0.062 0 0.145", "<pose relative_to='base_link'>0.062 0 0.145"
    )
    (tmp_path / "new.sdf").write_text(sdf)
    with pytest.raises(FileFormatError, match="relative_to"):
        GripperSpec.from_urdf(tmp_path / "new.sdf")


def test_the_simulated_hand_is_built_from_the_spec(panda):
    import dataclasses
    import xml.etree.ElementTree as ET

    from gxprob.sim.gripper import gripper_urdf
    from gxprob.sim.scene import Scene

    odd = dataclasses.replace(panda, name='arm "A" & <hand>--1')  # names come from files
    assert ET.fromstring(gripper_urdf(odd)).get("name") == odd.name

    with Scene(seed=0, gripper=panda) as scene:
        grip, c = scene.gripper, scene.client
        pose = se3.matrix_from_rotation_translation(np.eye(3), [0.0, 0.0, 0.6])
        grip.teleport(pose, 0.05)
        assert grip.opening() == pytest.approx(0.05)
        boxes = hand_boxes(panda, 0.05) + pose[:3, 3]
        for link, box in zip((-1, grip.fingers[1], grip.fingers[0]), boxes, strict=True):
            np.testing.assert_allclose(
                np.asarray(c.call("getAABB", grip.body, link)), box, atol=2e-3
            )


def _plan_and_trial(spec: GripperSpec, shape: dict, task: str) -> tuple[bool, str]:
    import gxprob as gx
    from gxprob import sim

    with gx.KnowledgeBase.open(":memory:", gripper=spec) as kb:
        kb.load_pack("paper2014")
        with sim.Scene(seed=1, shelf=(task == "store"), gripper=spec) as scene:
            yaw = [0, 0, math.sin(0.2), math.cos(0.2)] if shape["kind"] == "box" else None
            body = sim.ObjectSpec.from_shape(shape, orientation=yaw).add_to(scene)
            obj = kb.observe(scene.camera.capture(body), name="sim object")
            gs = kb.plan(obj, task, k=3, seed=0)
            assert gs[0].width <= spec.stroke + 1e-12
            result = scene.trial(gs[0], task=task)
    return bool(result.success), result.stage


@pytest.mark.slow
def test_a_plan_and_a_trial_with_the_panda_hand(panda):
    salt_cuboid = {"kind": "box", "size": [0.03357, 0.07343, 0.134]}
    assert _plan_and_trial(panda, salt_cuboid, "pour") == (True, "done")


@pytest.mark.slow
def test_a_plan_and_a_trial_with_the_wsg50(wsg50):
    salt_cylinder = {
        "kind": "cylinder",
        "radius": 0.03956,
        "height": 0.14346,
    }  # too wide for the Panda
    assert _plan_and_trial(wsg50, salt_cylinder, "shake") == (True, "done")
