"""Fuzzing the rest of KnowledgeBase's public methods: queries, plan, trials, simulated, packs.

The conventions of :mod:`tests.knowledge.test_fuzz` hold: every call ends in a result or a
:class:`GxprobError`, a refused call leaves the knowledge base as it was (row counts, log head,
snapshots), ``verify()`` is clean at the end, and each test's inputs count towards the run's total.
"""

from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import gxprob as gx
from gxprob.knowledge.export import export_pack
from tests.knowledge.test_fuzz import (
    ANY,
    GRASPS,
    NAMES,
    OBJECTS,
    TASKS,
    Tally,
    attempt,
    finish,
    fuzz_settings,
    fuzzed_kb,
    poses,
)

#: Odd values for any argument: ints (huge, negative), floats (NaN, inf), text, containers, None.
ODD = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.sampled_from([0, -1, 1, 2, 3, 10**9, -(2**63), 2**63, np.int64(2), np.float32(1.5)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.sampled_from(["pour", "can", "teach", "observe", "trial", "rule", "pose", ""]),
    st.lists(st.sampled_from(["rule", "pose", "object", 1, None]), max_size=3),
    ANY,
)
INDEX = st.one_of(st.integers(-4, 4), ODD)


def mutated(valid: dict, odd: dict, most: int = 2):
    """A valid call's arguments with up to ``most`` of them drawn from ``odd`` instead."""
    return st.lists(st.sampled_from(sorted(odd)), max_size=most, unique=True).flatmap(
        lambda names: st.fixed_dictionaries(
            {k: odd[k] if k in names else st.just(v) for k, v in valid.items()}
        )
    )


@pytest.fixture
def kb(tmp_path, can, carton):
    """The fuzzed knowledge base of test_fuzz (:func:`fuzzed_kb`)."""
    with fuzzed_kb(tmp_path / "fuzz.sqlite", can, carton) as kb:
        yield kb


def _queries(kb: gx.KnowledgeBase) -> dict:
    return {
        "history": lambda o, t, a, b: kb.history(kind=a, limit=b),
        "trials": lambda o, t, a, b: kb.trials(task=t, object=o),
        "demonstrations": lambda o, t, a, b: kb.demonstrations(t, current=a),
        "suggest": lambda o, t, a, b: kb.suggest(b, task=t, kinds=a),
        "explain": lambda o, t, a, b: kb.explain(o, t, plan=False, k=b),
        "affords": lambda o, t, a, b: kb.affords(o, t),
        "task_constraint": lambda o, t, a, b: kb.task_constraint(t),
        "infer_fraction": lambda o, t, a, b: kb.infer_fraction(o, t),
        "object": lambda o, t, a, b: kb.object(o),
        "view": lambda o, t, a, b: kb.view(o, b),
        "simulated": lambda o, t, a, b: kb.simulated(o),
        "predict_affordance": lambda o, t, a, b: kb.predict_affordance(a, t),
        "prototypes": lambda o, t, a, b: kb.prototypes(),
        "tasks": lambda o, t, a, b: kb.tasks(),
    }


def test_fuzz_queries_arguments(kb, pytestconfig):
    tally = Tally()
    queries = _queries(kb)

    @fuzz_settings(2000)
    @given(
        query=st.sampled_from(sorted(queries)),
        obj=st.one_of(OBJECTS, ODD),
        task=st.one_of(TASKS, ODD),
        a=st.one_of(ODD, st.dictionaries(st.sampled_from(["elongation", "x"]), ODD, max_size=2)),
        b=INDEX,
    )
    def run(query, obj, task, a, b):
        out = attempt(kb, tally, lambda: queries[query](obj, task, a, b))
        if query == "affords" and out is not None:
            assert 0.0 <= out.probability <= 1.0
        if query == "infer_fraction" and out is not None:
            assert 0.0 <= out <= 1.0

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: query arguments", tally, t0)


def test_fuzz_plan_and_decompose(kb, pytestconfig):
    """A cheap valid plan (48 proposals, the can's one view) with one or two arguments made odd."""
    tally = Tally()
    valid = {"obj": "can", "task": "pour", "k": 2, "seed": 0, "proposals": 48, "options": {}}
    odd = {
        "obj": st.one_of(st.sampled_from(["carton", 1, 2]), OBJECTS),
        "task": st.one_of(st.sampled_from([None, "shake"]), TASKS, ODD),
        "k": st.one_of(st.integers(-2, 6), ODD),
        "seed": st.one_of(st.integers(-3, 2**40), ODD),
        "proposals": st.one_of(st.integers(-1, 64), ODD.filter(lambda v: not _big(v))),
        "options": st.dictionaries(
            st.sampled_from(["explore", "temperature", "nonsense", "width", "view"]),
            ODD,
            min_size=1,
            max_size=2,
        ),
    }

    @fuzz_settings(60)
    @given(
        changed=st.lists(st.sampled_from(sorted(odd)), max_size=2, unique=True),
        data=st.data(),
        what=st.sampled_from(["plan"] * 5 + ["decompose"]),
    )
    def run(changed, data, what):
        args = dict(valid, **{name: data.draw(odd[name], label=name) for name in changed})
        options = args.pop("options")
        if what == "decompose":
            attempt(kb, tally, lambda: kb.decompose(args["obj"], **options))
            return
        out = attempt(kb, tally, lambda: kb.plan(**{"obj": args.pop("obj")}, **args, **options))
        if out is not None:
            assert np.isfinite(out.poses).all() and len(out) <= max(int(args["k"]), 1)

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: plan and decompose", tally, t0)


def _big(value) -> bool:
    """Proposal counts that would make a plan slow (not an error: a big ask)."""
    try:
        return float(value) > 64
    except (TypeError, ValueError, OverflowError):
        return False


@dataclasses.dataclass
class FakeResult:
    """A trial-result look-alike with any fields (record_trial takes duck-typed results)."""

    success: object
    task: object
    fields: dict

    def to_dict(self):
        return self.fields


@st.composite
def trial_results(draw):
    from gxprob.sim.result import TrialResult

    grasp = draw(st.one_of(poses(), GRASPS))
    kind = draw(st.sampled_from(["real", "real", "real", "fake"]))
    fields = {
        "success": draw(st.one_of(st.booleans(), ODD)),
        "stage": draw(st.one_of(st.sampled_from(["done", "lift", "hold", "error"]), ODD)),
        "task": draw(st.one_of(st.sampled_from(["pour", None]), TASKS, ODD)),
        "object_name": draw(st.one_of(st.sampled_from(["can", "carton", None]), OBJECTS, ODD)),
        "seed": draw(st.one_of(st.integers(0, 5), ODD)),
        "grasp": grasp,
        "width": draw(st.one_of(st.floats(0, 0.1), ODD)),
        "lift_height": draw(st.one_of(st.none(), st.floats(allow_nan=True))),
        "info": draw(st.one_of(st.just({}), st.dictionaries(st.text(max_size=12), ANY))),
    }
    if kind == "fake":
        return FakeResult(fields["success"], fields["task"], draw(st.one_of(ANY, st.just(fields))))
    if draw(st.booleans()) and np.shape(grasp) == (4, 4):
        fields["grasp"] = tuple(map(tuple, np.asarray(grasp, dtype=float)))
    try:
        return TrialResult(**fields)
    except (TypeError, ValueError) as exc:  # the dataclass's own checks; not the KB's call
        return FakeResult(fields["success"], fields["task"], {"error": str(exc)})


SPECS = st.one_of(
    st.fixed_dictionaries(
        {"kind": st.one_of(st.sampled_from(["box", "cylinder", "mesh", "ycb"]), ODD)},
        optional={
            "size": st.one_of(st.lists(st.floats(allow_nan=True), max_size=4), ODD),
            "mass": ODD,
            "path": st.one_of(st.text(max_size=20), ODD),
        },
    ),
    ANY,
    ODD,
)


def test_fuzz_record_trial_and_set_simulated(kb, pytestconfig):
    tally = Tally()

    @fuzz_settings(700)
    @given(
        what=st.sampled_from(["trial", "trial", "simulated"]),
        result=trial_results(),
        obj=st.one_of(st.sampled_from(["can", "carton"]), OBJECTS),
        spec=SPECS,
    )
    def run(what, result, obj, spec):
        if what == "trial":
            trial_id = attempt(kb, tally, lambda: kb.record_trial(result))
            if trial_id is not None:
                assert any(t["id"] == trial_id for t in kb.trials())
            return
        if attempt(kb, tally, lambda: kb.set_simulated(obj, spec)) is not None:
            pytest.fail("set_simulated returns None")
        if tally.outcomes["accepted"] and isinstance(spec, dict):
            stored = attempt(kb, tally, lambda: kb.simulated(obj))
            assert stored is None or isinstance(stored, dict)

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: record_trial + set_simulated", tally, t0)


def test_fuzz_export_and_import_packs(kb, tmp_path, pytestconfig):
    """Export under odd names and folders, import the result into a fresh knowledge base."""
    tally, counter = Tally(), itertools.count()
    (tmp_path / "a file").write_text("x")

    @fuzz_settings(25)
    @given(
        name=st.one_of(st.just("fuzzpack"), NAMES, ODD),
        folder=st.sampled_from(["new", "new", "a file", "", "nested/deeper", "\x00bad", 5, None]),
        scenario=st.sampled_from([None, None, "default", "nope", 3]),
    )
    def run(name, folder, scenario):
        i = next(counter)
        target = tmp_path / f"{folder}-{i}" if folder in ("new", "nested/deeper") else folder
        if isinstance(target, str) and target and "\x00" not in target:
            target = tmp_path / target
        pack = attempt(kb, tally, lambda: export_pack(kb, target, name))
        if pack is None:
            return
        with gx.KnowledgeBase.open() as fresh:
            counts = attempt(fresh, tally, lambda: fresh.load_pack(pack, scenario=scenario))
            if counts is not None:
                assert {o.name for o in fresh.objects()} == {o.name for o in kb.objects()}
                assert fresh.verify() == []

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: export + import packs", tally, t0)
