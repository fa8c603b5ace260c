"""Learn the built-in prototype dictionary (kb/prototypes) from grasps that succeed in simulation.

Objects: primitive boxes and cylinders of household sizes (deliberately not the paper2014 pack's),
and YCB objects from ../shared/datasets/ycb when present. For each object: one simulated Kinect view
(voxelised at 3 mm, normals towards the camera, as KnowledgeBase.observe stores views), candidate
side grasps (approach horizontal, at several heights and azimuths towards the camera side) and top
grasps, each tried in PyBullet with ``Scene.trial``; the part around every successful grasp is
taught to the dictionary. Usage: ``.venv/bin/python scripts/make_prototypes.py [--out kb/prototypes]``.
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

import numpy as np

from gxprob.errors import CloudError
from gxprob.models.prototypes import PrototypeDictionary, extract_part

logger = logging.getLogger("make_prototypes")

BOXES = [(0.045, 0.10, 0.17), (0.06, 0.075, 0.12), (0.04, 0.06, 0.22), (0.065, 0.065, 0.15)]
CYLINDERS = [(0.025, 0.16), (0.032, 0.22), (0.038, 0.12), (0.028, 0.10)]


def side_grasp(centre: np.ndarray, azimuth: float, height: float, roll: float = 0.0) -> np.ndarray:
    """Horizontal approach towards the object's axis from ``azimuth`` (rad); closing horizontal."""
    a = np.array([-math.cos(azimuth), -math.sin(azimuth), 0.0])  # approach: towards the object
    x = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    z = a
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    T[:3, 3] = [centre[0], centre[1], height]
    return T


def top_grasp(centre: np.ndarray, top: float, yaw: float) -> np.ndarray:
    z = np.array([0.0, 0.0, -1.0])
    x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(z, x), z
    T[:3, 3] = [centre[0], centre[1], top - 0.015]
    return T


def teach_object(
    scene, body, dictionary, cam_azimuth: float, seed: int, faces: float | None = None
) -> int:
    cloud = scene.camera.capture(body, seed=seed).voxel_down_sample(0.003).estimate_normals()
    aabb = scene.aabb(body)
    centre = 0.5 * (aabb[0] + aabb[1])
    height = aabb[1, 2] - aabb[0, 2]
    poses = []
    if faces is None:  # round: approach from the camera side and 30 degrees either way
        azimuths = [cam_azimuth + d for d in (-0.5, 0.0, 0.5)]
    else:  # a box: approach each face normal that the camera sees
        azimuths = [
            faces + k * math.pi / 2
            for k in range(4)
            if math.cos(faces + k * math.pi / 2 - cam_azimuth) > 0.2
        ]
    for frac in (0.4, 0.55, 0.7):
        for az in azimuths:
            poses.append(side_grasp(centre, az, aabb[0, 2] + frac * height))
    for yaw in (0.0, math.pi / 2):
        poses.append(top_grasp(centre, aabb[1, 2], yaw))
    taught = 0
    for k, T in enumerate(poses):  # one simulated trial per candidate
        scene.reset()
        result = scene.trial(T, task=None, seed=seed + k)
        if not result.success:
            continue
        try:
            part = extract_part(cloud, T, scene.spec)
        except CloudError:
            continue
        dictionary.update(part, T)
        taught += 1
    return taught


def main() -> None:
    from gxprob import sim

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "kb" / "prototypes"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO)
    dictionary = PrototypeDictionary()
    shapes = [("box", s) for s in BOXES] + [("cylinder", s) for s in CYLINDERS]
    for n, (kind, size) in enumerate(shapes):
        with sim.Scene(seed=args.seed + n) as scene:
            yaw = 0.3 * n
            quat = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
            if kind == "box":
                body = scene.add_box(size, orientation=quat)
            else:
                body = scene.add_cylinder(size[0], size[1])
            eye = scene.camera.position
            cam_az = math.atan2(eye[1], eye[0])
            faces = yaw if kind == "box" else None
            taught = teach_object(scene, body, dictionary, cam_az, args.seed + 100 * n, faces)
            logger.info("%s %s: %d grasps taught; %r", kind, size, taught, dictionary)
    dictionary.save(args.out)
    logger.info("wrote %s: %r counts %s", args.out, dictionary, dictionary.counts.tolist())


if __name__ == "__main__":
    main()
