"""The objects and cameras of the decomposition's campaign (the graspability paper, sec. 5).

Training objects (:func:`training_objects`: primitives of several sizes and :data:`TRAIN_YCB`),
held-out primitives for Table 2 (:func:`holdout_primitives`), and the camera rig: pairs of depth
cameras facing each other (:data:`CAMERA_PAIRS`, :func:`camera_azimuths`, :func:`capture_views`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gxprob.errors import ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.sim.ycb import ycb_object

__all__ = [
    "CAMERA_PAIRS",
    "TEST_YCB",
    "TRAIN_YCB",
    "camera_azimuths",
    "capture_views",
    "holdout_primitives",
    "training_objects",
]

FloatArray = NDArray[np.float64]

TRAIN_YCB = ("YcbBanana", "YcbChipsCan", "YcbCrackerBox", "YcbFoamBrick", "YcbMustardBottle")
"""YCB objects the default model is trained on; the evaluation (Table 2) never uses them."""
TEST_YCB = (
    "YcbGelatinBox", "YcbHammer", "YcbMasterChefCan", "YcbMediumClamp", "YcbPear",
    "YcbPottedMeatCan", "YcbPowerDrill", "YcbScissors", "YcbStrawberry", "YcbTennisBall",
    "YcbTomatoSoupCan",
)  # fmt: skip
"""The other eleven YCB objects: test objects only."""
CAMERA_PAIRS = 2
"""Default camera rig of training and evaluation: two pairs of opposite cameras (+-x and +-y).
A documented deviation from the paper's one pair (+-x): contact pairs are antipodal, and with one
pair the faces seen edge-on by both cameras give no contact pair (docs/architecture.md)."""


def _yaw(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2.0), math.cos(angle / 2.0))


def training_objects(ycb_dir: str | Path | None = None, seed: int = 0) -> list[Any]:
    """Training objects as :class:`~gxprob.sim.jobs.ObjectSpec`: primitives of several sizes (some
    wider than the stroke, as negatives) at seeded yaws, and :data:`TRAIN_YCB` when ``ycb_dir``
    holds them."""
    from gxprob.sim.jobs import ObjectSpec

    rng = np.random.default_rng(seed)
    cyl = [
        (0.02, 0.10), (0.03, 0.15), (0.037, 0.22), (0.025, 0.06), (0.05, 0.12), (0.022, 0.04),
        (0.035, 0.05), (0.015, 0.20),
    ]  # fmt: skip
    box = [
        (0.04, 0.06, 0.12), (0.05, 0.09, 0.18), (0.07, 0.07, 0.07), (0.03, 0.12, 0.20),
        (0.06, 0.10, 0.05), (0.10, 0.10, 0.10), (0.045, 0.045, 0.22), (0.04, 0.05, 0.045),
        (0.06, 0.12, 0.03), (0.03, 0.03, 0.08), (0.05, 0.20, 0.035),
    ]  # fmt: skip
    out = [ObjectSpec.cylinder(r, h, name=f"cylinder_{r}_{h}") for r, h in cyl]
    out += [
        ObjectSpec.box(s, orientation=_yaw(float(rng.uniform(0, math.pi))), name=f"box_{i}")
        for i, s in enumerate(box)
    ]
    if ycb_dir is not None and Path(ycb_dir).is_dir():
        for name in TRAIN_YCB:
            if (Path(ycb_dir) / name / "model.urdf").is_file():
                out.append(ycb_object(ycb_dir, name, _yaw(float(rng.uniform(0, 2 * math.pi)))))
    return out


def holdout_primitives(seed: int = 1) -> list[Any]:
    """Primitives of sizes not in :func:`training_objects`, for evaluation."""
    from gxprob.sim.jobs import ObjectSpec

    rng = np.random.default_rng(seed)
    out = [
        ObjectSpec.cylinder(0.026, 0.12, name="test_cylinder_a"),
        ObjectSpec.cylinder(0.033, 0.18, name="test_cylinder_b"),
        ObjectSpec.cylinder(0.018, 0.16, name="test_cylinder_c"),
    ]
    for i, s in enumerate([(0.045, 0.08, 0.15), (0.055, 0.055, 0.10), (0.035, 0.10, 0.16)]):
        out.append(
            ObjectSpec.box(
                s, orientation=_yaw(float(rng.uniform(0, math.pi))), name=f"test_box_{i}"
            )
        )
    return out


def camera_azimuths(pairs: int = CAMERA_PAIRS) -> FloatArray:
    """(2 * pairs,) azimuths (rad) of ``pairs`` pairs of cameras facing each other, the pairs
    spread evenly over a half turn: one pair is ``(0, pi)`` (the paper's two Kinects, +-x), two
    pairs are ``(0, pi, pi/2, 3 pi/2)`` (+-x and +-y)."""
    if isinstance(pairs, bool) or not isinstance(pairs, int | np.integer) or pairs < 1:
        raise ValidationError(f"pairs must be a positive integer, got {pairs!r}")
    return (np.arange(pairs)[:, None] * math.pi / pairs + np.array([0.0, math.pi])).ravel()


def capture_views(
    scene: Any,
    body: int,
    *,
    seed: int = 0,
    pairs: int = CAMERA_PAIRS,
    distance: float = 0.65,
    height: float = 0.45,
) -> PointCloud:
    """Kinect-like views of ``body`` by ``pairs`` pairs of cameras facing each other
    (:func:`camera_azimuths`), ``height`` (m, 45 cm) above its support and ``distance`` (m) from
    it, merged with per-view normals. The default rig is :data:`CAMERA_PAIRS` pairs (+-x and +-y);
    ``pairs=1`` is the paper's two calibrated Kinects."""
    az = camera_azimuths(pairs)
    scene.reset()
    lo, hi = scene.aabb(body)
    centre = (lo + hi) / 2.0
    eyes = np.column_stack(
        [
            centre[0] + distance * np.cos(az),
            centre[1] + distance * np.sin(az),
            np.full(len(az), scene.support_height + height),
        ]
    )
    return scene.camera.capture_views(eyes, centre, body, seed=seed)
