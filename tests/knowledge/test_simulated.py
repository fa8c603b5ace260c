"""An object's simulated counterpart (kb.observe(simulated=), set_simulated, simulated) and trials
filtered by object: events of the log that rebuild, export/import and bad input respect."""

from __future__ import annotations

from dataclasses import asdict

import pytest
import yaml

import gxprob as gx
from gxprob.errors import PackError, UnknownObjectError, ValidationError
from gxprob.knowledge.export import export_pack
from gxprob.sim.jobs import ObjectSpec
from tests.knowledge._support import FakeTrial, table_state

CAN = ObjectSpec.box((0.066, 0.066, 0.12), name="can")
#: what the knowledge base stores of CAN: its fields as JSON (tuples become lists)
CAN_JSON = {**asdict(CAN), "size": [0.066, 0.066, 0.12]}
CARTON = {"kind": "box", "size": [0.06, 0.15, 0.2], "name": "carton", "mass": 0.3}


@pytest.fixture
def kb(tmp_path, can, carton, views):
    with gx.KnowledgeBase.open(tmp_path / "kb.sqlite") as kb:
        kb.observe(can, "can", simulated=CAN)
        kb.observe(carton, "carton")
        kb.set_simulated("carton", CARTON)
        kb.observe(views("cylinder", (0.04, 0.1), 15.0), "tin")  # a real view: no counterpart
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.7))
        yield kb


def test_the_counterpart_is_an_event_that_reopen_rebuild_and_verify_carry(kb, tmp_path):
    assert kb.simulated("can") == CAN_JSON
    assert kb.simulated(kb.object("carton")) == CARTON and kb.simulated("tin") is None
    observe = kb.history(kind="observe")[0]
    assert observe.payload["simulated"] == CAN_JSON  # stored with the view, in one event
    (event,) = kb.history(kind="simulated")
    assert event.payload == {"object_id": kb.object("carton").id, "spec": CARTON}
    got = kb.simulated("can")
    got["size"].append(9.0)  # a copy: changing it changes nothing stored
    assert kb.simulated("can") == CAN_JSON
    rebuilt = kb.rebuild()
    assert rebuilt[f"simulated/{kb.object('can').id}"] == CAN_JSON
    assert f"simulated/{kb.object('tin').id}" not in rebuilt
    assert kb.verify() == []
    kb.set_simulated("carton", {**CARTON, "mass": 0.5})  # replaces the earlier one
    url = kb.url
    kb.close()
    for replay in (False, True):  # from the snapshots, and from a replay of the log
        with gx.KnowledgeBase.open(url, replay=replay) as again:
            assert again.simulated("carton") == {**CARTON, "mass": 0.5}
            assert again.simulated("can") == CAN_JSON and again.simulated("tin") is None
            assert again.verify() == []


def test_export_and_import_carry_the_counterparts(kb, tmp_path):
    root = export_pack(kb, tmp_path / "pack")
    doc = yaml.safe_load((root / "pack.yaml").read_text())
    stored = {o["name"]: o.get("simulated") for o in doc["objects"]}
    assert stored == {"can": CAN_JSON, "carton": CARTON, "tin": None}
    with gx.KnowledgeBase.open(tmp_path / "imported.sqlite") as other:
        other.load_pack(root)
        assert other.simulated("can") == CAN_JSON and other.simulated("carton") == CARTON
        assert other.simulated("tin") is None
        assert [(d["task"], d["object"]) for d in other.demonstrations()] == [("pour", "can")]
        before = table_state(other)
        other.load_pack(root)  # idempotent: nothing new, no event
        assert table_state(other) == before
        assert other.verify() == []


