"""Export a knowledge base as a knowledge pack (the format :func:`~gxprob.knowledge.packs.load_pack`
imports): every stored view as an ``.npz`` array file and the current demonstrations as the
scenario ``exported``. Importing the pack into an empty knowledge base gives the same answers.

Exported: objects with all their (voxelised) views and their simulated counterparts, and every
demonstration in teaching order, superseded ones included (importing them in that order gives the
same current labels, the same "ever shown as negative" memory of the rule, and the same
dictionary), each with its grasp fraction and, for a grasp taught as a pose, the pose and the part
under the hand (``parts/*.npz``), and every trial result in recording order (``trials.json``; on import
they are recorded after the demonstrations, a planned grasp's provenance moved to the importing
knowledge base). A pose's fraction is recomputed on import from the object's latest view, as a pose
taught to that knowledge base would be.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from gxprob.errors import PackError
from gxprob.knowledge.packs import PACK_FORMAT, write_part
from gxprob.knowledge.prototype_book import part_from_payload

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase

__all__ = ["EXPORT_SCENARIO", "export_pack"]

EXPORT_SCENARIO = "exported"


def _file_stem(name: str, used: set[str]) -> str:
    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")[:60] or "object"
    candidate, k = stem, 1
    while candidate in used:
        k += 1
        candidate = f"{stem}_{k}"
    used.add(candidate)
    return candidate


def _taught_poses(kb: KnowledgeBase) -> dict[int, tuple[list[list[float]], dict]]:
    """Demonstration id -> (pose, part payload) of every grasp taught as a pose (its event)."""
    return {
        int(e.payload["demo_id"]): (e.payload["pose"], e.payload["part"])
        for e in kb.history(kind="teach")
        if e.payload.get("part") is not None
    }


def export_pack(kb: KnowledgeBase, folder: str | Path, name: str = "exported") -> Path:
    """Write ``kb`` as a pack into ``folder`` (created; it must be empty or missing).

    Returns
    -------
    Path
        The pack folder.
    """
    if not isinstance(folder, str | Path) or not str(folder) or "\x00" in str(folder):
        raise PackError(
            f"export_pack needs a folder path (a non-empty str or Path), got {folder!r}"
        )
    if not isinstance(name, str) or not name.strip():
        raise PackError(f"a pack's name must be a non-empty string, got {name!r}")
    root = Path(folder)
    if root.exists() and not root.is_dir():
        raise PackError(f"{root} is a file, not a folder; export into a new folder")
    if root.exists() and any(root.iterdir()):
        raise PackError(f"{root} is not empty; export into a new folder")
    try:
        (root / "views").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PackError(f"cannot create the pack folder {root}: {exc}; choose another") from exc
    used: set[str] = set()
    objects = []
    for record in kb.objects():
        stem = _file_stem(record.name, used)
        views = []
        for index in range(record.n_views):
            rel = f"views/{stem}_{index}.npz"
            kb.view(record, index).to_file(root / rel)
            views.append(rel)
        entry: dict[str, object] = {"name": record.name, "views": views}
        simulated = kb.simulated(record)
        if simulated is not None:
            entry["simulated"] = simulated
        objects.append(entry)
    demos = []
    taught = _taught_poses(kb)
    for d in kb.demonstrations(current=False):  # in teaching order: the same supersessions
        entry: dict[str, object] = {"task": d["task"], "object": d["object"]}
        if not d["afforded"]:
            entry["afforded"] = False
        elif d["fraction"] is not None:
            entry["fraction"] = float(d["fraction"])
        if d["id"] in taught:
            pose, part = taught[d["id"]]
            rel = f"parts/{_file_stem(d['object'], used)}.npz"
            (root / "parts").mkdir(exist_ok=True)
            write_part(part_from_payload(part), root / rel)
            entry.update(pose=pose, part=rel)
        demos.append(entry)
    doc = {
        "format": PACK_FORMAT,
        "name": name,
        "description": f"exported from {kb.url}",
        "objects": objects,
        "scenarios": {EXPORT_SCENARIO: {"demonstrations": demos}},
        "default_scenario": EXPORT_SCENARIO,
        "trials": [{"result": {k: v for k, v in t.items() if k != "id"}} for t in kb.trials()],
        "prototypes": kb._prototypes,  # what its dictionary started from (informative)
    }
    trials = [{"result": {k: v for k, v in t.items() if k != "id"}} for t in kb.trials()]
    if trials:
        (root / "trials.json").write_text(json.dumps(trials, allow_nan=False))
        doc["trials"] = "trials.json"
    (root / "pack.yaml").write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    return root
