"""Fuzzing the value types and the simulator: PointCloud, Demonstration, Scene and its camera.

No knowledge base is involved, so the check is the plain one: every call ends in a result or a
:class:`GxprobError` (whose message says what was wrong). The last test checks the run's total
of fuzzed inputs (issue 18: at least 10,000 per CI run).
"""

from __future__ import annotations

import inspect
import itertools
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import gxprob as gx
from gxprob.errors import GxprobError
from gxprob.geometry.camera import Intrinsics
from tests.knowledge._support import fuzz_inputs
from tests.knowledge.test_fuzz import GRASPS, NAMES, TASKS, Tally, finish, fuzz_settings, poses
from tests.knowledge.test_fuzz import raw_points as raw_points_strategy
from tests.knowledge.test_fuzz_api import ODD, mutated

#: A cheap camera (80 x 60 pixels) for the scene's captures.
SMALL = Intrinsics(80, 60, 70.0, 70.0, 40.0, 30.0)
#: The issue's floor: fuzzed inputs of one full run of the fuzz modules.
MIN_INPUTS = 10_000
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0))


def typed(tally: Tally, call):
    """Run ``call``: a result or a GxprobError with a message; anything else fails the test."""
    try:
        out = call()
    except GxprobError as exc:
        tally.outcomes[type(exc).__name__] += 1
        assert len(str(exc)) > 15, "an error message should say what was wrong"
        return None
    tally.outcomes["accepted"] += 1
    return out


def test_fuzz_point_cloud_methods(can, pytestconfig):
    tally = Tally()
    cloud = can.voxel_down_sample(0.01)
    methods = {
        "numpy": lambda a, b, c: gx.PointCloud.from_numpy(a, normals=b, viewpoint=c),
        "transformed": lambda a, b, c: cloud.transformed(a),
        "select": lambda a, b, c: cloud.select(a),
        "voxel": lambda a, b, c: cloud.voxel_down_sample(c),
        "normals": lambda a, b, c: cloud.estimate_normals(c, b, viewpoint=a),
        "orient": lambda a, b, c: cloud.estimate_normals(0.02, orient=b, viewpoint=c),
        "require": lambda a, b, c: cloud.require(b, c),
        "bytes": lambda a, b, c: gx.PointCloud.from_bytes(a),
    }
    arrays = st.one_of(
        raw_points_strategy(),
        poses(),
        hnp.arrays(np.int64, st.integers(0, 5), elements=st.integers(-(2**40), 2**40)),
        hnp.arrays(np.bool_, st.sampled_from([len(cloud), 3, 0])),
        st.binary(max_size=64),
        ODD,
    )

    @fuzz_settings(3000)
    @given(
        method=st.sampled_from(sorted(methods)),
        a=arrays,
        b=st.one_of(ODD, arrays),
        c=st.one_of(FLOATS, ODD, st.sampled_from([(0.8, 0.0, 0.2), (np.nan, 0, 0), 0.005])),
    )
    def run(method, a, b, c):
        out = typed(tally, lambda: methods[method](a, b, c))
        if isinstance(out, gx.PointCloud):
            assert np.isfinite(out.points).all()

    t0 = time.perf_counter()
    run()
    finish(pytestconfig, "fuzz: PointCloud methods", tally, t0)


