"""Fuzzing the public API with hypothesis: hostile clouds, files, poses, names and packs.

Every call must succeed or raise a typed :class:`GxprobError`: any other exception (numpy, open3d,
SQLAlchemy, a warning turned into an error by ``filterwarnings = error``) fails the test, and so does
an example slower than its explicit deadline (no hang). A call that fails must leave the knowledge
base as it was: row counts, log head and snapshots. How many inputs each test tried, accepted and
refused is shown in pytest's terminal summary.

Examples are random on a developer's machine and fixed (``derandomize``) when ``CI=true``, so CI
does not flake while local runs keep exploring. Defects found outside the knowledge base's own
modules are listed in :data:`KNOWN_DEFECTS`, each with a strict-xfail reproducer at the end.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import math
import os
import pickle
import time
import traceback
from collections import Counter
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import gxprob as gx
from gxprob.errors import GxprobError
from gxprob.geometry import se3
from tests.knowledge._support import BACKENDS, fuzz_inputs, new_location, report, table_state

SQL_NASTY = [
    "x'); DROP TABLE gx_events; --",
    "Robert'); DROP TABLE gx_objects;--",
    '" OR 1=1 --',
    "' OR ''='",
    "%",
    "_%_",
    "\\",
    "'",
    "a\x00b",
    "\x00",
    "NULL",
    "名前のある物",
    "🍺 mug",
    "\u202eevil",
    "e\u0301",
    "𝔘𝔫𝔦𝔠𝔬𝔡𝔢",
    " padded ",
    "\t",
    "x" * 256,
    "y" * 257,
    "\ud800",
]

NAMES = st.one_of(
    st.sampled_from(SQL_NASTY),
    st.text(max_size=40),
    st.text(min_size=200, max_size=1200),
    st.text(alphabet=st.characters(codec="utf-8"), max_size=30),
    st.text(alphabet=st.characters(categories=["Cc", "Cf", "Zs", "Zl", "Zp", "Mn"]), max_size=8),
)


#: Per-example bound: an example slower than this fails the test (a hang would).
DEADLINE = timedelta(seconds=10)
CI = os.environ.get("CI", "").lower() == "true"

#: Defects the fuzzing finds in modules other than the store, while they await their fix, as
#: (exception type, module, function) of the innermost gxprob frame. A matching exception is
#: counted and must still leave the knowledge base unchanged; each has a strict-xfail reproducer
#: below, so fixing one makes its reproducer XPASS, which fails: then delete both entries.
KNOWN_DEFECTS: dict[str, tuple[str, str, str]] = {}

#: Defects the fuzzing found and that were fixed: each reproducer must now raise a GxprobError.
FORMER_DEFECTS = {
    "K1 grasp text": ("ValueError", "gxprob/knowledge/records.py", "_fraction_or_pose"),
    "K2 viewpoint text": ("ValueError", "gxprob/geometry/pointcloud.py", "__init__"),
    "K3 complex points": ("ComplexWarning", "gxprob/geometry/pointcloud.py", "_as_points"),
    "K4 npz shape bomb": ("MemoryError", "gxprob/geometry/cloud_io.py", "_from_npz"),
    "K5 negative PLY count": ("IndexError", "gxprob/geometry/cloud_io.py", "_check_ascii_rows"),
    "K6 NUL in pack path": ("ValueError", "gxprob/knowledge/packs.py", "_inside"),
    "K7 voxel key overflow": ("RuntimeWarning", "gxprob/geometry/segmentation.py", "_voxel_index"),
    "K8 pose overflow": ("RuntimeWarning", "gxprob/geometry/se3.py", "validate_pose"),
    "K9 plane of a line": ("RuntimeWarning", "gxprob/geometry/segmentation.py", "remove_plane"),
}


def known_defect(exc: BaseException) -> str | None:
    """The KNOWN_DEFECTS key ``exc`` matches, or None."""
    frames = [
        f
        for f in traceback.extract_tb(exc.__traceback__)
        if "/gxprob/" in f.filename and not f.name.startswith("<")  # skip comprehension frames
    ]
    if not frames:
        return None
    where = frames[-1]
    for key, (kind, module, function) in KNOWN_DEFECTS.items():
        if (
            any(c.__name__ == kind for c in type(exc).__mro__)
            and where.filename.endswith(module)
            and where.name == function
        ):
            return key
    return None


def fuzz_settings(max_examples: int) -> settings:
    return settings(
        max_examples=max_examples,
        deadline=DEADLINE,
        database=None,
        derandomize=CI,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


class Tally:
    """How many inputs a fuzz test tried, and what became of them."""

    def __init__(self) -> None:
        self.outcomes: Counter[str] = Counter()

    @property
    def tried(self) -> int:
        return sum(self.outcomes.values())

    def summary(self, elapsed: float) -> str:
        tried = self.tried
        refused = ", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.items()) if k != "accepted")
        return (
            f"{tried} inputs tried in {elapsed:.1f} s: {self.outcomes['accepted']} accepted; "
            f"refused with {refused or 'nothing'}"
        )


def finish(config: pytest.Config, key: str, tally: Tally, t0: float) -> None:
    """Report what became of a fuzz test's inputs and count them towards the run's total."""
    report(config, key, tally.summary(time.perf_counter() - t0))
    fuzz_inputs(config, key, tally.tried)


def attempt(kb: gx.KnowledgeBase, tally: Tally, call):
    """Run ``call``; a typed error must change nothing, anything else propagates (a failure)."""
    before = table_state(kb)
    try:
        out = call()
    except GxprobError as exc:
        tally.outcomes[type(exc).__name__] += 1
        assert len(str(exc)) > 15, "an error message should say what was wrong"
        assert table_state(kb) == before, f"a refused call changed the knowledge base: {exc}"
        return None
    except Exception as exc:
        defect = known_defect(exc)
        if defect is None:
            raise
        tally.outcomes[f"known defect {defect.split()[0]}"] += 1
        assert table_state(kb) == before, f"{defect} changed the knowledge base"
        return None
    tally.outcomes["accepted"] += 1
    return out


@contextlib.contextmanager
def fuzzed_kb(path, can, carton):
    """The fuzzed knowledge base at ``path``: two objects, a positive and a negative example."""
    with gx.KnowledgeBase.open(path) as kb:
        kb.observe(can, "can")
        kb.observe(carton, "carton")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
        kb.teach(gx.Demonstration(task="pour", object="carton", afforded=False))
        yield kb


@pytest.fixture
def kb(tmp_path, can, carton):
    with fuzzed_kb(tmp_path / "fuzz.sqlite", can, carton) as kb:
        yield kb


@pytest.fixture(params=BACKENDS)
def kb_on(request, tmp_path, can, carton):
    with gx.KnowledgeBase.open(new_location(request.param, tmp_path, request)) as kb:
        kb.observe(can, "can")
        kb.observe(carton, "carton")
        kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
        yield request.param, kb


# -- point clouds ---------------------------------------------------------------------------------
@st.composite
def mutated_clouds(draw, base: np.ndarray):
    """A real view, then hostile edits: NaN/inf rows, scaling, offsets, duplicates, collapse."""
    n = draw(st.integers(0, len(base)))
    pts = base[:n].copy()
    with np.errstate(all="ignore"):  # the edits overflow on purpose
        return _edit(draw, pts, n)


def _edit(draw, pts: np.ndarray, n: int) -> np.ndarray:
    edits = ["nan", "inf", "scale", "offset", "dup", "flat", "line", "outlier"]
    for edit in draw(st.lists(st.sampled_from(edits), max_size=3)):
        m = len(pts)
        if edit in ("nan", "inf") and m:
            row, col = draw(st.integers(0, m - 1)), draw(st.integers(0, 2))
            pts[row, col] = np.nan if edit == "nan" else -np.inf
        elif edit == "scale":
            pts = pts * 10.0 ** draw(st.integers(-320, 300))
        elif edit == "offset":
            pts = pts + draw(st.sampled_from([1e3, 1e9, 1e150, 1e300, -1e300]))
        elif edit == "dup" and m:
            head = pts[: draw(st.integers(1, min(m, 3)))]
            pts = np.repeat(head, draw(st.integers(1, 500)), axis=0)
        elif edit == "flat":
            pts[:, 2] = 0.0
        elif edit == "line":
            pts[:, 1:] = 0.0
        elif edit == "outlier" and m:
            pts[0] = draw(st.sampled_from([1e6, 1e300, -1e308]))
    dtype = draw(st.sampled_from([np.float64] * 4 + [np.float32, np.float16, np.int64]))
    return pts.astype(dtype)


def raw_points():
    return st.one_of(
        hnp.arrays(
            dtype=st.sampled_from([np.float64, np.float32, np.float16]),
            shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=40),
        ),
        hnp.arrays(
            dtype=st.sampled_from(
                [
                    np.int8,
                    np.int64,
                    np.uint8,
                    np.bool_,
                    np.complex128,
                    np.dtype("U5"),
                    np.dtype("datetime64[s]"),
                ]
            ),
            shape=st.tuples(st.integers(0, 60), st.sampled_from([3, 2, 4])),
        ),
        st.lists(st.lists(st.floats(), min_size=2, max_size=4), max_size=30),
        st.sampled_from(
            [None, "points", 3.0, {}, [[1, 2, 3], [4, 5]], [[None] * 3] * 12, b"\x00" * 36]
        ),
    )


def test_fuzz_point_clouds_through_observe(kb, can, pytestconfig):
    tally, counter = Tally(), itertools.count()
    base = can.points

    @fuzz_settings(150)
    @given(
        points=st.one_of(mutated_clouds(base), mutated_clouds(base), raw_points()),
        normals=st.sampled_from(["none"] * 4 + ["estimated", "zeros", "wrong shape", "nan"]),
        viewpoint=st.sampled_from(
            [can.viewpoint] * 4 + [None, (0.8, 0.0, 0.2), (np.nan, 0, 0), (0, 0), "x", (1e308,) * 3]
        ),
        segment=st.booleans(),
        name=st.one_of(st.just("fuzz object"), st.just("fuzz object"), NAMES),
    )
    def run(points, normals, viewpoint, segment, name):
        try:
            shape = np.shape(points)
        except ValueError:  # ragged lists: the cloud will refuse them
            shape = ()
        normal_arrays = {
            "none": None,
            "estimated": None if len(shape) != 2 else np.tile([0.0, 0.0, 1.0], (shape[0], 1)),
            "zeros": None if len(shape) != 2 else np.zeros(shape),
            "wrong shape": np.ones((3, 2)),
            "nan": None if len(shape) != 2 else np.full(shape, np.nan),
        }
        unique = f"{name} {next(counter)}" if name == "fuzz object" else name
        attempt(
            kb,
            tally,
            lambda: kb.observe(
                gx.PointCloud(points, normals=normal_arrays[normals], viewpoint=viewpoint),
                unique,
                segment=segment,
            ),
        )

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: point clouds -> observe", tally, t0)


@pytest.mark.timeout(300)
def test_ten_million_points_give_a_bounded_time_answer(kb, pytestconfig):
    """A dense 10M-point capture of a can (1 mm noise): observe answers within a minute."""
    rng = np.random.default_rng(0)
    n = 10_000_000
    angle = rng.uniform(0.0, 2.0 * math.pi, n)
    height = rng.uniform(0.0, 0.12, n)
    pts = np.c_[0.033 * np.cos(angle), 0.033 * np.sin(angle), height]
    pts += rng.normal(scale=0.001, size=pts.shape)
    del angle, height
    cloud = gx.PointCloud(pts, viewpoint=(0.8, 0.0, 0.2))
    del pts
    tally = Tally()
    t0 = time.perf_counter()
    record = attempt(kb, tally, lambda: kb.observe(cloud, "dense can"))
    elapsed = time.perf_counter() - t0
    assert elapsed < 60.0
    if record is not None:
        assert record.frame.extents[0] == pytest.approx(0.12, abs=0.01)
        assert kb.verify() == []
    report(
        pytestconfig,
        "fuzz: 10M-point cloud",
        f"{'observed' if record else 'refused'} in {elapsed:.1f} s",
    )


# -- files ----------------------------------------------------------------------------------------
def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


class _Boom:
    """Unpickling this would create the marker file: proof that code ran."""

    marker = ""

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _npy_header_only(shape) -> bytes:
    """An npz whose 'points' declares ``shape`` but holds no data (an allocation bomb)."""
    import zipfile

    buf = io.BytesIO()
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": shape}
    )
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("points.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:])
    return buf.getvalue()


def test_fuzz_cloud_files(kb, can, tmp_path, pytestconfig):
    marker = tmp_path / "pwned"
    _Boom.marker = str(marker)
    valid: list[bytes] = []
    for ext in (".ply", ".pcd", ".xyz", ".npz"):
        valid.append(can.to_file(tmp_path / f"valid{ext}").read_bytes())
        if ext in (".ply", ".pcd"):
            valid.append(can.to_file(tmp_path / f"ascii{ext}", ascii=True).read_bytes())
    special = [
        _npz(points=np.array([_Boom()] * 3, dtype=object)),
        pickle.dumps(_Boom()),
        _npy_header_only((10**11, 3)),
        _npy_header_only((10**7, 3)),
        _npz(points=np.zeros((5, 3)), extra=np.zeros(3)),
        b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        b"ply\nformat ascii 1.0\nelement vertex -5\nproperty float x\nend_header\n",
        b"ply\nformat ascii 1.0\nelement vertex 2\nproperty list uchar int x\nend_header\n1 2\n3 4\n",
        b"# .PCD v0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 99999999999\nHEIGHT 1\nPOINTS 99999999999\nDATA binary\n",
        b"nan nan nan\ninf 0 0\n1e400 0 0\n",
        b"\xef\xbb\xbfply\n",
    ]

    def flips(data: bytes, edits: list[tuple[int, int]]) -> bytes:
        out = bytearray(data)
        for pos, value in edits:
            if out:
                out[pos % len(out)] = value
        return bytes(out)

    content = st.one_of(
        st.binary(max_size=3000),
        st.tuples(st.sampled_from(valid), st.integers(0, 1 << 20)).map(
            lambda t: t[0][: t[1] % (len(t[0]) + 1)]
        ),
        st.tuples(
            st.sampled_from(valid),
            st.lists(
                st.tuples(st.integers(0, 1 << 30), st.integers(0, 255)), min_size=1, max_size=8
            ),
        ).map(lambda t: flips(*t)),
        st.sampled_from(special),
        st.sampled_from(valid),
    )
    tally, counter = Tally(), itertools.count()

    @fuzz_settings(200)
    @given(
        data=content,
        ext=st.sampled_from(
            [".ply", ".pcd", ".xyz", ".npz", ".PLY", ".txt", "", ".ply.bak", ".npy"]
        ),
    )
    def run(data, ext):
        path = tmp_path / f"fuzz-{next(counter)}{ext}"
        path.write_bytes(data)

        def read_and_observe():
            cloud = gx.PointCloud.from_file(path)
            if cloud.viewpoint is None and not cloud.has_normals:
                cloud = gx.PointCloud(cloud.points, viewpoint=(0.8, 0.0, 0.2))
            return kb.observe(cloud, path.name)

        attempt(kb, tally, read_and_observe)
        path.unlink()

    t0 = time.perf_counter()
    run()
    assert not marker.exists(), "a file executed code"
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: cloud files", tally, t0)


# -- poses, fractions, labels and queries ----------------------------------------------------------
@st.composite
def poses(draw):
    q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
    if np.linalg.norm(q) < 1e-3:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    T = se3.matrix_from_pos_quat(
        draw(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3)), q / np.linalg.norm(q)
    )
    edit = draw(
        st.sampled_from(
            ["none", "none", "perturb", "bottom row", "huge translation", "nan", "scale"]
        )
    )
    if edit == "perturb":
        T[:3, :3] += draw(st.floats(-1e-3, 1e-3))
    elif edit == "bottom row":
        T[3, :3] = 1.0
    elif edit == "huge translation":
        T[:3, 3] = draw(st.sampled_from([1e300, -1e308, 1e20]))
    elif edit == "nan":
        T[draw(st.integers(0, 3)), draw(st.integers(0, 3))] = np.nan
    elif edit == "scale":
        T[:3, :3] *= 2.0
    return T


GRASPS = st.one_of(
    st.floats(0.0, 1.0),
    poses(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-3, 3),
    st.booleans(),
    st.none(),
    poses(),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=5)),
    st.text(max_size=5),
    st.lists(st.floats(), max_size=16),
)
OBJECTS = st.one_of(
    st.sampled_from(["can", "carton", " can ", 1, 2]),
    st.sampled_from(["ghost", 999, -1, 0, True, None, 1.5, np.int64(1), b"can"]),
    NAMES,
)
TASKS = st.one_of(st.sampled_from(["pour", "shake", "store"]), NAMES)


def test_fuzz_teaching_and_queries(kb_on, pytestconfig):
    backend, kb = kb_on
    tally = Tally()
    queries = {
        "affords": lambda o, t: kb.affords(o, t),
        "task_constraint": lambda o, t: kb.task_constraint(t),
        "infer_fraction": lambda o, t: kb.infer_fraction(o, t),
        "object": lambda o, t: kb.object(o),
        "view": lambda o, t: kb.view(o, -1 if isinstance(t, str) else t),
        "demonstrations": lambda o, t: kb.demonstrations(t if isinstance(t, str) else None),
        "trials": lambda o, t: kb.trials(task=t if isinstance(t, str) else None),
        "history": lambda o, t: kb.history(kind=t if isinstance(t, str) else None, limit=3),
    }

    @fuzz_settings(150 if backend == "sqlite" else 60)
    @given(
        task=TASKS,
        obj=OBJECTS,
        grasp=GRASPS,
        afforded=st.one_of(
            st.booleans(), st.sampled_from([0, 1, None, "yes", np.bool_(True), 1.0])
        ),
        source=st.one_of(st.none(), st.just(""), NAMES, st.text(min_size=500, max_size=700)),
        query=st.sampled_from(sorted(queries)),
    )
    def run(task, obj, grasp, afforded, source, query):
        demo_id = attempt(
            kb,
            tally,
            lambda: kb.teach(
                gx.Demonstration(
                    task=task, object=obj, grasp=grasp, afforded=afforded, source=source
                )
            ),
        )
        if demo_id is not None:
            (row,) = [d for d in kb.demonstrations(current=False) if d["id"] == demo_id]
            assert row["fraction"] is None or 0.0 <= row["fraction"] <= 1.0
            constraint = kb.task_constraint(row["task"]) if row["fraction"] is not None else None
            assert constraint is None or all(np.isfinite(c).all() for c in constraint.components)
        attempt(kb, tally, lambda: queries[query](obj, task))

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, f"fuzz: teach + queries [{backend}]", tally, t0)


def test_fuzz_object_and_task_names(kb_on, can, pytestconfig):
    backend, kb = kb_on
    tally = Tally()

    @fuzz_settings(100 if backend == "sqlite" else 50)
    @given(name=NAMES, task=NAMES)
    def run(name, task):
        record = attempt(kb, tally, lambda: kb.observe(can, name))
        if record is None:
            return
        assert record.name == name.strip()
        assert kb.object(name).id == record.id == kb.object(record.name).id
        demo = attempt(
            kb, tally, lambda: kb.teach(gx.Demonstration(task=task, object=name, grasp=0.5))
        )
        if demo is not None:
            assert task.strip() in kb.tasks()
            assert kb.demonstrations(task.strip())[-1]["object"] == name.strip()
            assert 0.0 <= kb.affords(name, task).probability <= 1.0

    t0 = time.perf_counter()
    run()
    assert kb.verify() == []
    finish(pytestconfig, f"fuzz: names [{backend}]", tally, t0)


# -- packs ----------------------------------------------------------------------------------------
VIEW_PATHS = st.sampled_from(
    [
        "views/a.npz",
        "views/b.npz",
        "views/a.npz",
        "views/b.npz",
        "views/a.npz",
        "../outside.npz",
        "../../../../etc/passwd",
        "/etc/passwd",
        "views/../../outside.npz",
        "views/link.npz",
        "views/pickle.npz",
        "views/garbage.npz",
        "views/tiny.npz",
        "views/dir.npz",
        "views/missing.npz",
        "views/a.npz\x00.txt",
        "~/x.npz",
        "",
        None,
        5,
        ["views/a.npz"],
    ]
)
ANY = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=10)),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)


@st.composite
def pack_docs(draw):
    names = draw(
        st.lists(st.one_of(st.sampled_from(["mug", "tin", "can", "bowl"]), NAMES), max_size=3)
    )
    objects = [
        {
            "name": n,
            "views": draw(st.one_of(st.lists(VIEW_PATHS, min_size=1, max_size=2), VIEW_PATHS)),
            **({"shape": draw(ANY)} if draw(st.booleans()) else {}),
        }
        for n in names
    ]
    demos = draw(
        st.lists(
            st.fixed_dictionaries(
                {"task": TASKS, "object": st.one_of(st.sampled_from(names or ["mug"]), NAMES)},
                optional={
                    "fraction": st.one_of(st.floats(), st.integers(), st.text(max_size=3)),
                    "afforded": st.one_of(st.booleans(), ANY),
                    "exec": st.just("os.system('touch pwned')"),
                },
            ),
            max_size=4,
        )
    )
    doc = {
        "format": draw(
            st.sampled_from(["gxprob-pack/1", "gxprob-pack/1", "gxprob-pack/2", None, 1])
        ),
        "name": draw(st.one_of(st.just("fuzzpack"), NAMES)),
        "objects": draw(st.one_of(st.just(objects), st.just(objects), ANY)),
        "scenarios": {"s": {"demonstrations": demos}},
    }
    if draw(st.booleans()):
        doc["default_scenario"] = draw(st.sampled_from(["s", "nope", None]))
    return doc


EVIL_YAML = [
    "!!python/object/apply:os.system ['touch {marker}']\n",
    "format: !!python/object/apply:os.system ['touch {marker}']\n",
    "!!python/name:os.system\n",
    "format: gxprob-pack/1\nobjects: !!python/object/new:subprocess.Popen [['touch', '{marker}']]\n",
    "a: &a ['x','x','x','x','x','x','x','x','x']\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\nformat: gxprob-pack/1\nobjects: [*d,*d,*d,*d,*d,*d,*d,*d,*d]\n",
    "format: gxprob-pack/1\nobjects: [{name: x, views: [views/a.npz]\n",
    "\t- broken: [yaml",
    "",
    "null\n",
    "- 1\n- 2\n",
]


def test_fuzz_pack_files(kb, can, carton, tmp_path, pytestconfig):
    marker = tmp_path / "pwned"
    _Boom.marker = str(marker)
    outside = tmp_path / "outside.npz"
    outside.write_bytes(can.to_bytes())
    tally, counter = Tally(), itertools.count()

    def make_pack(root: Path) -> None:
        views = root / "views"
        views.mkdir(parents=True)
        (views / "a.npz").write_bytes(can.to_bytes())
        (views / "b.npz").write_bytes(carton.to_bytes())
        (views / "link.npz").symlink_to(outside)
        (views / "pickle.npz").write_bytes(_npz(points=np.array([_Boom()] * 3, dtype=object)))
        (views / "garbage.npz").write_bytes(os.urandom(200))
        (views / "tiny.npz").write_bytes(_npz(points=can.points[:4]))
        (views / "dir.npz").mkdir()

    @fuzz_settings(150)
    @given(
        text=st.one_of(
            pack_docs().map(lambda d: yaml.safe_dump(d, allow_unicode=True)),
            pack_docs().map(lambda d: yaml.safe_dump(d, allow_unicode=True)),
            st.sampled_from(EVIL_YAML).map(lambda s: s.replace("{marker}", str(marker))),
            st.text(max_size=300),
            st.binary(max_size=300).map(lambda b: b.decode("latin-1")),
        ),
        scenario=st.sampled_from([None, "s", "none", "nope"]),
        as_str=st.booleans(),
    )
    def run(text, scenario, as_str):
        root = tmp_path / f"pack-{next(counter)}"
        make_pack(root)
        (root / "pack.yaml").write_text(text, encoding="utf-8", errors="surrogatepass")
        attempt(kb, tally, lambda: kb.load_pack(str(root) if as_str else root, scenario=scenario))

    t0 = time.perf_counter()
    run()
    assert not marker.exists(), "a pack executed code"
    assert kb.verify() == []
    finish(pytestconfig, "fuzz: pack files", tally, t0)


# -- reproducers of the known defects (strict xfail: a fix makes them fail until removed) --------
def _reproduce(key: str, tmp_path: Path, can: gx.PointCloud) -> None:
    if key.startswith("K1"):
        gx.Demonstration(task="pour", object="can", grasp="")
    elif key.startswith("K2"):
        gx.PointCloud(can.points, viewpoint="x")
    elif key.startswith("K3"):
        gx.PointCloud(can.points.astype(np.complex128))
    elif key.startswith("K4"):
        gx.PointCloud.from_bytes(_npy_header_only((10**11, 3)))
    elif key.startswith("K5"):
        path = tmp_path / "negative.ply"
        path.write_bytes(
            b"ply\nformat ascii 1.0\nelement vertex -5\nproperty float x\nend_header\n"
        )
        gx.PointCloud.from_file(path)
    elif key.startswith("K6"):
        root = tmp_path / "pack"
        (root / "views").mkdir(parents=True)
        (root / "views" / "a.npz").write_bytes(can.to_bytes())
        doc = {
            "format": "gxprob-pack/1",
            "name": "p",
            "objects": [{"name": "a", "views": ["views/a.npz\x00"]}],
        }
        (root / "pack.yaml").write_text(yaml.safe_dump(doc))
        gx.knowledge.read_pack(root)
    elif key.startswith("K7"):
        points = np.vstack([can.points, [[1e300, 0.0, 0.0]]])
        with gx.KnowledgeBase.open() as kb:
            kb.observe(gx.PointCloud(points, viewpoint=can.viewpoint), "far", segment=True)
    elif key.startswith("K8"):
        se3.validate_pose(np.full((4, 4), 1e200))
    elif key.startswith("K9"):
        line = np.array([[0.0159, 0.0, 0.0], [0.0153, 0.0, 0.0], [0.0097, 0.0, 0.0]])
        with gx.KnowledgeBase.open() as kb:
            kb.observe(gx.PointCloud(line, viewpoint=can.viewpoint), "line", segment=True)


@pytest.mark.parametrize("key", sorted(FORMER_DEFECTS))
def test_former_defects_raise_typed_errors(key, tmp_path, can):
    with pytest.raises(GxprobError):
        _reproduce(key, tmp_path, can)
