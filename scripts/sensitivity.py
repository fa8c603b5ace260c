"""Sensitivity curves of both planners (issue 16 item 3): overall success against depth noise (0 to 3
times the Kinect model), camera elevation (10 to 60 degrees) and grasp execution noise (0 to 10 mm
with 0 to 10 degrees), each varied alone from the defaults, on a fixed subset:

- the decomposition: procedural objects 300-339 (four-camera rig, one seed);
- the task planner: the eight YCB objects the dictionary never saw and procedural objects
  240-251, for store, pour and shake (one seed).

    OMP_NUM_THREADS=1 .venv/bin/python scripts/sensitivity.py [OUT_DIR] [--workers 2] [--quick]

Each point is a ``gxprob.evaluation.evaluate`` run in ``OUT_DIR/<kind>/<axis>-<value>`` (resumable);
the curves (rates with Wilson 95 % intervals) go to ``OUT_DIR/sensitivity.json`` and
``OUT_DIR/sensitivity.png``. ``--quick`` takes a quarter of the objects.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

AXES = {
    "depth noise (x Kinect)": [0.0, 1.0, 2.0, 3.0],
    "camera elevation (deg)": [10.0, 20.0, 35.0, 50.0, 60.0],
    "execution noise (mm and deg)": [0.0, 2.5, 5.0, 7.5, 10.0],
}
SETS = {
    "decomposition": ["procedural:300-339"],
    "planner": ["ycb:planner", "procedural:240-251"],
}
QUICK = {"decomposition": ["procedural:300-309"], "planner": ["ycb:planner"]}


def _point(kind: str, axis: str, value: float, out: Path, sets: list[str], workers: int) -> dict:
    from gxprob.evaluation import evaluate
    from gxprob.evaluation.jobs import Conditions
    from gxprob.sim.config import GraspNoise

    conditions, noise = Conditions(), GraspNoise()
    if axis.startswith("depth"):
        conditions = Conditions(depth_noise=value)
    elif axis.startswith("camera"):
        conditions = Conditions(elevation=value)
    else:
        noise = GraspNoise(value / 1000.0, math.radians(value)) if value else None
    folder = out / kind / f"{axis.split()[0]}-{axis.split()[1]}-{value:g}"
    summary, _ = evaluate(kind, sets, folder, seeds=1, pairs=2, workers=workers, noise=noise,
                          conditions=conditions, figures=False)  # fmt: skip
    r = summary.overall
    lo, hi = r.interval
    return {"value": value, "k": r.k, "n": r.n, "rate": r.value, "low": lo, "high": hi}


def _plot(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(AXES), figsize=(4.2 * len(AXES), 3.4), sharey=True)
    for ax, axis in zip(axes, AXES, strict=True):
        for i, kind in enumerate(SETS):
            pts = curves[kind][axis]
            x = [p["value"] for p in pts]
            y = [100 * p["rate"] for p in pts]
            err = [[100 * (p["rate"] - p["low"]) for p in pts],
                   [100 * (p["high"] - p["rate"]) for p in pts]]  # fmt: skip
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, color=f"C{i}", label=kind)
        ax.set(xlabel=axis, ylim=(0, 105))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("overall success (%, Wilson 95 %)")
    axes[0].legend(loc="lower left")
    fig.suptitle("sensitivity of both planners (defaults: 1 x Kinect, usual rigs, 3 mm / 5 deg)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> int:
    args = [a for a in argv if not a.startswith("--")]
    out = Path(args[0] if args else "reports/sensitivity")
    workers = int(argv[argv.index("--workers") + 1]) if "--workers" in argv else 2
    sets = QUICK if "--quick" in argv else SETS
    curves = {
        kind: {
            axis: [_point(kind, axis, v, out, sets[kind], workers) for v in values]
            for axis, values in AXES.items()
        }
        for kind in SETS
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "sensitivity.json").write_text(json.dumps({"sets": sets, "curves": curves}, indent=1))
    _plot(curves, out / "sensitivity.png")
    for kind, by_axis in curves.items():
        for axis, pts in by_axis.items():
            row = ", ".join(f"{p['value']:g}: {p['k']}/{p['n']}" for p in pts)
            print(f"{kind:14s} {axis:30s} {row}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