def test_fuzz_point_cloud_from_depth(pytestconfig):
    tally = Tally()
    sizes = st.one_of(st.integers(1, 12), ODD)
    focal = st.one_of(st.floats(1.0, 600.0), FLOATS, ODD)

    depth = np.full((8, 10), 1000, dtype=np.uint16)
    depth[0, 0] = 0
    valid = {
        "intrinsics": (10, 8, 9.0, 9.0, 5.0, 4.0),
        "depth": depth,
        "extrinsics": None,
        "depth_scale": 1000.0,
        "max_depth": None,
        "mask": None,
    }
    odd = {
        "intrinsics": st.tuples(sizes, sizes, focal, focal, focal, focal),
        "depth": st.one_of(
            hnp.arrays(
                st.sampled_from([np.uint16, np.float32, np.float64, np.int32]),
                hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=12),
            ),
            ODD,
        ),
        "extrinsics": st.one_of(poses(), ODD),
        "depth_scale": st.one_of(FLOATS, ODD),
        "max_depth": st.one_of(FLOATS, ODD),
        "mask": st.one_of(hnp.arrays(np.bool_, st.sampled_from([(8, 10), (8, 8), (80,)])), ODD),
    }

    @fuzz_settings(1500)
    @given(args=mutated(valid, odd))
    def run(args):
        def call():
            camera = Intrinsics(*args["intrinsics"])
            return gx.PointCloud.from_depth(
                args["depth"],
                camera,
                args["extrinsics"],
                args["depth_scale"],
                args["max_depth"],
                mask=args["mask"],
            )

        out = typed(tally, call)
        if out is not None:
            assert np.isfinite(out.points).all()

    t0 = time.perf_counter()
    run()
    finish(pytestconfig, "fuzz: PointCloud.from_depth", tally, t0)


def test_fuzz_demonstration_construction(pytestconfig):
    tally = Tally()

    valid = {
        "task": "pour",
        "object": "can",
        "grasp": 0.5,
        "afforded": True,
        "source": None,
        "part": None,
    }
    odd = {
        "task": st.one_of(TASKS, ODD),
        "object": st.one_of(st.sampled_from(["can", 1]), NAMES, ODD),
        "grasp": st.one_of(GRASPS, ODD),
        "afforded": st.one_of(st.booleans(), ODD),
        "source": st.one_of(NAMES, ODD),
        "part": ODD,
    }

    @fuzz_settings(3000)
    @given(args=mutated(valid, odd, most=3))
    def run(args):
        out = typed(tally, lambda: gx.Demonstration(**args))
        if out is not None:
            assert isinstance(out.task, str) and out.task.strip()
            assert out.fraction is None or 0.0 <= out.fraction <= 1.0

    t0 = time.perf_counter()
    run()
    finish(pytestconfig, "fuzz: Demonstration()", tally, t0)


SIZE = st.one_of(st.floats(0.005, 0.3), FLOATS, ODD)
VECTOR = st.one_of(
    st.none(),
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    st.lists(FLOATS, min_size=0, max_size=5),
    ODD,
)


@pytest.fixture(scope="module")
def scene():
    from gxprob.sim import Scene

    with Scene(seed=0, table=True) as scene:
        yield scene


