"""Reproduce the knowledge pack ``kb/paper2014`` (the objects and demonstrations of Hjelm et al. 2014).

The paper's four objects (Fig. 2) are modelled as primitives standing on a table and seen once by a
simulated Kinect (ray-cast, with the Kinect-like noise of ``gxprob.geometry.camera.DepthNoise``).
Their dimensions are *derived*: a fixed-point iteration scales them until gxprob's own single-view
measurement (``gxprob.attributes.measure`` on the voxelised view, as ``KnowledgeBase.observe`` does)
reproduces Fig. 3: the elongation (b/a, c/a) and l_o / l_g with the default palm height. The
measurement code is not touched; only the objects and their capture are chosen.

Two capture facts follow the paper's set-up (objects standing on a table, a Kinect above it):
boxes are seen from 25 degrees above, so the top face shows their depth; cylinders from their own
mid-height. From one view a cylinder's depth extent c is what the sensor returns of its front half,
which depends on where the surface stops returning at grazing incidence: a property of the
material, not of the shape. With the default window (dropout from 60 to 80 degrees) a cylinder
gives c/b of about 0.48; the paper's salt shaker gives 0.35 (a glossy surface that loses returns
earlier) and its spray bottle 0.56, so for each cylinder whose c/a misses Fig. 3 by more than 0.01
the end of its 20-degree dropout window is found by bisection (it comes out at 63 and 88 degrees).

Run: ``python scripts/make_paper2014_pack.py`` (about a minute); it rewrites ``kb/paper2014``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from gxprob.attributes.shape import measure
from gxprob.geometry.camera import DepthNoise
from gxprob.geometry.frame import ObjectFrame
from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.knowledge.base import VIEW_VOXEL
from gxprob.knowledge.pack_shapes import PACK_FORMAT

log = logging.getLogger("make_paper2014_pack")
PACK = Path(__file__).resolve().parent.parent / "kb" / "paper2014"
SEED = 2014
DISTANCE = 0.8  # m, camera to object centre


@dataclass(frozen=True)
class Target:
    """Fig. 3 of the paper: elongation (b/a, c/a) and l_o / l_g."""

    name: str
    file: str
    kind: str
    elongation: tuple[float, float]
    size: float


TARGETS = (
    Target("mashed potato cuboid", "mashed_potato_cuboid", "box", (0.76, 0.28), 2.76),
    Target("cleaning spray cylinder", "cleaning_spray_cylinder", "cylinder", (0.34, 0.19), 2.75),
    Target("salt cylinder", "salt_cylinder", "cylinder", (0.46, 0.16), 2.02),
    Target("salt cuboid", "salt_cuboid", "box", (0.54, 0.26), 1.93),
)


@dataclass(frozen=True)
class Capture:
    elevation_deg: float
    azimuth_deg: float
    noise: DepthNoise

    def to_dict(self) -> dict[str, float]:
        return {
            "distance": DISTANCE,
            "elevation_deg": self.elevation_deg,
            "azimuth_deg": self.azimuth_deg,
            "grazing_start_deg": self.noise.grazing_start_deg,
            "grazing_full_deg": self.noise.grazing_full_deg,
            "seed": SEED,
        }


def view(prim: Primitive, cap: Capture) -> PointCloud:
    return primitive_view(
        prim,
        distance=DISTANCE,
        elevation=math.radians(cap.elevation_deg),
        azimuth=math.radians(cap.azimuth_deg),
        noise=cap.noise,
        seed=SEED,
    )


def measured(cloud: PointCloud) -> tuple[np.ndarray, float]:
    """(b/a, c/a) and l_o / l_g exactly as KnowledgeBase.observe measures them."""
    v = cloud.voxel_down_sample(VIEW_VOXEL).estimate_normals()
    m = measure(
        v, frame=ObjectFrame.from_cloud(v), gripper=DEFAULT_GRIPPER, names=["elongation", "size"]
    )
    return m["elongation"], float(m["size"][0])


def initial(t: Target) -> Primitive:
    a = t.size * DEFAULT_GRIPPER.palm_height
    if t.kind == "box":  # camera on +x: x is the depth seen on the top face, y the facing width
        return Primitive.box((t.elongation[1] * a, t.elongation[0] * a, a))
    return Primitive.cylinder(t.elongation[0] * a / 2.0, a)


def fit_dimensions(t: Target, cap: Capture, rounds: int = 6) -> tuple[Primitive, np.ndarray, float]:
    """Scale the primitive's dimensions until the measurement matches the target (fixed point)."""
    prim = initial(t)
    for _ in range(rounds):
        elong, size = measured(view(prim, cap))
        a_scale = t.size / size
        if t.kind == "box":
            x, y, z = prim.size
            new = (x * t.elongation[1] / elong[1], y * t.elongation[0] / elong[0], z)
            prim = Primitive.box(tuple(float(s * a_scale) for s in new))
        else:  # the width b is the diameter: scale the radius as the paper's ratio asks
            r, z = prim.radius, prim.height
            new = (r * t.elongation[0] / elong[0], z)
            prim = Primitive.cylinder(*(float(s * a_scale) for s in new))
    elong, size = measured(view(prim, cap))
    return prim, elong, size


