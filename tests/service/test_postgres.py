"""Several servers, one knowledge base: two ``gxprob serve`` processes on one PostgreSQL knowledge
base answer from each other's teaching (each catches up with the event log before every call).

Skipped without ``GXPROB_TEST_POSTGRES_URL`` (.ci/run starts a local server and sets it); the
test gets its own PostgreSQL schema, dropped afterwards.
"""

from __future__ import annotations

import pytest

import gxprob as gx
from tests.knowledge._support import new_location
from tests.service._support import running_server, view


@pytest.mark.slow  # two servers start, one after the other: ~50 s on a busy 2-core box
def test_two_servers_on_one_postgresql_knowledge_base_see_each_others_teaching(tmp_path, request):
    url = new_location("postgres", tmp_path, request)  # skips without the server
    gx.KnowledgeBase.open(url).close()  # made once, before both servers open it
    with (
        running_server(url, tmp_path) as a,
        running_server(url, tmp_path) as b,
        a.client() as left,
        b.client() as right,
    ):
        assert left.post("/observe", params={"name": "can"}, content=view()).status_code == 200
        r = left.post("/teach", json={"task": "pour", "object": "can", "fraction": 0.8})
        assert r.status_code == 200, r.text
        first = r.json()["id"]
        # the other server knows the object and the task at once, and plans with them
        assert [o["name"] for o in right.get("/objects").json()] == ["can"]
        assert right.get("/tasks").json() == ["pour"]
        assert right.get("/affords", params={"object": "can", "task": "pour"}).status_code == 200
        r = right.post("/plan", json={"object": "can", "task": "pour", "k": 1, "proposals": 128})
        assert r.status_code == 200 and len(r.json()["grasps"]) == 1, r.text
        box = view("box", (0.06, 0.15, 0.2))
        assert right.post("/observe", params={"name": "carton"}, content=box).status_code == 200
        r = right.post("/teach", json={"task": "pour", "object": "carton", "afforded": False})
        second = r.json()["id"]
        # and the first one sees the second's teaching
        teaches = [e["payload"]["demo_id"] for e in left.get("/history", params={"kind": "teach"}).json()]  # fmt: skip
        assert teaches == [first, second]
        assert [o["name"] for o in left.get("/objects").json()] == ["can", "carton"]
        belief = left.get("/affords", params={"object": "can", "task": "pour"}).json()
        assert any(e["nearest_negative"] is not None for e in belief["evidence"].values())
    with gx.KnowledgeBase.open(url) as kb:
        assert sorted(d["id"] for d in kb.demonstrations(current=False)) == [first, second]
        assert kb.verify() == []
