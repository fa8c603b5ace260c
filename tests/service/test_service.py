"""``gxprob serve`` on loopback: the token, malformed and oversized bodies, typed errors, the
endpoints' answers, and the docs served without network. One real server (a child process) on a
SQLite file serves the module; real httpx clients talk to it.
"""

from __future__ import annotations

import io
import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import gxprob as gx
from tests.knowledge._support import report
from tests.service._support import ROOT, TOKEN, cloud_of, running_server, token_file, view

FIFTY_MB = 50 * 1024 * 1024

ENDPOINTS = [
    ("POST", "/observe?name=can"),
    ("POST", "/teach"),
    ("GET", "/affords?object=can&task=pour"),
    ("POST", "/plan"),
    ("POST", "/record_trial"),
    ("GET", "/history"),
    ("GET", "/objects"),
    ("GET", "/tasks"),
    ("GET", "/trials"),
]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("service")
    with running_server(str(folder / "kb.sqlite"), folder, "--create") as running:
        with running.client() as c:
            r = c.post("/observe", params={"name": "can"}, content=view())
            assert r.status_code == 200, r.text
            r = c.post("/teach", json={"task": "pour", "object": "can", "fraction": 0.75})
            assert r.status_code == 200, r.text
        yield running


@pytest.mark.parametrize(("method", "path"), ENDPOINTS)
def test_every_endpoint_refuses_a_request_without_the_token_or_with_a_wrong_one(
    server, method, path
):
    for token in (None, "wrong-token-0123456789abcdef", TOKEN + "x"):
        with server.client(token) as c:
            r = c.request(method, path, json={"task": "pour", "object": "can", "fraction": 0.5})
        assert r.status_code == 401, (token, r.text)
        assert r.headers["www-authenticate"] == "Bearer"
        assert (
            r.json()["error"] == "Unauthorized" and "Authorization: Bearer" in r.json()["message"]
        )
    with server.client(None) as c:  # the health check needs none
        assert c.get("/health").json()["status"] == "ok"
    with gx.KnowledgeBase.open(server.kb) as kb:  # nothing was taught by the refused calls
        assert 0.5 not in [d["fraction"] for d in kb.demonstrations(current=False)]


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"task": "pour", "object": "can", "fraction": "high"}, "body.fraction"),
        ({"task": "pour", "object": "can", "fraction": 1.5}, "body.fraction"),
        ({"object": "can", "fraction": 0.5}, "body.task"),
        ({"task": "pour", "object": "can", "fractoin": 0.5}, "body.fractoin"),
        (
            {"task": "pour", "object": "can", "pose": {"position": [0, 0, 0], "quaternion_xyzw": [0, 0, 1]}},
            "body.pose.quaternion_xyzw",
        ),
        (
            {"task": "pour", "object": "can", "pose": {"position": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1], "frame_id": "base_link"}},
            "body.pose",
        ),
    ],
)  # fmt: skip
def test_a_malformed_teach_gets_a_422_naming_the_field(server, body, field):
    with server.client() as c:
        r = c.post("/teach", json=body)
    assert r.status_code == 422, r.text
    found = r.json()
    assert found["error"] == "RequestValidationError"
    assert field in [f["field"] for f in found["fields"]]
    assert found["message"].startswith(field)


