"""Many clients, one knowledge base: 4 httpx clients teach and plan against one ``gxprob serve`` on
a SQLite file for :data:`DURATION_S` seconds and lose nothing. Every teach the server
acknowledged is a demonstration and a teach event afterwards (and nothing else is), the last one
of each object and task is the current one, and ``kb.verify() == []``.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import gxprob as gx
from tests.knowledge._support import report
from tests.service._support import running_server, view

DURATION_S = 30.0
N_CLIENTS = 4
TASKS = ("pour", "shake", "store")
PLAN_EVERY = 3  # a plan after every third teach: small plans on a small view, quick each
PLAN = {"k": 2, "proposals": 64}


def _planner_refusal(r) -> bool:
    """The planner's typed refusal (400 ValidationError: no grasp of the small search fits the
    task constraint of the moment), which is an answer, not a lost request."""
    if r.status_code != 400:
        return False
    body = r.json()
    return body.get("error") == "ValidationError" and "grasp" in body.get("message", "")


def _client_loop(server, worker: int, stop: threading.Event, out: dict) -> None:
    rng = np.random.default_rng(100 + worker)
    name = f"client {worker} object"
    acked, plans, refused, failures, last = [], 0, 0, [], {}
    with server.client(timeout=300.0) as c:
        r = c.post("/observe", params={"name": name}, content=view(seed=worker))
        if r.status_code != 200:
            failures.append(r.text)
        i = 0
        while not stop.is_set() and not failures:
            task = str(rng.choice(TASKS))
            afforded = bool(i == 0 or rng.random() < 0.7)
            body = {"task": task, "object": name, "afforded": afforded}
            if afforded:
                body["fraction"] = round(float(rng.uniform(0.1, 0.9)), 6)
            r = c.post("/teach", json=body)
            if r.status_code != 200:
                failures.append(r.text)
                break
            acked.append(r.json()["id"])
            last[(name, task)] = r.json()["id"]
            # before the plan below: a label just taught may have replaced this object's only
            # demonstrated grasp of the task (the other clients' objects may have none either)
            out["graspable"][(name, task)] = afforded
            i += 1
            if i % PLAN_EVERY == 0:
                plan_task = next((t for t in TASKS if out["graspable"].get((name, t))), None)
                r = c.post("/plan", json={"object": name, "task": plan_task, **PLAN})
                if _planner_refusal(r):  # a typed answer: no grasp fits this constraint
                    refused += 1
                elif r.status_code != 200 or not r.json()["grasps"]:
                    failures.append(r.text)
                else:
                    plans += 1
    out[worker] = {
        "acked": acked,
        "plans": plans,
        "refused": refused,
        "failures": failures,
        "last": last,
    }


@pytest.mark.slow
def test_four_clients_teach_and_plan_for_30_s_and_lose_nothing(tmp_path, request):
    kb_path = str(tmp_path / "shared.sqlite")
    out: dict = {"graspable": {}}
    stop = threading.Event()
    with running_server(kb_path, tmp_path, "--create") as server:
        threads = [
            threading.Thread(target=_client_loop, args=(server, w, stop, out))
            for w in range(N_CLIENTS)
        ]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        time.sleep(DURATION_S)
        stop.set()
        for t in threads:
            t.join(300)
        elapsed = time.perf_counter() - t0
        assert not any(t.is_alive() for t in threads), "a client hung"
    results = [out[w] for w in range(N_CLIENTS)]
    assert [r["failures"] for r in results] == [[]] * N_CLIENTS
    acked = [i for r in results for i in r["acked"]]
    assert len(acked) == len(set(acked))
    assert all(len(r["acked"]) >= 5 and r["plans"] >= 1 for r in results), results
    with gx.KnowledgeBase.open(kb_path) as kb:
        assert sorted(d["id"] for d in kb.demonstrations(current=False)) == sorted(acked)
        taught = [e.payload["demo_id"] for e in kb.history(kind="teach")]
        assert sorted(taught) == sorted(acked)
        current = {(d["object"], d["task"]): d["id"] for d in kb.demonstrations()}
        assert current == {k: v for r in results for k, v in r["last"].items()}
        assert sorted(o.name for o in kb.objects()) == [f"client {w} object" for w in range(4)]
        assert kb.verify() == []
    report(
        request.config,
        "service, 4 clients on one SQLite knowledge base",
        f"{len(acked)} teaches and {sum(r['plans'] for r in results)} plans acknowledged "
        f"({sum(r['refused'] for r in results)} plans refused: no grasp fits) in "
        f"{elapsed:.1f} s, all in the knowledge base, verify() == []",
    )