def test_fuzz_scene_bodies_and_camera(scene, tmp_path, pytestconfig):
    """Real PyBullet: bodies of odd sizes and poses, odd meshes, URDFs and camera requests."""
    from gxprob.sim.camera import Camera

    tally, counter = Tally(), itertools.count()
    (tmp_path / "junk.obj").write_text("v 0 0 0\nf 1 1 1\n")
    (tmp_path / "junk.urdf").write_text("<robot name='x'><link name='a'/></robot>\n<oops")
    files = st.sampled_from(
        [
            str(tmp_path / "junk.obj"),
            str(tmp_path / "junk.urdf"),
            str(tmp_path / "none.obj"),
            str(tmp_path),
            "",
            "\x00",
            3,
            None,
        ]
    )
    quats = st.one_of(st.none(), st.lists(FLOATS, min_size=4, max_size=4), VECTOR)
    adders = {
        "box": lambda s, p, q, m, n: scene.add_box((s, 0.05, 0.02), position=p, mass=m, name=n),
        "box3": lambda s, p, q, m, n: scene.add_box((s, s, s), position=p, orientation=q, name=n),
        "cylinder": lambda s, p, q, m, n: scene.add_cylinder(
            s, s, position=p, orientation=q, mass=m, name=n
        ),
        "mesh": lambda s, p, q, m, n: scene.add_mesh(m, s, position=p, name=n),
        "urdf": lambda s, p, q, m, n: scene.add_urdf(m, s, position=p, name=n),
        "capture": lambda s, p, q, m, n: Camera(scene, SMALL, near=s, far=m).capture(n, seed=0),
        "pose": lambda s, p, q, m, n: scene.pose(m),
        "body": lambda s, p, q, m, n: scene.body(n),
    }

    valid = {"size": 0.05, "position": None, "orientation": None, "extra": None, "name": "fuzz"}
    odd = {
        "size": SIZE,
        "position": VECTOR,
        "orientation": quats,
        "extra": st.one_of(st.floats(0.01, 2.0), files, ODD),
        "name": st.one_of(st.none(), NAMES, ODD),
    }
    extras = {
        "mesh": str(tmp_path / "junk.obj"),
        "urdf": str(tmp_path / "junk.urdf"),
        "capture": 3.0,
        "pose": 0,
    }

    @fuzz_settings(300)
    @given(what=st.sampled_from(sorted(adders)), args=mutated(valid, odd))
    def run(what, args):
        if args["extra"] is None:
            args["extra"] = extras.get(what)
        if args["name"] == "fuzz":
            args["name"] = f"fuzz {next(counter)}" if what != "capture" else None
        typed(tally, lambda: adders[what](*args.values()))

    t0 = time.perf_counter()
    run()
    finish(pytestconfig, "fuzz: Scene bodies + camera", tally, t0)


def test_fuzz_scene_trials(pytestconfig):
    """A few trials with odd grasps and tasks (each steps the simulation: kept few)."""
    from gxprob.sim import Scene

    tally = Tally()
    with Scene(seed=0, table=True) as scene:
        scene.add_cylinder(0.033, 0.12, name="can")
        base = np.eye(4)
        base[:3, 3] = (0.0, 0.0, 0.06)

        @fuzz_settings(25)
        @given(
            grasp=st.one_of(poses(), GRASPS, st.just(base)),
            task=st.one_of(st.sampled_from([None, "pour", "shake"]), TASKS, ODD),
            target=st.one_of(st.sampled_from([None, "can", "ghost"]), ODD),
            seed=st.one_of(st.none(), st.integers(0, 3), ODD),
        )
        def run(grasp, task, target, seed):
            out = typed(tally, lambda: scene.trial(grasp, task, target=target, seed=seed))
            if out is not None:
                assert isinstance(out.success, bool)

        t0 = time.perf_counter()
        run()
    finish(pytestconfig, "fuzz: Scene.trial", tally, t0)


def _fuzz_tests() -> set[str]:
    """Names of the fuzz tests of the fuzz modules (what a full run comprises)."""
    from tests.knowledge import test_fuzz, test_fuzz_api, test_fuzz_cli

    return {
        name
        for module in (test_fuzz, test_fuzz_api, test_fuzz_cli, inspect.getmodule(_fuzz_tests))
        for name, _ in inspect.getmembers(module, inspect.isfunction)
        if name.startswith("test_fuzz_")
    }


def test_fuzz_inputs_total(request, pytestconfig):
    """A run of every fuzz test tries at least 10,000 inputs (skipped when some were deselected)."""
    items = request.session.items
    mine = items.index(request.node)
    selected = {item.originalname for item in items}
    missing = _fuzz_tests() - selected
    if missing:
        pytest.skip(f"not every fuzz test was selected (missing {sorted(missing)})")
    later = [
        item.nodeid for item in items[mine + 1 :] if item.originalname.startswith("test_fuzz_")
    ]
    if later:
        pytest.skip(f"fuzz tests run after the total: {later}")
    counts = fuzz_inputs(pytestconfig)
    total = sum(counts.values())
    assert total >= MIN_INPUTS, f"only {total} fuzzed inputs: {counts}"