def test_an_import_that_contradicts_a_counterpart_changes_nothing(kb, tmp_path):
    root = export_pack(kb, tmp_path / "pack")
    doc = yaml.safe_load((root / "pack.yaml").read_text())
    doc["objects"][0]["simulated"] = {**CAN_JSON, "size": [0.2, 0.2, 0.2]}
    (root / "pack.yaml").write_text(yaml.safe_dump(doc))
    before = table_state(kb)
    with pytest.raises(PackError, match="another simulated counterpart"):
        kb.load_pack(root)
    assert table_state(kb) == before
    doc["objects"][0]["simulated"] = {"size": [1]}  # no kind
    (root / "pack.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(PackError, match="'kind'"):
        kb.load_pack(root)
    assert table_state(kb) == before


@pytest.mark.parametrize(
    ("spec", "error", "message"),
    [
        (5, ValidationError, "a mapping"),
        ("box", ValidationError, "a mapping"),
        ({"size": [0.1, 0.1, 0.1]}, ValidationError, "'kind'"),
        ({"kind": "  "}, ValidationError, "'kind'"),
        ({"kind": "box", "size": [float("nan")]}, ValidationError, "not JSON"),
        ({"kind": "box", "path": object()}, ValidationError, "not JSON"),
        ({"kind": "box", 3: "int key"}, ValidationError, "'kind'|not JSON"),
        ({"kind": "mesh", "path": "x" * 70_000}, ValidationError, "at most 65536"),
    ],
)
def test_bad_counterparts_are_refused_and_leave_the_kb_unchanged(kb, can, spec, error, message):
    before = table_state(kb)
    with pytest.raises(error, match=message):
        kb.set_simulated("tin", spec)
    with pytest.raises(error, match=message):
        kb.observe(can, "new object", simulated=spec)
    assert table_state(kb) == before
    assert kb.simulated("tin") is None and "new object" not in [o.name for o in kb.objects()]


def test_a_known_object_keeps_one_counterpart_across_views(kb, can, carton):
    before = table_state(kb)
    with pytest.raises(ValidationError, match="already has views of another simulated object"):
        kb.observe(can, "can", simulated={**CAN_JSON, "size": [0.1, 0.1, 0.1]})
    with pytest.raises(ValidationError, match="already has views of no simulated object"):
        kb.observe(carton, "tin", simulated=CARTON)
    with pytest.raises(UnknownObjectError, match="unknown object 'ghost'"):
        kb.set_simulated("ghost", CARTON)
    with pytest.raises(UnknownObjectError):
        kb.simulated("ghost")
    assert table_state(kb) == before
    record = kb.observe(can, "can", simulated=CAN)  # the same counterpart: another view
    assert record.n_views == 2 and kb.simulated("can") == CAN_JSON
    assert kb.verify() == []


def test_trials_filter_by_object_and_task(kb):
    ids = {
        key: kb.record_trial(FakeTrial(ok, task, name))
        for key, (ok, task, name) in {
            "can pour": (True, "pour", "can"),
            "carton pour": (False, "pour", "carton"),
            "can shake": (False, "shake", "can"),
            "can none": (True, None, "can"),
            "unknown object": (True, "pour", "ghost"),
        }.items()
    }
    can_ids = [ids["can pour"], ids["can shake"], ids["can none"]]
    record = kb.object("can")
    for ref in ("can", " can ", record, record.id):  # by name, record or id, as elsewhere
        assert [t["id"] for t in kb.trials(object=ref)] == can_ids
    assert [t["id"] for t in kb.trials(object="can", task="pour")] == [ids["can pour"]]
    assert [t["id"] for t in kb.trials(task="pour")] == [
        ids["can pour"], ids["carton pour"], ids["unknown object"]
    ]  # fmt: skip
    assert kb.trials(object="tin") == []
    assert {t["object_name"] for t in kb.trials(object="carton")} == {"carton"}
    with pytest.raises(UnknownObjectError, match="unknown object 'ghost'"):
        kb.trials(object="ghost")  # its trial names no known object
    with pytest.raises(ValidationError, match="named by an ObjectRecord"):
        kb.trials(object=2.5)
    # a record of another knowledge base
    with gx.KnowledgeBase.open(":memory:") as other, pytest.raises(UnknownObjectError):
        other.trials(object=record)
