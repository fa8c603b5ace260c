"""Issue 18's untyped and silently wrong calls that a typed error now refuses, each with nothing
written (the event log and the trials as they were)."""

from __future__ import annotations

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import ValidationError
from gxprob.hand import DEFAULT_GRIPPER


@pytest.fixture(scope="module")
def kb():
    base = gx.KnowledgeBase.open(":memory:")
    base.load_pack("paper2014")
    yield base
    base.close()


class _Result:
    """The record_trial() protocol with chosen fields."""

    def __init__(self, success=True, task="pour", data=None) -> None:
        self.success, self.task, self.object_name = success, task, "salt cylinder"
        self._data = {"success": success} if data is None else data

    def to_dict(self):
        return self._data


PLAN = ("salt cylinder", "pour")


def _deep(depth: int) -> dict:
    """``{"a": {"a": ... {"a": 1}}}`` nested ``depth`` deep (built without recursion)."""
    value: object = 1
    for _ in range(depth):
        value = {"a": value}
    return value  # type: ignore[return-value]


BOX = {"kind": "box", "size": [0.05, 0.06, 0.12]}
CALLS = {
    "seed -1": (lambda kb: kb.plan(*PLAN, seed=-1), "seed"),
    "seed None": (lambda kb: kb.plan(*PLAN, seed=None), "seed"),
    "seed text": (lambda kb: kb.plan(*PLAN, seed="a"), "seed"),
    "seed 1.5": (lambda kb: kb.plan(*PLAN, seed=1.5), "seed"),
    "seed True": (lambda kb: kb.plan(*PLAN, seed=True), "seed"),
    "unknown option": (lambda kb: kb.plan(*PLAN, bogus=1), "no option bogus"),
    "10**12 proposals": (lambda kb: kb.plan(*PLAN, proposals=10**12), "proposals must lie"),
    "history limit text": (lambda kb: kb.history(limit="x"), "limit"),
    "history limit -1": (lambda kb: kb.history(limit=-1), "limit"),
    "history kind 5": (lambda kb: kb.history(kind=5), "kind"),
    "demonstrations 5": (lambda kb: kb.demonstrations(5), "task"),
    "demonstrations current": (lambda kb: kb.demonstrations(current="no"), "current"),
    "trial as a list": (lambda kb: kb.record_trial(_Result(data=[1, 2])), "dict"),
    "success 'no'": (lambda kb: kb.record_trial(_Result(success="no")), "success"),
    "task 12345": (lambda kb: kb.record_trial(_Result(task=12345)), "task"),
    # nested payloads: refused before any recursive code meets them (issue 18: RecursionError)
    "trial 3000 deep": (
        lambda kb: kb.record_trial(_Result(data={"success": True, "info": _deep(3000)})),
        "more than 32 deep",
    ),
    "simulated 3000 deep": (
        lambda kb: kb.set_simulated("salt cylinder", {**BOX, "extra": _deep(3000)}),
        "more than 32 deep",
    ),
    "simulated with a number key": (
        lambda kb: kb.set_simulated("salt cylinder", {**BOX, "extra": {1: 2}}),
        "not text",
    ),
    "trial of 2 MB": (
        lambda kb: kb.record_trial(_Result(data={"success": True, "info": {"x": "y" * 2**21}})),
        "at most 1048576",
    ),
    "trial with NaN": (
        lambda kb: kb.record_trial(_Result(data={"success": True, "score": float("nan")})),
        "finite",
    ),
    "trial with an array": (
        lambda kb: kb.record_trial(_Result(data={"success": True, "pose": np.eye(4)})),
        "ndarray",
    ),
}


@pytest.mark.parametrize("name", sorted(CALLS))
def test_a_bad_argument_is_refused_and_nothing_is_written(kb, name) -> None:
    call, match = CALLS[name]
    events, trials = len(kb.history()), len(kb.trials())
    with pytest.raises(ValidationError, match=match):
        call(kb)
    assert len(kb.history()) == events and len(kb.trials()) == trials
    assert kb.verify() == []


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"path_or_url": "a\x00b.sqlite"}, "NUL"),
        ({"gripper": "big"}, "GripperSpec"),
        ({"attributes": []}, "at least one attribute"),
        ({"attributes": ["size", "size"]}, "each once"),
        ({"attributes": "size"}, "list of attribute names"),
    ],
)
def test_open_refuses_bad_settings_and_creates_nothing(tmp_path, kwargs, match) -> None:
    kwargs = {"path_or_url": tmp_path / "new.sqlite", **kwargs}
    with pytest.raises(ValidationError, match=match):
        gx.KnowledgeBase.open(**kwargs)
    assert (
        not (tmp_path / "new.sqlite").exists() or kwargs["path_or_url"] != tmp_path / "new.sqlite"
    )


def test_the_good_forms_still_work(kb) -> None:
    import numpy as np

    plans = kb.plan(*PLAN, k=1, seed=np.int64(3), proposals=64)
    assert len(plans) == 1
    assert kb.history(limit=0) == [] and len(kb.history(kind="label", limit=2)) <= 2
    with gx.KnowledgeBase.open(":memory:", gripper=DEFAULT_GRIPPER, attributes=["size"]) as small:
        assert [a.name for a in small._state.attributes] == ["size"]


def test_a_cloud_in_millimetres_is_refused_and_nothing_is_written(kb) -> None:
    from gxprob.errors import CloudError

    view = kb.view("salt cylinder")
    big = gx.PointCloud(view.points * 1000.0, viewpoint=np.asarray(view.viewpoint) * 1000.0)
    events, objects = len(kb.history()), len(kb.objects())
    with pytest.raises(CloudError, match="millimetres"):
        kb.observe(big, name="big")
    assert len(kb.history()) == events and len(kb.objects()) == objects