def fit_grazing(t: Target, prim: Primitive, cap: Capture) -> Capture:
    """Bisect the end of the grazing-dropout window until c/b matches the target's."""
    want = t.elongation[1] / t.elongation[0]
    lo, hi = 62.0, 90.0
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        trial = replace(cap, noise=DepthNoise(grazing_start_deg=mid - 20.0, grazing_full_deg=mid))
        elong, _ = measured(view(prim, trial))
        lo, hi = (mid, hi) if elong[1] / elong[0] < want else (lo, mid)
    full = round(0.5 * (lo + hi), 1)
    return replace(cap, noise=DepthNoise(grazing_start_deg=full - 20.0, grazing_full_deg=full))


def derive(t: Target) -> tuple[Primitive, Capture, np.ndarray, float]:
    if t.kind == "box":
        cap = Capture(elevation_deg=25.0, azimuth_deg=10.0, noise=DepthNoise())
        prim, elong, size = fit_dimensions(t, cap)
        return prim, cap, elong, size
    cap = Capture(elevation_deg=0.0, azimuth_deg=0.0, noise=DepthNoise())
    prim, elong, size = fit_dimensions(t, cap)
    if abs(elong[1] - t.elongation[1]) > 0.01:  # the default window does not give this c/a
        cap = fit_grazing(t, prim, cap)
        prim, elong, size = fit_dimensions(t, cap)
    return prim, cap, elong, size


def shape_entry(prim: Primitive) -> dict[str, object]:
    """The pack's ``shape`` (format 2): a box's extents, a cylinder's radius and height (m), to
    5 decimals (a cylinder's radius to half of its diameter's 5 decimals, as format 1 stored)."""
    if prim.kind == "box":
        return {"kind": "box", "size": [round(s, 5) for s in prim.size]}
    return {
        "kind": "cylinder",
        "radius": round(2.0 * prim.radius, 5) / 2.0,
        "height": round(prim.height, 5),
    }


DEMONSTRATIONS = {
    # Fig. 4: two positives and one negative for pour (fractions from Fig. 5).
    "fig4": [
        {"task": "pour", "object": "cleaning spray cylinder", "fraction": 0.81},
        {"task": "pour", "object": "salt cuboid", "fraction": 0.69},
        {"task": "pour", "object": "mashed potato cuboid", "afforded": False},
    ],
    # Fig. 5: every object demonstrated for every task.
    "fig5": [
        {"task": task, "object": obj, "fraction": frac}
        for task, values in {
            "store": (0.21, 0.20, 0.29, 0.28),
            "pour": (0.80, 0.81, 0.66, 0.69),
            "shake": (0.51, 0.44, 0.46, 0.45),
        }.items()
        for obj, frac in zip([t.name for t in TARGETS], values, strict=True)
    ],
    # Fig. 6: the observed ("Obs.") entries and the negative example.
    "fig6": [
        {"task": "store", "object": "mashed potato cuboid", "fraction": 0.21},
        {"task": "pour", "object": "mashed potato cuboid", "afforded": False},
        {"task": "pour", "object": "cleaning spray cylinder", "fraction": 0.64},
        {"task": "shake", "object": "salt cylinder", "fraction": 0.46},
    ],
}


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    (PACK / "views").mkdir(parents=True, exist_ok=True)
    objects = []
    for t in TARGETS:
        prim, cap, elong, size = derive(t)
        cloud = view(prim, cap)
        rel = Path("views") / f"{t.file}.npz"
        cloud.to_file(PACK / rel)
        log.info(
            "%-24s %s %s -> elongation (%.3f, %.3f) [paper (%.2f, %.2f)], l_o/l_g %.3f [paper %.2f], %d points",
            t.name,
            prim.kind,
            np.round(prim.size or (prim.radius, prim.height), 4).tolist(),
            *elong,
            *t.elongation,
            size,
            t.size,
            len(cloud),
        )
        objects.append(
            {
                "name": t.name,
                "views": [str(rel)],
                "shape": shape_entry(prim),
                "info": {
                    "capture": cap.to_dict(),
                    "paper_fig3": {"elongation": list(t.elongation), "size": t.size},
                    "measured": {
                        "elongation": [round(float(e), 4) for e in elong],
                        "size": round(size, 4),
                    },
                },
            }
        )
    doc = {
        "format": PACK_FORMAT,
        "name": "paper2014",
        "description": (
            "The objects, tasks and demonstrations of Hjelm, Detry, Ek and Kragic, 'Representations for "
            "cross-task, cross-object grasp transfer', ICRA 2014 (Fig. 2-6). Views are simulated "
            "Kinect captures of primitives whose dimensions reproduce Fig. 3; made by "
            "scripts/make_paper2014_pack.py."
        ),
        "objects": objects,
        "scenarios": {k: {"demonstrations": v} for k, v in DEMONSTRATIONS.items()},
        "default_scenario": "fig6",
    }
    (PACK / "pack.yaml").write_text(yaml.safe_dump(doc, sort_keys=False, width=100))
    log.info("wrote %s", PACK / "pack.yaml")


if __name__ == "__main__":
    main()
