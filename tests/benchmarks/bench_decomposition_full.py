"""Benchmarks of the whole decomposition with the trained model (issue 5, the graspability paper).

- ``decompose`` on a 20k-point two-Kinect view (two opposite ray-cast Kinect-like views of a 7 x 20
  cm cylinder, 10k points each, normals per view) with the shipped model loaded; target 300 ms on 2
  cores. Baseline: the geometric front half alone (supervoxels, contact pairs, ellipse fits) on the
  same view.
- The time of the whole training pipeline (captures, the simulated campaign on 2 workers, fitting),
  as measured by ``scripts/train_decomposition.py`` when it wrote the shipped model (read from the
  model's ``info``; rerunning the campaign here would take a minute or more of both cores).
"""

from __future__ import annotations

from typing import Any

from gxprob.decomposition import candidate_ellipses
from gxprob.decomposition.decompose import decompose
from gxprob.decomposition.model import DecompositionModel
from gxprob.hand import DEFAULT_GRIPPER
from tests.benchmarks.bench_decomposition import _time, two_kinect_view

TARGET = "decompose <= 300 ms at 20k points, trained model, 2 cores"


def bench_decompose_full() -> list[dict[str, Any]]:
    model = DecompositionModel.default()
    view = two_kinect_view(20_000)
    m = model
    front = _time(
        lambda: candidate_ellipses(
            view,
            t_colli=m.t_colli,
            t_theta=m.t_theta,
            elevation_prior=m.elevation_prior,
            max_width=DEFAULT_GRIPPER.stroke,
            reach=DEFAULT_GRIPPER.finger_length,
        )
    )
    full = _time(lambda: decompose(view, model, gripper=DEFAULT_GRIPPER))
    d = decompose(view, model, gripper=DEFAULT_GRIPPER)
    seconds = model.info.get("seconds", {})
    return [
        {
            "name": f"decompose, 20k two-Kinect view, trained model ({len(d)} regions, "
            f"{len(d.candidates.ellipses)} ellipses)",
            "value": full * 1e3,
            "unit": "ms",
            "baseline_name": "front half (supervoxels + pairs + ellipses) on the same view",
            "baseline_value": front * 1e3,
            "target": TARGET,
            "target_value": 300.0,
        },
        {
            "name": f"training pipeline ({len(model.info.get('objects', []))} objects, "
            f"{int(model.info.get('camera_pairs', 1))} camera pairs, "
            f"{int(seconds.get('n_trials', 0))} simulated trials)",
            "value": float(seconds.get("total", float("nan"))),
            "unit": "s",
            "baseline_name": "of which simulated trials",
            "baseline_value": float(seconds.get("trials", float("nan"))),
            "target": "reported",
        },
    ]
