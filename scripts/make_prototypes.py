"""Learn the built-in prototype dictionary (kb/prototypes) from grasps that succeed in simulation.

Training objects: primitive boxes and cylinders of household sizes (deliberately not the paper2014
pack's) and the YCB objects of :data:`YCB_TRAINING` from ``../shared/datasets/ycb`` (required; pass
``--ycb`` to point elsewhere). The eight YCB objects that tests/planning/test_sim_execution.py
executes plans on (:data:`gxprob.sim.ycb.PLANNER_EVALUATION`) are never trained on, so that test
measures generalisation.

For each object: one simulated Kinect view (voxelised at 3 mm, normals towards the camera, as
KnowledgeBase.observe stores views) and candidate grasps: side grasps (approach horizontal, at
several heights, towards the faces of a box the camera sees or from the camera side and 30 degrees
either way) and top grasps (closing across and along the footprint's major axis, at its centre and,
on an elongated footprint, towards both ends). Each candidate is tried as a lift-and-hold trial in
PyBullet under execution noise (``GraspNoise``: 3 mm, 5 degrees) with ``--seeds`` seeds; a
candidate that succeeds in at least ``--min-success`` of them teaches its part (the view around the
candidate pose) once per successful trial, so a prototype's usage counts successful trials
(``--teach executed`` teaches the part around each executed, noisy pose instead: 21 prototypes
rather than 14, and 102 rather than 107 of 144 training-object task executions succeeded over three
planner seeds, so it is not the default). Prototypes used by fewer than ``--min-count`` parts are
dropped at the end. The training objects, the per-object trial counts and the settings are recorded in the
dictionary's ``metadata``.

Usage: ``.venv/bin/python scripts/make_prototypes.py [--out kb/prototypes] [--ycb DIR]``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from gxprob.errors import CloudError
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.prototypes import PrototypeDictionary, extract_part
from gxprob.sim.ycb import PLANNER_EVALUATION

logger = logging.getLogger("make_prototypes")

ROOT = Path(__file__).resolve().parents[1]
BOXES = [(0.045, 0.10, 0.17), (0.06, 0.075, 0.12), (0.04, 0.06, 0.22), (0.065, 0.065, 0.15)]
CYLINDERS = [(0.025, 0.16), (0.032, 0.22), (0.038, 0.12), (0.028, 0.10)]
YCB_TRAINING = (
    "YcbChipsCan",
    "YcbTennisBall",
    "YcbStrawberry",
    "YcbHammer",
    "YcbMediumClamp",
    "YcbScissors",
    "YcbMasterChefCan",
    "YcbPottedMeatCan",
)
SIDE_FRACTIONS = (0.4, 0.55, 0.7)
# side grasp centres at least this high above the floor keep the fingers off it (m)
MIN_SIDE_HEIGHT = 0.012
# a top grasp's centre sits this far below the local top of the view (m) ...
TOP_DEPTH = 0.015
# ... but this high above the floor: the fingertips, 1 cm ahead of the centre, clear it by 7 mm,
# which the execution noise (3 mm, 5 degrees over the 4 cm half-opening) does not use up
MIN_TOP_HEIGHT = 0.017


def side_grasp(centre: np.ndarray, azimuth: float, height: float) -> np.ndarray:
    """Horizontal approach towards the object's axis from ``azimuth`` (rad); closing horizontal."""
    a = np.array([-math.cos(azimuth), -math.sin(azimuth), 0.0])  # approach: towards the object
    x = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(a, x), a
    T[:3, 3] = [centre[0], centre[1], height]
    return T


def top_grasp(xy: np.ndarray, z: float, yaw: float) -> np.ndarray:
    """Vertical approach from above, grasp centre at ``(xy, z)``, closing axis at ``yaw`` (rad)."""
    a = np.array([0.0, 0.0, -1.0])
    x = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(a, x), a
    T[:3, 3] = [xy[0], xy[1], z]
    return T


