"""The evaluation harness (gxprob.evaluation, ``gxprob evaluate``): Wilson intervals against scipy,
the failure categories, object sets and their bad input, and an end-to-end run on 3 objects that
is killed mid-way and resumed to the rows of an uninterrupted run."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gxprob.errors import ValidationError
from gxprob.evaluation import CATEGORIES, evaluate, read_rows, resolve, wilson
from gxprob.evaluation.jobs import Conditions, category_of

ROOT = Path(__file__).resolve().parents[2]
CLI = "import sys; from gxprob.cli import main; sys.exit(main(sys.argv[1:]))"


def test_wilson_equals_scipy_and_a_hand_value():
    from scipy.stats import binomtest

    for k, n in ((0, 5), (7, 8), (30, 40), (199, 200)):
        ci = binomtest(k, n).proportion_ci(method="wilson")
        assert wilson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
    # by hand, k = 7, n = 8: p = 0.875, z^2 = 3.8415; centre (0.875 + 0.2401) / 1.4802 = 0.7533,
    # half-width 1.96 sqrt(0.01367 + 0.01501) / 1.4802 = 0.2242
    assert wilson(7, 8) == pytest.approx((0.5291, 0.9776), abs=1e-4)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_categories_follow_the_trial_stage():
    assert category_of("planner", "planning", False) == "no plan"
    assert category_of("planner", "collision", False) == "collision on approach"
    assert category_of("planner", "approach", False) == "collision on approach"
    assert category_of("planner", "close", False) == "no closure"
    assert category_of("planner", "lift", False) == "slip in lift"
    assert category_of("planner", "pour", False) == "slip or drop in the task motion"
    assert category_of("decomposition", "hold", False) == "drop in hold"
    assert category_of("planner", "done", True, off_region=True) == "fraction off the task's region"
    assert category_of("planner", "done", True) == "success"
    assert set(CATEGORIES) >= {category_of("planner", s, False) for s in ("x", "close", "lift")}


def test_object_sets_and_their_bad_input(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    (meshes / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")  # vertices, no triangles
    (meshes / "broken.urdf").write_text("<robot><link name='a'>")  # not XML that loads
    (meshes / "notes.txt").write_text("not an object")
    found = resolve(
        ["procedural:3-4", "procedural:499-500", "nothing", f"folder:{empty}", str(meshes)]
    )
    by = {o.name: o for o in found}
    assert [o.name for o in found if not o.skip] == ["procedural 003", "procedural 004", "broken"]
    assert "kept out" in by["procedural:499-500"].skip
    assert "unknown object set" in by["nothing"].skip
    assert "holds no .obj" in by[f"folder:{empty}"].skip
    assert "no triangles" in by["flat"].skip


def test_bad_arguments_are_typed_errors(tmp_path):
    for kwargs, match in (
        ({"kind": "grasping"}, "kind of"),
        ({"kind": "planner", "tasks": ("juggle",)}, "subset of"),
        ({"kind": "planner", "seeds": 0}, "seeds must be"),
        ({"kind": "decomposition", "workers": True}, "workers must be"),
        ({"kind": "decomposition", "objects": "pack"}, "list of object-set names"),
        ({"kind": "planner", "tasks": ("pour", "pour")}, "each once"),
        ({"kind": "planner", "timeout": 0}, "timeout"),
        ({"kind": "planner", "noise": 0.003}, "GraspNoise"),
    ):
        kind = kwargs.pop("kind")
        objects = kwargs.pop("objects", ["pack"])
        with pytest.raises(ValidationError, match=match):
            evaluate(kind, objects, tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()
    for bad in ({"depth_noise": -1.0}, {"depth_noise": "x"}, {"elevation": 90.0}):
        with pytest.raises(ValidationError):
            Conditions(**bad)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "run.json").write_text("{not json")
    with pytest.raises(ValidationError, match="not a run's settings"):
        evaluate("planner", ["pack"], tmp_path / "junk")


def test_a_bad_object_is_reported_skipped_and_the_run_goes_on(tmp_path):
    folder = tmp_path / "objects"
    folder.mkdir()
    (folder / "broken.urdf").write_text("<robot><link name='a'>")
    summary, rows = evaluate(
        "decomposition", ["procedural:0", str(folder), "nothing"], tmp_path / "run",
        workers=1, backend="local", figures=False,
    )  # fmt: skip
    assert summary.overall.n == 1 and summary.planned.n == 1  # the one good object ran
    assert set(summary.skipped) == {"broken", "nothing"}
    assert "PyBullet could not load" in summary.skipped["broken"]
    assert (tmp_path / "run" / "results.csv").read_text().count("\n") == 1 + len(rows)


def _cli(args: list[str], stdout: int = subprocess.DEVNULL) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "COLUMNS": "200"}
    return subprocess.Popen(
        [sys.executable, "-c", CLI, "evaluate", *args], cwd=ROOT, env=env,
        stdout=stdout, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path):
    """3 procedural objects x 2 seeds through the CLI, killed (SIGKILL to the process group, its workers
    included) once rows are being written, then run again: every job exactly once, each with the
    outcome of the uninterrupted run."""
    objects = ["--objects", "procedural:0-2", "--seeds", "2"]
    whole = evaluate(
        "decomposition", ["procedural:0-2"], tmp_path / "whole", seeds=2, workers=2,
        figures=False,
    )[1]  # fmt: skip
    keep = {"procedural 000", "procedural 001", "procedural 002"}
    args = [*objects, "--out", str(tmp_path / "cut"), "--workers", "1"]
    child = _cli(["decomposition", *args])
    rows_path = tmp_path / "cut" / "rows.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(read_rows(rows_path)) < 2:
        assert child.poll() is None, child.communicate()[1].decode()
        time.sleep(0.2)
    os.killpg(child.pid, signal.SIGKILL)
    child.communicate(timeout=30)
    cut = read_rows(rows_path)
    assert 2 <= len(cut) < len(whole)  # killed mid-way
    again = _cli(["decomposition", *args])
    _, err = again.communicate(timeout=600)
    assert again.returncode == 0, err.decode()
    rows = read_rows(rows_path)
    keys = [(r["object"], r["seed"]) for r in rows]
    assert len(keys) == len(set(keys)) == len(whole)
    want = {(r["object"], r["seed"]): (r["category"], r["stage"]) for r in whole}
    assert {(r["object"], r["seed"]): (r["category"], r["stage"]) for r in rows} == want
    report = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert report["summary"]["overall"]["n"] == len(whole)
    assert (tmp_path / "cut" / "success_per_object.png").stat().st_size > 1000
    assert keep == {r["object"] for r in rows}
    # the same folder with other settings is refused, saying how to go on
    out = ["--out", str(tmp_path / "cut")]
    other = _cli(["decomposition", *objects[:-1], "3", *out], stdout=subprocess.PIPE)
    said = other.communicate(timeout=120)[0].decode()
    assert other.returncode == 2 and "other settings" in said and "--restart" in said


def test_sensing_conditions_move_the_cameras_by_hand():
    """Conditions.aim puts the planner's camera at the elevation asked (same distance to its
    target), rig_height the decomposition's cameras at ``0.65 tan(e)``; the depth noise scales
    the Kinect model's standard deviations."""
    from gxprob import sim
    from gxprob.geometry.camera import DepthNoise

    c = Conditions(depth_noise=2.0, elevation=50.0)
    assert c.rig_height() == pytest.approx(0.65 * math.tan(math.radians(50.0)), abs=1e-12)
    assert Conditions().rig_height() == 0.45
    base = DepthNoise()
    noise = c.camera_noise()
    assert (noise.sigma_a, noise.sigma_b, noise.sigma_c) == pytest.approx(
        (2 * base.sigma_a, 2 * base.sigma_b, 2 * base.sigma_c)
    )
    with sim.Scene(seed=0) as scene:
        before = scene.camera.position
        c.aim(scene)
        eye = scene.camera.position
        target = np.array([0.0, 0.0, scene.support_height + 0.06])
    d = eye - target
    assert math.degrees(math.atan2(d[2], math.hypot(d[0], d[1]))) == pytest.approx(50.0, abs=1e-9)
    assert np.linalg.norm(d) == pytest.approx(np.linalg.norm(before - target), abs=1e-9)