def test_malformed_plans_and_observations_name_the_field(server):
    with server.client() as c:
        r = c.post("/plan", json={"object": "can", "k": 0})
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "body.k"
        r = c.post("/plan", json={"object": "can", "proposals": 16385})  # the planner's most
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "body.proposals"
        nan = b'{"task": "pour", "object": "can", "fraction": NaN}'  # Python's json reads NaN
        r = c.post("/teach", content=nan, headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "body.fraction"
        r = c.post("/plan", content=b"{not json", headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.json()["fields"][0]["field"].startswith("body")
        r = c.post("/observe", params={"name": "can", "viewpoint": "1,2"}, content=view())
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "query.viewpoint"
        r = c.post("/observe", params={"name": "can", "format": "ply"}, content=view())
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "query.format"
        r = c.post("/observe", params={"name": "can"}, content=b"")
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "body"
        bare = io.BytesIO()  # points alone: no normals, no viewpoint
        np.savez(bare, points=cloud_of(view()).points.astype(np.float32))
        r = c.post("/observe", params={"name": "bare"}, content=bare.getvalue())
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "query.viewpoint"
        assert "neither normals nor the sensor's position" in r.json()["message"]


def test_typed_errors_are_4xx_json_with_the_message_and_no_traceback(server):
    with gx.KnowledgeBase.open(server.kb) as kb:
        n_trials = len(kb.trials())
    with server.client() as c:
        cases = [
            (c.post("/teach", json={"task": "pour", "object": "cup", "fraction": 0.5}), 404,
             "UnknownObjectError", "unknown object 'cup'"),
            (c.get("/affords", params={"object": "can", "task": "juggle"}), 404,
             "UnknownTaskError", "'juggle' has not been taught; teach it first (POST /teach"),
            (c.post("/plan", json={"object": "cup"}), 404,
             "UnknownObjectError", "observe it first (POST /observe)"),
            (c.post("/teach", json={"task": "pour", "object": "can", "pose": {
                "position": [0, 0, 0.06], "quaternion_xyzw": [0, 0, 0, 2]}}), 400,
             "PoseError", "unit norm"),
            (c.post("/observe", params={"name": "junk"}, content=b"not an npz at all"), 400,
             "FileFormatError", "not a valid npz"),
            (c.post("/record_trial", json={"object": "can", "task": "pour", "success": True,
                                           "provenance": {"kb": "another"}}), 400,
             "ValidationError", "planned by another knowledge base"),
        ]  # fmt: skip
    for r, status, error, words in cases:
        assert r.status_code == status, r.text
        assert r.json()["error"] == error and words in r.json()["message"], r.text
        assert "Traceback" not in r.text and 'File "' not in r.text
        assert "kb." not in r.text and "gxprob.Demonstration" not in r.text  # phrased for HTTP
    with gx.KnowledgeBase.open(server.kb) as kb:
        assert not {"cup", "junk"} & {o.name for o in kb.objects()}
        assert len(kb.trials()) == n_trials


def test_observe_teach_affords_plan_and_record_a_trial(server):
    with server.client() as c:
        r = c.post("/observe", params={"name": "tall can", "viewpoint": "0.8,0,0.2"},
                   content=view(size=(0.06, 0.2)))  # fmt: skip
        assert r.status_code == 200, r.text
        found = r.json()
        assert found["object"]["name"] == "tall can" and found["object"]["n_views"] == 1
        assert found["object"]["length"] == pytest.approx(0.2, abs=0.02)
        assert found["viewpoint"] == pytest.approx([0.8, 0.0, 0.2]) and found["warnings"] == []
        assert c.post("/teach", json={"task": "pour", "object": "tall can", "afforded": False}).json()["afforded"] is False  # fmt: skip
        belief = c.get("/affords", params={"object": "can", "task": "pour"}).json()
        assert belief["task"] == "pour" and 0.5 < belief["probability"] <= 1.0
        r = c.post("/plan", json={"object": "can", "task": "pour", "k": 3, "proposals": 128})
        assert r.status_code == 200, r.text
        plan = r.json()
        assert plan["frame_id"] == "world" and 1 <= len(plan["grasps"]) <= 3
        for g in plan["grasps"]:
            assert np.linalg.norm(g["quaternion_xyzw"]) == pytest.approx(1.0)
            assert len(g["position"]) == 3 and g["provenance"]["object"] == "can"
        best = plan["grasps"][0]
        pose = {"position": best["position"], "quaternion_xyzw": best["quaternion_xyzw"]}
        r = c.post("/record_trial", json={"object": "can", "task": "pour", "success": True,
                                          "pose": pose, "provenance": best["provenance"]})  # fmt: skip
        assert r.status_code == 200, r.text
        trial_id = r.json()["id"]
        trials = c.get("/trials", params={"task": "pour"}).json()
        assert [t["id"] for t in trials] == [trial_id] and trials[0]["stage"] == "done"
        assert trials[0]["grasp"][0][3] == pytest.approx(best["position"][0])
        # teaching the grasp as a pose: its fraction is the plan's
        r = c.post("/teach", json={"task": "pour", "object": "can", "pose": pose})
        assert r.status_code == 200, r.text
        pose_demo = r.json()["id"]
        names = [o["name"] for o in c.get("/objects").json()]
        assert names[:2] == ["can", "tall can"] and "pour" in c.get("/tasks").json()
        kinds = [e["kind"] for e in c.get("/history", params={"limit": 3}).json()]
        assert kinds == ["teach", "trial", "teach"]
    with gx.KnowledgeBase.open(server.kb) as kb:
        assert kb.trials()[-1]["id"] == trial_id and kb.verify() == []
        taught = {d["id"]: d for d in kb.demonstrations("pour")}[pose_demo]
        assert taught["fraction"] == pytest.approx(best["fraction"], abs=1e-6)
        last = kb.history(kind="trial", limit=1)[0].payload
        assert last["grasp"]["prototype"] == best["prototype"]  # counted as the plan's evidence


def test_a_50_mb_body_is_refused_before_it_is_read(server, request):
    server.reset_peak_rss()
    before = server.peak_rss_kib()
    # the headers alone: the server answers 413 without waiting for a byte of the body
    host, port = server.url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=10) as s:
        t0 = time.perf_counter()
        s.sendall(
            f"POST /observe?name=big HTTP/1.1\r\nHost: {host}\r\nAuthorization: Bearer {TOKEN}\r\n"
            f"Content-Type: application/octet-stream\r\nContent-Length: {FIFTY_MB}\r\n\r\n".encode()
        )
        head = s.recv(65536).decode()
        headers_only = time.perf_counter() - t0
        while chunk := s.recv(65536):  # the server closes the connection after its answer
            head += chunk.decode()
    assert head.startswith("HTTP/1.1 413"), head
    assert "PayloadTooLarge" in head and headers_only < 2.0
    # a real client sending all 50 MB: refused as fast, the server's memory does not take it
    payload = b"\0" * FIFTY_MB
    with server.client() as c:
        t0 = time.perf_counter()
        r = c.post("/observe", params={"name": "big"}, content=payload)
        sent = time.perf_counter() - t0
    assert r.status_code == 413 and "larger --max-body-mb" in r.json()["message"]
    grown_mib = (server.peak_rss_kib() - before) / 1024
    assert grown_mib < 10.0, f"the server's peak memory grew by {grown_mib:.1f} MiB"
    # a body without a length (chunked) is read up to the cap (32 MiB), then refused: the memory
    # measure sees that one
    server.reset_peak_rss()
    before = server.peak_rss_kib()
    with server.client() as c:
        chunks = (payload[i : i + (1 << 20)] for i in range(0, FIFTY_MB, 1 << 20))
        r = c.post("/observe", params={"name": "big"}, content=chunks)
    assert r.status_code == 413 and r.json()["error"] == "PayloadTooLarge"
    streamed_mib = (server.peak_rss_kib() - before) / 1024
    assert 16.0 < streamed_mib < 80.0, streamed_mib
    with gx.KnowledgeBase.open(server.kb) as kb:
        assert "big" not in [o.name for o in kb.objects()]
    report(
        request.config,
        "service, a 50 MB body",
        f"413 after the headers alone in {1e3 * headers_only:.1f} ms; with the body sent by httpx "
        f"in {1e3 * sent:.0f} ms; the server's peak memory +{grown_mib:.1f} MiB (+{streamed_mib:.0f} "
        "MiB for a chunked one, read up to the 32 MiB cap)",
    )


def test_the_docs_are_served_without_network(server):
    with server.client(None) as c:
        page = c.get("/docs")
        assert page.status_code == 200
        sources = [part.split('"')[0] for part in page.text.split('src="')[1:]]
        sources += [part.split('"')[0] for part in page.text.split('href="')[1:]]
        assert sources and all(s.startswith("/static-offline-docs/") for s in sources), sources
        for s in sources:
            assert c.get(s).status_code == 200, s
        spec = c.get("/openapi.json").json()
    assert {"/observe", "/teach", "/affords", "/plan", "/record_trial", "/history"} <= set(
        spec["paths"]
    )
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"


def test_pointcloud2_bytes_need_the_ros_reader(server):
    try:
        import gxprob.geometry.ros  # noqa: F401
    except ImportError:
        with server.client() as c:
            r = c.post("/observe", params={"name": "ros", "format": "pointcloud2"}, content=b"x")
        assert r.status_code == 501 and r.json()["error"] == "DependencyError", r.text
        assert "send the cloud as npz" in r.json()["message"]
        return
    pytest.skip("gxprob.geometry.ros is present: test_a_pointcloud2_observes_as_its_npz covers it")


def _pointcloud2(points: np.ndarray, frame_id: str) -> bytes:
    """A CDR-serialised ROS 2 sensor_msgs/msg/PointCloud2 of float32 xyz (rosbags' serialiser)."""
    typesys = pytest.importorskip("rosbags.typesys")
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    t = store.types
    xyz = np.ascontiguousarray(points, dtype=np.float32)
    fields = [t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate("xyz")]  # fmt: skip
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=frame_id
    )
    msg = t["sensor_msgs/msg/PointCloud2"](
        header=header, height=1, width=len(xyz), fields=fields, is_bigendian=False,
        point_step=12, row_step=12 * len(xyz), data=np.frombuffer(xyz.tobytes(), np.uint8),
        is_dense=True,
    )  # fmt: skip
    return bytes(store.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))