def candidates(
    cloud, aabb: np.ndarray, cam_azimuth: float, faces: float | None, floor: float = 0.0
) -> list[tuple[str, np.ndarray]]:
    """``(kind, pose)`` candidate grasps on one view (see the module docstring); ``floor`` is the
    height of the support (m)."""
    centre = 0.5 * (aabb[0] + aabb[1])
    bottom = max(float(aabb[0, 2]), floor)  # the AABB carries PyBullet's collision margin
    height = aabb[1, 2] - bottom
    if faces is None:  # round or irregular: approach from the camera side and 30 degrees either way
        azimuths = [cam_azimuth + d for d in (-0.5, 0.0, 0.5)]
    else:  # a box: approach each face normal that the camera sees
        azimuths = [
            faces + k * math.pi / 2
            for k in range(4)
            if math.cos(faces + k * math.pi / 2 - cam_azimuth) > 0.2
        ]
    out = []
    for frac in SIDE_FRACTIONS:
        h = bottom + max(frac * height, MIN_SIDE_HEIGHT)
        out += [("side", side_grasp(centre, az, h)) for az in azimuths]
    # top grasps at the centre and, on an elongated footprint, towards both ends of its major axis
    # (the principal axis of the view's xy points)
    pts = cloud.points
    xy = pts[:, :2]
    _, vecs = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
    major = vecs[:, 1]
    length, width = np.ptp(xy @ major), np.ptp(xy @ vecs[:, 0])
    ends = (-0.3, 0.0, 0.3) if length > max(1.8 * width, 0.08) else (0.0,)
    yaw = math.atan2(major[1], major[0])
    for t in ends:
        at = centre[:2] + t * length * major
        near = np.linalg.norm(xy - at, axis=1) < 0.015
        top = float(pts[near, 2].max()) if near.any() else float(aabb[1, 2])
        z = max(top - TOP_DEPTH, bottom + MIN_TOP_HEIGHT)
        out += [("top", top_grasp(at, z, yaw + d)) for d in (math.pi / 2, 0.0)]
    return out


def teach_object(
    scene, body, dictionary, cam_azimuth: float, seed: int, faces: float | None, args
) -> dict:
    """Try every candidate on ``body`` under noise; teach the parts of the robust ones."""
    from gxprob.sim import GraspNoise

    noise = GraspNoise()
    cloud = scene.camera.capture(body, seed=seed).voxel_down_sample(0.003).estimate_normals()
    aabb = scene.aabb(body)
    poses = candidates(cloud, aabb, cam_azimuth, faces, scene.support_height)
    stats = {"candidates": len(poses), "trials": 0, "successes": 0, "robust": 0, "parts": 0}
    for k, (_, T) in enumerate(poses):
        wins = []
        for j in range(args.seeds):
            result = scene.trial(T, task=None, seed=seed + 10 * k + j, noise=noise)
            stats["trials"] += 1
            if result.success:
                wins.append(np.asarray(result.executed, dtype=np.float64))
        stats["successes"] += len(wins)
        if len(wins) < args.min_success * args.seeds:
            continue
        stats["robust"] += 1
        for executed in wins:
            pose = executed if args.teach == "executed" else T
            try:
                part = extract_part(cloud, pose, scene.spec)
            except CloudError:
                continue
            dictionary.update(part, pose)
            stats["parts"] += 1
    return stats


def prune(dictionary: PrototypeDictionary, min_count: int) -> PrototypeDictionary:
    """The dictionary without the prototypes that fewer than ``min_count`` parts use."""
    d = dictionary.to_dict()
    d["prototypes"] = [p for p in d["prototypes"] if p["count"] >= min_count]
    return PrototypeDictionary.from_dict(d)


