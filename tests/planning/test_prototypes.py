"""Prototype dictionary (eq. 6-7 parts, the CRP-style assignment, the Dirichlet usage posterior)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml

import gxprob.knowledge.planning as kb_planning
from gxprob.errors import CloudError, FileFormatError, ValidationError
from gxprob.geometry.pointcloud import PointCloud
from gxprob.hand import DEFAULT_GRIPPER
from gxprob.models.prototypes import PrototypeDictionary, extract_part, part_region, similarity
from gxprob.sim.jobs import ObjectSpec
from gxprob.sim.ycb import PLANNER_EVALUATION as EXECUTION_YCB
from tests.conftest import ROOT
from tests.planning.conftest import box_view, cylinder_view, side_grasp


@pytest.fixture(scope="module")
def parts() -> list:
    """Six parts: three from cylinders (radii 2.5-3.5 cm), three from box faces."""
    out = []
    for r, h in ((0.025, 0.06), (0.03, 0.08), (0.035, 0.07)):
        out.append((extract_part(cylinder_view(r), side_grasp(h), DEFAULT_GRIPPER), side_grasp(h)))
    for s, h in (((0.05, 0.09, 0.15), 0.07), ((0.06, 0.1, 0.15), 0.08), ((0.05, 0.12, 0.14), 0.06)):
        T = side_grasp(h)
        out.append((extract_part(box_view(s), T, DEFAULT_GRIPPER), T))
    return out


def test_part_is_the_surface_in_the_hand_region_in_the_grasp_frame(cylinder) -> None:
    T = side_grasp(0.08)
    part = extract_part(cylinder, T, DEFAULT_GRIPPER, spacing=0.003)
    lo, hi = part_region(DEFAULT_GRIPPER)
    assert np.all(part.locations >= lo - 1e-9) and np.all(part.locations <= hi + 1e-9)
    # the front of the cylinder (x = r in the world) is 3 cm ahead of the palm: z = -0.03 in the hand
    assert part.locations[:, 2].min() == pytest.approx(-0.03, abs=0.002)


def test_similarity_is_one_for_itself_and_separates_shapes(parts) -> None:
    cyl, box = parts[1][0], parts[4][0]
    assert similarity(cyl, cyl) == pytest.approx(1.0, abs=1e-3)
    assert similarity(cyl, parts[0][0]) > similarity(cyl, box)


def test_update_groups_parts_and_one_at_a_time_equals_batch(parts) -> None:
    d = PrototypeDictionary(tau=0.5, gripper=DEFAULT_GRIPPER)
    z = [d.update(p, g) for p, g in parts]
    assert z[0] == 0 and len(d) >= 2 and len(d) < len(parts)
    assert set(z[:3]).isdisjoint(z[3:])  # cylinders and boxes never share a prototype
    batch = d.usage_from_assignments(z)
    torch.testing.assert_close(d.get().concentration, batch.concentration)
    assert d.n_parts == len(parts)
    # merging two halves gives the same usage totals as teaching all
    a = PrototypeDictionary.from_parts(
        [p for p, _ in parts[:3]], [g for _, g in parts[:3]], gripper=DEFAULT_GRIPPER
    )
    b = PrototypeDictionary.from_parts(
        [p for p, _ in parts[3:]], [g for _, g in parts[3:]], gripper=DEFAULT_GRIPPER
    )
    m = a.merge(b)
    assert m.n_parts == len(parts) and len(m) == len(d)
    assert sorted(m.counts.tolist()) == sorted(d.counts.tolist())
    assert a.n_parts == 3  # merge is pure


def test_pyro_model_runs_and_conditions(parts) -> None:
    import pyro

    d = PrototypeDictionary.from_parts(
        [p for p, _ in parts], [g for _, g in parts], gripper=DEFAULT_GRIPPER
    )
    tr = pyro.poutine.trace(d.model).get_trace(torch.zeros(3, dtype=torch.long))
    assert tr.nodes["z"]["is_observed"] and tr.nodes["usage"]["value"].shape == (len(d),)


def test_save_load_round_trip(tmp_path, parts) -> None:
    d = PrototypeDictionary.from_parts(
        [p for p, _ in parts], [g for _, g in parts], gripper=DEFAULT_GRIPPER
    )
    d.save(tmp_path / "p")
    e = PrototypeDictionary.load(tmp_path / "p")
    assert len(e) == len(d) and e.counts.tolist() == d.counts.tolist()
    np.testing.assert_array_equal(e.parts[0].locations, d.parts[0].locations)
    np.testing.assert_array_equal(e.grasps, d.grasps)
    assert PrototypeDictionary.from_dict(d.to_dict()).counts.tolist() == d.counts.tolist()
    with pytest.raises(FileFormatError, match="make_prototypes"):
        PrototypeDictionary.load(tmp_path / "missing")


def test_metadata_round_trips_and_is_copied(tmp_path, parts) -> None:
    meta = {"training_objects": ["a", "b"], "settings": {"seed": 0}}
    d = PrototypeDictionary.from_parts(
        [p for p, _ in parts[:2]], [g for _, g in parts[:2]], gripper=DEFAULT_GRIPPER
    )
    d.metadata = meta
    assert PrototypeDictionary.load(d.save(tmp_path / "p")).metadata == meta
    c = d.copy()
    c.metadata["training_objects"].append("c")
    assert d.metadata["training_objects"] == ["a", "b"]  # a copy owns its metadata
    with pytest.raises(ValidationError, match="metadata"):
        PrototypeDictionary(metadata=["a"], gripper=DEFAULT_GRIPPER)


def test_builtin_dictionary_loads() -> None:
    d = PrototypeDictionary.builtin()
    assert len(d) >= 2 and d.n_parts >= len(d)
    assert kb_planning.builtin_dictionary().counts.tolist() == d.counts.tolist()  # the default


def test_builtin_dictionary_is_learned_on_primitives_and_ycb_objects_apart_from_the_tests() -> None:
    """Its training objects (recorded by scripts/make_prototypes.py) include YCB objects and
    primitives, and none is an object that test_sim_execution executes plans on."""
    meta = PrototypeDictionary.builtin().metadata
    trained = set(meta["training_objects"])
    tried = {o["name"] for o in meta["objects"]}
    assert trained <= tried
    assert any(n.startswith("Ycb") for n in trained)
    assert any(o["kind"] in ("box", "cylinder") and o["parts"] > 0 for o in meta["objects"])
    assert tried.isdisjoint(EXECUTION_YCB), tried & set(EXECUTION_YCB)
    assert set(meta["excluded_evaluation_objects"]) >= set(EXECUTION_YCB)
    # nor is a primitive one of the paper2014 pack's (within 5 mm on every extent; a cylinder's
    # radius and height, both files in the terms of pack format 2)
    pack = yaml.safe_load((ROOT / "kb" / "paper2014" / "pack.yaml").read_text())["objects"]
    for o in meta["objects"]:
        for p in pack:
            if o["kind"] == p["shape"]["kind"]:
                ours, theirs = (ObjectSpec.from_shape(s).size for s in (o, p["shape"]))
                gap = np.abs(np.subtract(ours, theirs)).max()
                assert gap > 0.005, (o["name"], p["name"])
    # every part the dictionary counts came from a successful simulated trial
    assert sum(o["parts"] for o in meta["objects"]) == meta["parts_taught"]
    assert meta["parts_taught"] <= meta["successes"] <= meta["trials"]
    assert PrototypeDictionary.builtin().n_parts <= meta["parts_taught"]


def test_bad_input() -> None:
    with pytest.raises(ValidationError, match="empty"):
        PrototypeDictionary(gripper=DEFAULT_GRIPPER).get()
    with pytest.raises(ValidationError, match="tau"):
        PrototypeDictionary(tau=1.5, gripper=DEFAULT_GRIPPER)
    far = side_grasp(0.08, x=0.5)
    with pytest.raises(CloudError, match="between the fingers"):
        extract_part(cylinder_view(), far, DEFAULT_GRIPPER)
    with pytest.raises(CloudError, match="normals"):
        extract_part(PointCloud(np.zeros((30, 3))), side_grasp(0.0), DEFAULT_GRIPPER)
