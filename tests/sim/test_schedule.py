"""The campaign's job order: the jobs of a scene go to the worker that holds it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from gxprob.sim.jobs import ObjectSpec, TrialJob
from gxprob.sim.schedule import JobQueue, cache_key


@dataclass
class _Job:
    cache_key: object = None


def _drain(queue: JobQueue, workers: int) -> list[list[int]]:
    """Each worker's jobs when the workers take one in turn."""
    last: list[object] = [None] * workers
    taken: list[list[int]] = [[] for _ in range(workers)]
    while queue:
        for w in range(workers):
            if not queue:
                break
            i = queue.take(last[w], {k for v, k in enumerate(last) if v != w})
            last[w] = queue.keys[i]
            taken[w].append(i)
    return taken


def test_each_worker_keeps_its_scene_and_takes_a_scene_nobody_holds():
    jobs = [_Job(k) for k in "aaabbbccc"]
    taken = _drain(JobQueue(jobs), 2)
    assert taken == [[0, 1, 2, 6, 8], [3, 4, 5, 7]]  # a then c; b, then c too (nothing else left)
    assert sorted(taken[0] + taken[1]) == list(range(9))  # every job once


def test_jobs_without_a_key_keep_their_order_and_a_put_back_job_comes_first():
    queue = JobQueue([_Job(), _Job(), _Job(["unhashable"])])
    assert queue.keys == [None, None, None]
    first = queue.take(None)
    assert first == 0
    queue.put_back(first)
    assert [queue.take(None) for _ in range(3)] == [0, 1, 2]
    assert not queue and len(queue) == 0
    with pytest.raises(IndexError):
        queue.take(None)


def test_a_trial_jobs_key_is_its_scene_and_object():
    box = ObjectSpec.box((0.05, 0.05, 0.1), name="box")
    a, b = TrialJob(box, np.eye(4), seed=0), TrialJob(box, np.eye(4), seed=1)
    c = TrialJob(ObjectSpec.cylinder(0.03, 0.1, name="can"), np.eye(4))
    assert cache_key(a) == cache_key(b) == (a.scene, box)
    assert cache_key(c) != cache_key(a)
    queue = JobQueue([a, c, b])
    assert queue.take(None) == 0 and queue.take(cache_key(a)) == 2  # b before c: same scene
    assert queue.pending(cache_key(c)) and not queue.pending(cache_key(a))  # a's jobs are taken
    assert not queue.pending(None)  # no job without a key