def training_scenes(ycb: Path) -> list:
    """``(name, shape, ObjectSpec, box yaw or None)`` of every training object; a primitive's
    shape is as a pack (format 2) stores it: a box's ``size``, a cylinder's ``radius`` and
    ``height``."""
    from gxprob import sim

    out = []
    shapes = [("box", s) for s in BOXES] + [("cylinder", s) for s in CYLINDERS]
    for n, (kind, size) in enumerate(shapes):
        yaw = 0.3 * n
        label = "x".join(f"{v:.3f}" for v in size)
        if kind == "box":
            quat = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
            spec = sim.ObjectSpec.box(size, orientation=quat)
            shape = {"kind": "box", "size": list(size), "yaw": yaw}
            out.append((f"box {label} m", shape, spec, yaw))
        else:
            spec = sim.ObjectSpec.cylinder(*size)
            shape = {"kind": "cylinder", "radius": size[0], "height": size[1]}
            out.append((f"cylinder r x h {label} m", shape, spec, None))
    for n, name in enumerate(YCB_TRAINING):
        yaw = 0.5 * n
        quat = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
        out.append((name, {"kind": "ycb", "yaw": yaw}, sim.ycb_object(ycb, name, quat), None))
    return out


def main() -> None:
    from gxprob import sim

    shared = Path(os.environ.get("GXPROB_SHARED", ROOT.parent / "shared"))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "kb" / "prototypes"))
    ap.add_argument("--ycb", default=str(shared / "datasets" / "ycb"), help="the YCB folder")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=3, help="noisy trials per candidate grasp")
    ap.add_argument("--min-success", type=float, default=0.5, help="fraction of them to succeed")
    ap.add_argument("--tau", type=float, default=0.5, help="similarity threshold of a prototype")
    ap.add_argument("--min-count", type=int, default=1, help="fewest parts a prototype keeps")
    ap.add_argument(
        "--teach",
        choices=("nominal", "executed"),
        default="nominal",
        help="teach each success's part at the candidate pose or at the executed (noisy) pose",
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ycb = Path(args.ycb)
    if not ycb.is_dir():
        sys.exit(
            f"make_prototypes needs the YCB objects at {ycb} (the built-in dictionary is learned "
            "from primitives and YCB objects); pass --ycb DIR or set GXPROB_SHARED"
        )
    assert not set(YCB_TRAINING) & set(PLANNER_EVALUATION)
    start = time.perf_counter()
    dictionary = PrototypeDictionary(tau=args.tau, gripper=DEFAULT_GRIPPER)  # the scenes' hand
    objects = []
    for n, (name, desc, spec, faces) in enumerate(training_scenes(ycb)):
        with sim.Scene(seed=args.seed + n) as scene:
            body = spec.add_to(scene)
            eye = scene.camera.position
            cam_az = math.atan2(eye[1], eye[0])
            stats = teach_object(scene, body, dictionary, cam_az, args.seed + 1000 * n, faces, args)
        objects.append({"name": name, **desc, **stats})
        logger.info("%s: %s; %r", name, stats, dictionary)
    taught = dictionary.n_parts
    if args.min_count > 1:
        dictionary = prune(dictionary, args.min_count)
    elapsed = time.perf_counter() - start
    dictionary.metadata = {
        "script": "scripts/make_prototypes.py",
        "training_objects": [o["name"] for o in objects if o["parts"] > 0],
        "objects": objects,
        "excluded_evaluation_objects": list(PLANNER_EVALUATION),
        "settings": {
            "seed": args.seed,
            "seeds_per_grasp": args.seeds,
            "min_success": args.min_success,
            "min_count": args.min_count,
            "teach": args.teach,
            "noise": {"position": sim.GraspNoise().position, "rotation": sim.GraspNoise().rotation},
        },
        "trials": sum(o["trials"] for o in objects),
        "successes": sum(o["successes"] for o in objects),
        "parts_taught": taught,
        "run_time_s": round(elapsed, 1),
    }
    dictionary.save(args.out)
    logger.info(
        "wrote %s in %.0f s: %r counts %s",
        args.out,
        elapsed,
        dictionary,
        dictionary.counts.tolist(),
    )


if __name__ == "__main__":
    main()
