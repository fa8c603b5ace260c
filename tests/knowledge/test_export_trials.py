"""``kb export`` then ``kb import`` keep the trials (issue 19 item 6): the same results in the same
order, a planned grasp's trial still evidence (its provenance moved to the importing knowledge
base), a second import adding nothing, and a bad trial importing nothing."""

from __future__ import annotations

import json

import pytest

import gxprob as gx
from gxprob.errors import PackError
from gxprob.grasp import PROVENANCE
from gxprob.knowledge.export import export_pack
from tests.knowledge._support import FakeTrial, table_state
from tests.knowledge.test_learning import _taught


def _plain(trials: list[dict]) -> list[dict]:
    """Trial results without their ids, import tag and knowledge-base-specific provenance."""
    out = []
    for t in trials:
        info = {k: v for k, v in (t.get("info") or {}).items() if k != "pack_source"}
        if PROVENANCE in info:
            info[PROVENANCE] = {k: v for k, v in info[PROVENANCE].items() if k != "kb"}
        out.append({**{k: v for k, v in t.items() if k not in ("id", "info")}, "info": info})
    return out


@pytest.fixture
def source(views):
    kb = gx.KnowledgeBase.open(":memory:")
    _taught(kb, views)
    top = kb.plan("can", "pour", k=1, seed=0, proposals=256)[0]
    kb.record_trial(FakeTrial(False, "pour", "can", {PROVENANCE: top.info[PROVENANCE]}))
    kb.record_trial(FakeTrial(True, "pour", "can", {PROVENANCE: top.info[PROVENANCE]}))
    kb.record_trial(FakeTrial(True, "shake", "bottle", {"note": "by hand"}))
    kb.record_trial(FakeTrial(False, None, "never observed"))
    yield kb
    kb.close()


def test_export_and_import_keep_the_trials(location, tmp_path, source):
    _, where = location
    folder = export_pack(source, tmp_path / "pack")
    assert len(json.loads((folder / "trials.json").read_text())) == 4
    with gx.KnowledgeBase.open(where) as copy:
        counts = copy.load_pack(folder)
        assert counts["trials"] == 4
        assert _plain(copy.trials()) == _plain(source.trials())
        assert [t["info"]["pack_source"] for t in copy.trials()] == [
            f"pack:exported/trials/{j}" for j in range(4)
        ]
        # the planned grasp's trials are evidence here as there
        assert [r["success"] for r in copy.prototypes()] == [
            r["success"] for r in source.prototypes()
        ]
        assert any(r["success"] for r in copy.prototypes())
        assert len(copy.trials(object="can")) == 2 and copy.verify() == []
        before = table_state(copy)
        assert copy.load_pack(folder)["trials"] == 0  # idempotent
        assert table_state(copy) == before


def test_a_pack_with_a_bad_trial_imports_nothing_of_it(tmp_path, source):
    folder = export_pack(source, tmp_path / "pack")
    trials = json.loads((folder / "trials.json").read_text())
    trials[1]["result"]["success"] = "yes"
    (folder / "trials.json").write_text(json.dumps(trials))
    with gx.KnowledgeBase.open() as copy:
        with pytest.raises(PackError, match="trial 1: its result needs success"):
            copy.load_pack(folder)
        assert copy.history() == []
    (folder / "trials.json").write_text("[" * 100_000)
    with pytest.raises(PackError, match=r"trials\.json is not JSON"):
        gx.knowledge.read_pack(folder)
