"""Reproducers of the defects the API fuzzing (test_fuzz_api, test_fuzz_types) found and that were fixed.

Each was an untyped exception (or a warning, an error under ``filterwarnings = error``) and must
now raise a :class:`GxprobError`; :data:`tests.knowledge.test_fuzz.FORMER_DEFECTS` lists the
earlier ones.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import GxprobError
from gxprob.geometry.camera import Intrinsics

#: key: (exception it was, module, function)
FORMER_DEFECTS = {
    "K10 attributes not a dict": (
        "TypeError",
        "gxprob/knowledge/teaching.py",
        "predict_affordance",
    ),
    "K11 kinds not iterable": ("TypeError", "gxprob/knowledge/suggest.py", "_check_kinds"),
    "K12 trial to_dict fails": ("TypeError", "gxprob/knowledge/trials.py", "_trial_data"),
    "K13 export into a file": ("NotADirectoryError", "gxprob/knowledge/export.py", "export_pack"),
    "K14 unknown decompose option": ("TypeError", "gxprob/knowledge/trials.py", "decompose"),
    "K15 mesh path None": ("TypeError", "gxprob/sim/scene_objects.py", "add_mesh"),
    "K16 body name a list": ("TypeError", "gxprob/sim/scene.py", "body"),
    "K17 body id None": ("TypeError", "gxprob/sim/scene.py", "pose"),
    "K18 camera far None": ("TypeError", "gxprob/sim/camera.py", "__init__"),
    "K19 capture body a float": ("ValueError", "gxprob/sim/camera.py", "capture"),
    "K20 box size text": ("ValueError", "gxprob/sim/scene_objects.py", "add_box"),
    "K21 select float rows": ("IndexError", "gxprob/geometry/pointcloud.py", "select"),
    "K22 select huge row": ("OverflowError", "gxprob/geometry/pointcloud.py", "select"),
    "K23 require None": ("TypeError", "gxprob/geometry/pointcloud.py", "require"),
    "K24 orient an array": ("ValueError", "gxprob/geometry/pointcloud.py", "estimate_normals"),
    "K25 complex pose": ("ComplexWarning", "gxprob/geometry/se3.py", "_as_float"),
    "K26 trial grasp text": ("ValueError", "gxprob/grasp.py", "as_grasp (via sim/trial.py)"),
    "K27 trial seed text": ("ValueError", "gxprob/sim/trial.py", "run_trial"),
    "K28 depth scale overflow": ("RuntimeWarning", "gxprob/geometry/pointcloud.py", "from_depth"),
    # found by the CI run of session 8 (derandomized examples there differed from the branch's)
    "K30 ragged depth mask": ("ValueError", "gxprob/geometry/pointcloud.py", "from_depth"),
}


def _kb(can):
    kb = gx.KnowledgeBase.open()
    kb.observe(can, "can")
    kb.teach(gx.Demonstration(task="pour", object="can", grasp=0.8))
    return kb


def _reproduce(key: str, tmp_path, can) -> None:
    n = int(key.split()[0][1:])
    if n <= 14:
        with _kb(can) as kb:
            if n == 10:
                kb.predict_affordance(None, "pour")
            elif n == 11:
                kb.suggest(1, kinds=False)
            elif n == 12:
                from gxprob.sim.result import TrialResult

                kb.record_trial(TrialResult(False, "done", "pour", "can", 0, 0.0, 0.0))
            elif n == 13:
                (tmp_path / "a file").write_text("x")
                from gxprob.knowledge.export import export_pack

                export_pack(kb, tmp_path / "a file")
            else:
                kb.decompose("can", explore=None)
        return
    if n <= 20 or n in (26, 27):
        from gxprob.sim import Scene
        from gxprob.sim.camera import Camera

        with Scene(seed=0, table=True) as scene:
            if n == 15:
                scene.add_mesh(None)
            elif n == 16:
                scene.body(["can"])
            elif n == 17:
                scene.pose(None)
            elif n == 18:
                Camera(scene, near=0.05, far=None)
            elif n == 19:
                Camera(scene, Intrinsics(80, 60, 70.0, 70.0, 40.0, 30.0)).capture(1.5)
            elif n == 20:
                scene.add_box("")
            elif n == 26:
                scene.trial("")
            else:
                scene.add_cylinder(0.033, 0.12, name="can")
                scene.trial(np.eye(4), seed="")
        return
    cloud = can.voxel_down_sample(0.01)
    if n == 21:
        cloud.select(np.array([0.5, 1.5]))
    elif n == 22:
        cloud.select(2**63)
    elif n == 23:
        cloud.require(None, "a test")
    elif n == 24:
        cloud.estimate_normals(0.02, orient=np.array([]))
    elif n == 25:
        cloud.transformed(np.eye(4).astype(np.complex128))
    elif n == 28:
        depth = np.full((8, 10), 1000, dtype=np.uint16)
        gx.PointCloud.from_depth(depth, Intrinsics(10, 8, 9.0, 9.0, 5.0, 4.0), depth_scale=5e-324)
    elif n == 30:
        depth = np.full((8, 10), 1000, dtype=np.uint16)
        gx.PointCloud.from_depth(depth, Intrinsics(10, 8, 9.0, 9.0, 5.0, 4.0), mask=[None, []])


@pytest.mark.parametrize("key", sorted(FORMER_DEFECTS))
def test_api_former_defects_raise_typed_errors(key, tmp_path, can):
    with pytest.raises(GxprobError):
        _reproduce(key, tmp_path, can)


def test_k29_huge_max_nn_is_bounded_by_the_cloud(can):
    """K29 (a hang, gxprob/geometry/pointcloud.py estimate_normals): max_nn=10**12 asked open3d
    for 10**12 neighbours per point; it is now capped at the cloud's size, same normals."""
    cloud = can.voxel_down_sample(0.01)
    t0 = time.perf_counter()
    huge = cloud.estimate_normals(None, 10**12)
    assert time.perf_counter() - t0 < 5.0
    np.testing.assert_allclose(huge.normals, cloud.estimate_normals(None, len(cloud)).normals)
