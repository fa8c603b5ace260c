"""The measurement behind issue 14's practice item, as a worker function for a process pool:
the top plan's success on fresh scene seeds before and after 20 practice trials
(``scripts/practice_eval.py`` prints the same figures for any object)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
FRESH = range(900, 916)  # 16 fresh scene seeds, none of them a practice seed


def spec_of(name: str):  # -> sim.ObjectSpec
    from gxprob import sim

    if name == "mashed potato cuboid":
        pack = yaml.safe_load((ROOT / "kb" / "paper2014" / "pack.yaml").read_text())
        return sim.ObjectSpec.from_shape({o["name"]: o["shape"] for o in pack["objects"]}[name])
    shared = Path(os.environ.get("GXPROB_SHARED", ROOT.parent / "shared"))
    return sim.ycb_object(shared / "datasets" / "ycb", name)


def gain(name: str, task: str, trials: int = 20) -> dict:
    """Before and after ``trials`` practice trials (seed 1) of ``name`` for ``task``."""
    import torch

    import gxprob as gx
    from gxprob import sim
    from gxprob.knowledge.practice import top_plan_outcomes

    torch.set_num_threads(1)  # two workers on two cores
    warnings.simplefilter("ignore")
    spec = spec_of(name)
    own = f"practised {name}"  # the pack holds the potato box already, without a counterpart
    with gx.KnowledgeBase.open(":memory:") as kb:
        kb.load_pack("paper2014")
        with sim.Scene(seed=7) as scene:
            kb.observe(scene.camera.capture(spec.add_to(scene)), name=own, simulated=spec)
        before = top_plan_outcomes(kb, own, spec, task, FRESH)
        practice = kb.practice(own, task, trials=trials, seed=1)
        after = top_plan_outcomes(kb, own, spec, task, FRESH)
        return {
            "object": name,
            "task": task,
            "before": sum(before),
            "after": sum(after),
            "practice": int(practice.successes.sum()),
            "n": len(FRESH),
            "verify": kb.verify(),
        }
