"""Train the decomposition model (the graspability paper) in simulation and write the default one to kb/decomposition.

Training objects: primitives of several sizes (:func:`training_objects`) and the YCB objects of
:data:`TRAIN_YCB` from ../shared/datasets/ycb when present; the other YCB objects are kept for the
evaluation (tests/decomposition/test_table2.py). Each object is seen by ``--camera-pairs`` pairs of
opposite cameras, by default two (+-x and +-y, ``CAMERA_PAIRS``; the paper used one pair, see
docs/architecture.md); the model records the rig and the evaluation uses the same. The campaign
runs on a local process pool. The time of the whole pipeline (captures, trials, fitting) is logged
and stored in the model's ``info["seconds"]``.

Usage: ``.venv/bin/python scripts/train_decomposition.py [--out kb/decomposition] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from gxprob.decomposition.campaign.objects import CAMERA_PAIRS, training_objects
from gxprob.decomposition.campaign.training import train
from gxprob.hand import DEFAULT_GRIPPER

logger = logging.getLogger("train_decomposition")

ROOT = Path(__file__).resolve().parent.parent


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "kb" / "decomposition")
    parser.add_argument("--ycb", type=Path, default=ROOT.parent / "shared" / "datasets" / "ycb")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--backend", default="process")
    parser.add_argument("--clusters", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-ellipses", type=int, default=30)
    parser.add_argument("--max-swept", type=int, default=8)
    parser.add_argument("--camera-pairs", type=int, default=CAMERA_PAIRS)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    objects = training_objects(args.ycb if args.ycb.is_dir() else None, seed=args.seed)
    logger.info("training on %d objects: %s", len(objects), [o.name for o in objects])
    t0 = time.perf_counter()
    model = train(
        objects,
        gripper=DEFAULT_GRIPPER,
        n_clusters=args.clusters,
        seed=args.seed,
        backend=args.backend,
        workers=args.workers,
        max_ellipses=args.max_ellipses,
        max_swept=args.max_swept,
        pairs=args.camera_pairs,
    )
    model.save(args.out)
    total = time.perf_counter() - t0
    logger.info("wrote %s in %.1f s (whole pipeline)", args.out, total)
    summary = {k: model.info[k] for k in ("n_ellipses", "n_base_success", "n_used", "n_swept")}
    summary.update(
        t=model.t, t_colli=model.t_colli, t_theta=model.t_theta, seconds=model.info["seconds"]
    )
    logger.info("%s", json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
