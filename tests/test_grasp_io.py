"""Planned grasps out: ACRONYM's HDF5 layout and geometry_msgs/PoseArray bags, read back with h5py
and rosbags' own reader (issue 19)."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.errors import FileFormatError, ShapeError, ValidationError
from gxprob.geometry import se3
from gxprob.grasp import GraspSet
from gxprob.hand import DEFAULT_GRIPPER, GripperSpec, hand_boxes

h5py = pytest.importorskip("h5py")
pytest.importorskip("rosbags")


def _grasps(k=7, seed=0, **info):
    rng = np.random.default_rng(seed)
    R = se3.exp_so3(rng.normal(size=(k, 3)))
    poses = np.tile(np.eye(4), (k, 1, 1))
    poses[:, :3, :3], poses[:, :3, 3] = R, rng.normal(size=(k, 3)) * 0.1
    f1, f2 = rng.random(k), rng.random(k)
    order = np.argsort(-(f1 * f2))
    return GraspSet(poses[order], (f1 * f2)[order], f1[order], f2[order], rng.random(k),
                    rng.integers(0, 3, k), info={"object": "mug", "task": "pour", **info})  # fmt: skip


def test_acronym_layout_puts_the_transform_at_the_hand_base(tmp_path):
    g = _grasps()
    hand = GripperSpec(finger_length=0.05, palm_depth=0.04, pad_depth=0.02, stroke=0.08)
    path = g.to_acronym(tmp_path / "mug.h5", hand, object_file="meshes/mug.obj")
    with h5py.File(path, "r") as f:
        T = f["grasps/transforms"][()]
        assert T.shape == (7, 4, 4)
        np.testing.assert_allclose(f["grasps/qualities/gxprob/scores"][()], g.scores)
        np.testing.assert_array_equal(f["grasps/qualities/gxprob/prototypes"][()], g.prototypes)
        assert "flex" not in f["grasps/qualities"]  # no trial: no invented success label
        assert f["gripper/type"][()].decode() == "gxprob_parallel_jaw"
        np.testing.assert_allclose(f["gripper/configuration"][()], [0.04, 0.04])  # open: stroke
        assert f["object/file"][()].decode() == "meshes/mug.obj" and f["object/scale"][()] == 1.0
        assert f.attrs["task"] == "pour"
    np.testing.assert_allclose(T[:, :3, :3], g.poses[:, :3, :3], atol=1e-12)  # same axes
    # the origin is the palm's back face: 0.04 + 0.05 - 0.01 = 0.08 m behind the pad centre
    np.testing.assert_allclose(T[:, :3, 3], g.positions - 0.08 * g.approaches, atol=1e-12)
    palm_back = hand_boxes(hand)[0, 0, 2]
    assert palm_back == pytest.approx(-0.08)
    # the fingertips lie finger_length + palm_depth ahead of the base, as ACRONYM's 0.112 m
    tip = se3.apply(T[0], np.array([[0.0, 0.0, 0.09]]))[0]
    np.testing.assert_allclose(tip, g.positions[0] + 0.01 * g.approaches[0], atol=1e-12)


def test_acronym_success_label_comes_from_trials_only(tmp_path):
    g = _grasps(success=[True, False, True, True, False, False, True])
    with h5py.File(g.to_acronym(tmp_path / "a.h5"), "r") as f:
        label = f["grasps/qualities/flex/object_in_gripper"]
        np.testing.assert_array_equal(label[()], [1, 0, 1, 1, 0, 0, 1])
        assert "not FleX" in label.attrs["source"]
        np.testing.assert_allclose(  # the reference hand by default
            f["grasps/transforms"][()][:, :3, 3],
            g.positions
            + (
                0.5 * DEFAULT_GRIPPER.pad_depth
                - DEFAULT_GRIPPER.finger_length
                - DEFAULT_GRIPPER.palm_depth
            )
            * g.approaches,
        )
    with pytest.raises(ShapeError, match="one per grasp"):
        _grasps().to_acronym(tmp_path / "b.h5", success=[True])
    with pytest.raises(FileFormatError, match="does not exist"):
        _grasps().to_acronym(tmp_path / "no" / "c.h5")


def _read_pose_arrays(path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        out = []
        for con, t, raw in reader.messages():
            msg = reader.deserialize(raw, con.msgtype)
            out.append((con.topic, con.msgtype, t, msg))
    return out


@pytest.mark.parametrize("version", [1, 2])
def test_pose_array_bags_read_back_as_the_grasp_frames(tmp_path, version):
    g = _grasps()
    path = tmp_path / ("grasps.bag" if version == 1 else "grasps")
    assert g.to_rosbag(path, "/planner/grasps", frame_id="base_link", version=version,
                       stamp=1.7e9 + 0.25) == path  # fmt: skip
    ((topic, msgtype, t, msg),) = _read_pose_arrays(path)
    assert topic == "/planner/grasps" and msgtype == "geometry_msgs/msg/PoseArray"
    assert msg.header.frame_id == "base_link" and t == 1_700_000_000_250_000_000
    assert msg.header.stamp.sec == 1_700_000_000 and msg.header.stamp.nanosec == 250_000_000
    pos = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses])
    quat = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
                     for p in msg.poses])  # fmt: skip
    np.testing.assert_allclose(se3.matrix_from_pos_quat(pos, quat), g.poses, atol=1e-12)


def test_pose_array_bags_are_never_overwritten(tmp_path):
    g = _grasps()
    g.to_rosbag(tmp_path / "g")
    with pytest.raises(FileFormatError, match="never overwritten"):
        g.to_rosbag(tmp_path / "g")
    with pytest.raises(FileFormatError, match=r"\.bag file"):
        g.to_rosbag(tmp_path / "g1", version=1)
    with pytest.raises(ValidationError, match="version"):
        g.to_rosbag(tmp_path / "g3", version=3)
    with pytest.raises(ValidationError, match="topic"):
        g.to_rosbag(tmp_path / "g4", "grasps")


def test_gxprob_plan_writes_acronym_and_pose_array_files(tmp_path, capsys):
    import gxprob as gx
    from gxprob.cli import main

    kb = str(tmp_path / "kb.sqlite")
    assert main(["load-pack", "paper2014", "--kb", kb]) == 0
    h5, bag = tmp_path / "plans.h5", tmp_path / "plans.bag"
    argv = ["plan", "salt cuboid", "--task", "pour", "-k", "3", "--proposals", "256", "--kb", kb]
    assert main([*argv, "--acronym", str(h5), "--rosbag", str(bag)]) == 0
    assert "wrote 3 grasps to" in capsys.readouterr().out
    with gx.KnowledgeBase.open(kb) as base:
        want = base.plan("salt cuboid", "pour", k=3, seed=0, proposals=256)
        offset = (0.5 * base.gripper.pad_depth - base.gripper.finger_length
                  - base.gripper.palm_depth)  # fmt: skip
    with h5py.File(h5, "r") as f:
        T = f["grasps/transforms"][()]
    np.testing.assert_allclose(T[:, :3, 3], want.positions + offset * want.approaches, atol=1e-12)
    ((_, _, _, msg),) = _read_pose_arrays(bag)
    assert msg.header.frame_id == "world" and len(msg.poses) == 3
    got = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses])
    np.testing.assert_allclose(got, want.positions, atol=1e-12)
    assert main([*argv, "--rosbag", str(bag)]) == 2  # never overwritten
    assert "never overwritten" in capsys.readouterr().out