def test_a_pointcloud2_observes_as_its_npz(server):
    pytest.importorskip("gxprob.geometry.ros", reason="the ROS reader is another branch's")
    cloud = cloud_of(view(size=(0.05, 0.1)))
    camera = cloud.points - cloud.viewpoint  # in the sensor's frame: the sensor at the origin
    as_npz = io.BytesIO()
    np.savez(as_npz, points=camera.astype(np.float32))
    with server.client() as c:
        r = c.post("/observe", params={"name": "ros can", "format": "pointcloud2"},
                   content=_pointcloud2(camera, "camera_depth_optical_frame"))  # fmt: skip
        assert r.status_code == 200, r.text
        ros = r.json()
        r = c.post("/observe", params={"name": "npz can", "viewpoint": "0,0,0"},
                   content=as_npz.getvalue())  # fmt: skip
        assert r.status_code == 200, r.text
        npz = r.json()
    assert ros["viewpoint"] == [0.0, 0.0, 0.0]  # the origin of the message's frame
    for name, values in npz["object"]["attributes"].items():
        assert ros["object"]["attributes"][name] == pytest.approx(values, abs=1e-6), name


def test_the_cli_refuses_a_non_loopback_host_and_a_weak_token(tmp_path):
    def serve(*args: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "gxprob.cli", "serve", "--kb", str(tmp_path / "kb.sqlite"),
               "--create", *args]  # fmt: skip
        return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120)

    good = str(token_file(tmp_path))
    out = serve("--host", "0.0.0.0", "--token-file", good)
    assert out.returncode == 2 and "not loopback" in out.stdout and "--allow-remote" in out.stdout
    out = serve("--token-file", str(token_file(tmp_path / "..", "short")))
    assert out.returncode == 2 and "at least 16" in out.stdout
    out = serve("--token-file", str(tmp_path / "missing"))
    assert out.returncode == 2 and "no such file" in out.stdout
    assert not (tmp_path / "kb.sqlite").exists()  # refused before the knowledge base was made


