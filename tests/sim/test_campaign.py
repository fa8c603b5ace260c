"""Trial campaigns: job order, identical results on every backend, crashed workers, the knowledge base."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from gxprob.errors import SimulationError, ValidationError
from gxprob.sim.campaign import run_trials
from gxprob.sim.config import GraspNoise
from gxprob.sim.jobs import ObjectSpec, SceneCache, SceneSpec, TrialJob
from gxprob.sim.scene import Scene

from .conftest import side_grasp

NOISE = GraspNoise(position=0.003, rotation=math.radians(5.0))
BOX = ObjectSpec.box((0.06, 0.06, 0.12), name="box")
CAN = ObjectSpec.cylinder(0.033, 0.1, name="can", mass=0.35)


class CrashJob(TrialJob):
    """A job whose worker dies hard, as a segfaulting simulator would."""

    def run(self, cache: SceneCache):
        os._exit(7)


class SlowJob(TrialJob):
    """A job that hangs."""

    def run(self, cache: SceneCache):
        time.sleep(60.0)


def _pose(spec: ObjectSpec) -> np.ndarray:
    with Scene(seed=0) as scene:
        return side_grasp(scene, spec.add_to(scene))


@pytest.fixture(scope="module")
def jobs() -> list[TrialJob]:
    box, can = _pose(BOX), _pose(CAN)
    out = []
    for k in range(3):
        out.append(TrialJob(BOX, box, seed=k, noise=NOISE))
        out.append(TrialJob(CAN, can, task="shake", seed=k, noise=NOISE))
    miss = box.copy()
    miss[:3, 3] += 0.2 * box[:3, 0]  # 20 cm beside: closes on air
    out.append(TrialJob(BOX, miss, seed=9))
    return out


@pytest.fixture(scope="module")
def local_results(jobs):
    return run_trials(jobs, backend="local", progress=False)


def test_local_campaign_matches_trials_in_fresh_scenes(jobs, local_results):
    assert [r.seed for r in local_results] == [j.seed for j in jobs]
    assert [r.object_name for r in local_results] == [j.object.name for j in jobs]
    for job, result in zip(jobs[:2], local_results[:2], strict=True):
        with Scene(seed=0) as scene:  # a fresh scene gives what the reused, restored one gave
            body = job.object.add_to(scene)
            assert (
                scene.trial(job.grasp, job.task, target=body, seed=job.seed, noise=job.noise)
                == result
            )
    assert sum(r.success for r in local_results[:6]) >= 5 and local_results[-1].stage == "close"


def test_process_campaign_gives_the_local_results_in_job_order(jobs, local_results):
    results = run_trials(jobs, backend="process", workers=2, progress=True)
    assert results == local_results


def test_a_crashed_worker_a_hung_one_and_a_bad_job_become_error_results(
    jobs, local_results, tmp_path
):
    bad = TrialJob(ObjectSpec.mesh(str(tmp_path / "missing.obj")), jobs[0].grasp)
    campaign = [
        jobs[0],
        CrashJob(BOX, jobs[0].grasp, seed=1),
        bad,
        SlowJob(BOX, jobs[0].grasp),
        jobs[1],
        jobs[2],
    ]
    start = time.monotonic()
    # 10 s: a normal trial's first run (pybullet's import, the scene) took 5-6 s at load 8.5
    results = run_trials(campaign, backend="process", workers=2, progress=False, timeout=10.0)
    assert time.monotonic() - start < 45.0  # the hung job was killed at its timeout, not at 60 s
    assert results[0] == local_results[0] and results[4:] == local_results[1:3]
    crash, missing, hung = results[1], results[2], results[3]
    assert crash.stage == "error" and "exit code 7" in crash.error and not crash.success
    assert (
        missing.stage == "error"
        and "FileFormatError" in missing.error
        and "does not exist" in missing.error
    )
    assert hung.stage == "error" and "timeout" in hung.error


def test_results_are_recorded_in_the_knowledge_base_in_job_order(jobs, local_results):
    from gxprob.knowledge.base import KnowledgeBase

    with KnowledgeBase.open(":memory:") as kb:
        run_trials(jobs[:3], backend="process", workers=2, kb=kb, progress=False)
        stored = kb.trials()
    assert [{k: v for k, v in s.items() if k != "id"} for s in stored] == [
        r.to_dict() for r in local_results[:3]
    ]


def test_jobs_are_small_and_validated():
    import pickle

    job = TrialJob(BOX, np.eye(4), task="store")
    assert job.scene.shelf  # the store task brings its shelf
    assert len(pickle.dumps(job)) < 4000
    with pytest.raises(ValidationError):
        TrialJob(BOX, np.eye(4), task="juggle")
    with pytest.raises(ValidationError):
        TrialJob("box", np.eye(4))
    with pytest.raises(ValidationError):
        ObjectSpec("sphere")
    with pytest.raises(ValidationError):
        run_trials([job], backend="slurm")
    with pytest.raises(ValidationError):
        run_trials([job], workers=0)
    with pytest.raises(ValidationError):
        run_trials([np.eye(4)])
    assert run_trials([], progress=False) == []


def test_scene_cache_reuses_and_evicts_scenes():
    cache = SceneCache(size=1)
    a, body = cache.get(SceneSpec(), BOX)
    assert cache.get(SceneSpec(), BOX) == (a, body)
    b, _ = cache.get(SceneSpec(table=True), BOX)
    assert b is not a and len(cache) == 1 and not a.client.connected
    cache.close()
    assert not b.client.connected


def test_a_scene_built_in_a_released_server_gives_the_trials_of_a_fresh_one(jobs, local_results):
    """A scene cache builds its next scene in the emptied server of the scene it evicts
    (``Scene.release``): its trials are those of a scene in a new server, to the bit."""
    box, can = jobs[0], jobs[1]
    used = Scene(seed=0, table=True)
    body = CAN.add_to(used)
    used.trial(can.grasp, "shake", target=body, seed=0, noise=NOISE)  # contacts, saved states
    client = used.release()
    with pytest.raises(SimulationError, match="closed scene"):
        used.pose(body)
    with Scene(seed=0, client=client) as scene:
        body = BOX.add_to(scene)
        assert scene.client is client and client.call("getNumBodies") == 3  # plane, hand, box
        assert scene.trial(box.grasp, target=body, seed=box.seed, noise=NOISE) == local_results[0]
    assert not client.connected
    with pytest.raises(ValidationError, match="connected headless Client"):
        Scene(client=client)


def test_a_gui_server_is_never_handed_to_another_scene():
    """A GUI server (no display here: a headless client marked as one) is not built in by a new
    scene, and releasing a scene that holds one gives a new headless server instead."""
    from gxprob.sim.client import Client

    gui = Client()
    gui.gui = True
    with pytest.raises(ValidationError, match="connected headless Client"):
        Scene(client=gui)
    scene = Scene(seed=0)
    scene.client.disconnect()
    scene.client = gui
    fresh = scene.release()
    assert fresh is not gui and not fresh.gui and fresh.connected and not gui.connected
    fresh.disconnect()


def test_a_retired_scene_gives_its_server_to_the_next_scene_and_the_same_trials(
    jobs, local_results
):
    """A campaign retires a scene once no pending job needs it (``SceneCache.retire``): the next
    scene is built in its emptied server instead of a new one (about 20 ms of CPU saved), and its
    trials are those of a fresh scene, to the bit."""
    box, can = jobs[0], jobs[1]
    cache = SceneCache()
    first, _ = cache.get(can.scene, can.object)
    server = first.client.id
    cache.retire(can.cache_key)
    cache.retire(("not", "held"))  # nothing happens
    assert len(cache) == 0 and not first.client.connected
    second, _ = cache.get(box.scene, box.object)
    assert second.client.id == server and second.client.connected
    assert box.run(cache) == local_results[0]
    cache.retire(box.cache_key)
    cache.close()  # the spare server too
    assert not second.client.connected
    assert server not in _connected_servers()


def _connected_servers() -> list[int]:
    import pybullet

    return [i for i in range(16) if pybullet.isConnected(physicsClientId=i)]


def test_an_object_major_process_campaign_gives_the_local_results(jobs, local_results):
    """All the jobs of a scene, then the next scene's: each worker retires a scene after the last
    job of its key and builds the next in its server; the results are the local ones."""
    order = sorted(range(len(jobs)), key=lambda i: (jobs[i].object.name, i))
    results = run_trials([jobs[i] for i in order], backend="process", workers=1, progress=False)
    assert results == [local_results[i] for i in order]


# -- Ray ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip(
        "ray", reason="the ray extra is not installed (pip install 'gxprob[ray]')"
    )
    import cloudpickle

    import tests.sim.test_campaign as here

    cloudpickle.register_pickle_by_value(here)  # the test's job classes travel to the Ray workers
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def test_ray_campaign_gives_the_process_results(ray_session, jobs, local_results):
    results = run_trials(jobs, backend="ray", workers=2, progress=False)
    assert results == local_results


def test_ray_campaign_survives_a_crashed_worker(ray_session, jobs, local_results):
    campaign = [jobs[0], CrashJob(BOX, jobs[0].grasp, seed=1), jobs[1]]
    results = run_trials(campaign, backend="ray", workers=2, progress=False)
    assert results[0] == local_results[0] and results[2] == local_results[1]
    assert results[1].stage == "error" and "ray worker died" in results[1].error


def test_a_script_without_a_main_guard_gets_a_clear_error_not_a_storm_of_dead_workers(tmp_path):
    import subprocess
    import sys
    import time

    script = tmp_path / "campaign.py"
    script.write_text(
        "import numpy as np\n"
        "from gxprob.sim.campaign import run_trials\n"
        "from gxprob.sim.jobs import ObjectSpec, TrialJob\n"
        "print('the script ran', flush=True)\n"
        "def main():\n"
        "    jobs = [TrialJob(ObjectSpec.box((0.06, 0.06, 0.12)), np.eye(4))] * 4\n"
        "    run_trials(jobs, workers=2, progress=False)\n"
        "main()\n"
    )
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode != 0
    assert "SimulationError" in done.stderr and "campaign.py:8" in done.stderr
    assert "__main__" in done.stderr
    # refused before any worker started: the script ran once, and at once
    assert done.stdout.count("the script ran") == 1
    assert time.perf_counter() - start < 30


def test_a_guarded_script_runs_its_campaign(tmp_path):
    import subprocess
    import sys

    script = tmp_path / "campaign.py"
    script.write_text(
        "import numpy as np\n"
        "from gxprob.sim.campaign import run_trials, unguarded_call_site\n"
        "from gxprob.sim.jobs import ObjectSpec, TrialJob\n"
        "print('unguarded here:', unguarded_call_site())\n"
        "if __name__ == '__main__':\n"
        "    print('guarded:', unguarded_call_site())\n"
        "    jobs = [TrialJob(ObjectSpec.box((0.06, 0.06, 0.12)), np.eye(4))] * 2\n"
        "    print(len(run_trials(jobs, workers=2, progress=False)), 'results')\n"
    )
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert "unguarded here: campaign.py:4" in lines and "guarded: None" in lines
    assert "2 results" in lines


@pytest.mark.parametrize(
    ("source", "line", "guarded"),
    [
        ("if __name__ == '__main__':\n    run()\n", 2, True),
        ("if '__main__' == __name__:\n    run()\n", 2, True),
        ("if __name__ == '__main__' and ok:\n    run()\n", 2, True),
        ("try:\n    if __name__ == '__main__':\n        run()\nexcept E:\n    pass\n", 3, True),
        ("if __name__ == '__main__':\n    pass\nelse:\n    run()\n", 4, False),  # workers run it
        ("if __name__ != '__main__':\n    run()\n", 2, False),
        ("run()\n", 1, False),
        ("with lock:\n    run()\n", 2, False),
    ],
)
def test_the_guard_is_read_from_the_scripts_syntax(source, line, guarded):
    import ast

    from gxprob.sim.campaign import _guarded

    assert _guarded(ast.parse(source).body, line) is guarded


def test_a_main_module_run_with_dash_m_is_not_refused(tmp_path):
    """``python -m pkg`` runs ``pkg/__main__.py``, which multiprocessing never re-runs in its
    workers: an unguarded campaign there is safe and must run."""
    import subprocess
    import sys

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "__main__.py").write_text(
        "from gxprob.sim.campaign import unguarded_call_site\n"
        "print('site:', unguarded_call_site())\n"
    )
    done = subprocess.run(
        [sys.executable, "-m", "pkg"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 0 and "site: None" in done.stdout, done.stderr[-1500:]


def test_run_jobs_refuses_bad_workers_and_timeouts():
    from gxprob.sim.campaign import run_jobs

    for kwargs in ({"workers": 0}, {"workers": True}, {"timeout": 0}, {"timeout": "1"}):
        with pytest.raises(ValidationError):
            run_jobs([], lambda i, r: None, **kwargs)