def test_importing_gxprob_and_its_cli_does_not_import_fastapi():
    code = (
        "import sys, gxprob, gxprob.cli\n"
        "print(sorted(m for m in ('fastapi', 'uvicorn', 'starlette', 'httpx') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


def test_the_ros2_example_client_parses_and_calls_endpoints_that_exist(server):
    import ast
    import re

    source = (ROOT / "docs" / "examples" / "ros2_client.py").read_text()
    ast.parse(source)  # not run: there is no ROS here
    called = set(re.findall(r'"(/[a-z_]+)', source))
    with server.client(None) as c:
        paths = set(c.get("/openapi.json").json()["paths"])
    assert {"/observe", "/plan", "/record_trial"} <= called <= paths, called - paths


def test_the_swagger_ui_renders_in_a_browser_cut_off_from_the_network(server):
    sync_api = pytest.importorskip("playwright.sync_api")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("no Chromium here (Debian's chromium package)")
    refused: list[str] = []

    def only_loopback(route):
        if route.request.url.startswith(server.url):
            route.continue_()
        else:  # the page must need nothing from outside (no CDN)
            refused.append(route.request.url)
            route.abort()

    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        try:
            page = browser.new_page()
            page.route("**/*", only_loopback)
            page.goto(server.url + "/docs")
            page.wait_for_selector(".opblock-summary-path", timeout=60_000)
            shown = page.locator(".opblock-summary-path").all_inner_texts()
            authorize = page.locator(".btn.authorize").count()
        finally:
            browser.close()
    assert refused == []
    assert {"/observe", "/teach", "/plan", "/record_trial"} <= {s.strip() for s in shown}
    assert authorize == 1  # the bearer scheme's "Authorize" button


def test_the_server_answers_others_while_a_plan_runs(server):
    done: dict[str, float] = {}

    def long_plan() -> None:
        with server.client() as c:
            r = c.post("/plan", json={"object": "can", "task": "pour", "k": 1, "proposals": 4096})
        done["plan"] = time.perf_counter()
        done["status"] = r.status_code
        done["text"] = r.text

    import threading

    worker = threading.Thread(target=long_plan)
    worker.start()
    time.sleep(0.5)  # the plan has reached the knowledge base's thread
    with server.client(None) as c:
        t0 = time.perf_counter()
        assert c.get("/health").status_code == 200
        assert c.get("/objects").status_code == 401
        done["others"] = time.perf_counter()
    worker.join(300)
    assert done["status"] == 200, done["text"]
    assert done["others"] < done["plan"], "the plan ended first: make it longer"
    assert done["others"] - t0 < 1.0
