"""The studio in a real headless Chromium (Debian's ``chromium``, driven by Playwright): start
``gxprob studio`` on a free loopback port with a temporary knowledge base, pick an object, plan,
put the hand on a planned grasp, teach it, run a trial, label an object, load a bad file, and see
a second tab pick up the teaching on refresh; then the knowledge base holds what was taught and
verifies, and the screenshot's 3D canvas is not blank."""

from __future__ import annotations

import io
import os
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import gxprob as gx
from gxprob.geometry.synthetic import Primitive, primitive_view

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
#: Without the background-networking flags Chromium's own connections are refused by a closed
#: network, and it stalls; a fresh --user-data-dir is Playwright's persistent context's folder.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SPRAY = "cleaning spray cylinder"
WAIT_MS = 90_000  # a busy 2-core machine renders WebGL in software

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def studio(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    """A running ``gxprob studio`` on a knowledge base with the paper2014 pack and a test mug."""
    pytest.importorskip("viser", reason="the studio needs viser (pip install 'gxprob[studio]')")
    pytest.importorskip(
        "playwright.sync_api", reason="the browser test needs pip install playwright"
    )
    if not CHROMIUM.exists():
        pytest.skip("no /usr/bin/chromium: apt-get install chromium chromium-driver (Debian)")
    path = tmp_path / "kb.sqlite"
    with gx.KnowledgeBase.open(path) as kb:
        kb.load_pack("paper2014")
        kb.observe(primitive_view(Primitive.cylinder(0.035, 0.12), seed=0), "test mug")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "COLUMNS": "300"}
    cmd = [sys.executable, "-m", "gxprob.cli", "studio", "--kb", str(path)]
    proc = subprocess.Popen(
        [*cmd, "--host", "127.0.0.1", "--port", str(_free_port())],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        url = None
        deadline = time.monotonic() + 120.0
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            found = [re.search(r"studio on (http://\S+)", line) for line in list(lines)]
            url = next((m.group(1) for m in found if m), None)
            time.sleep(0.2)
        assert url, "gxprob studio did not start:\n" + "".join(lines)
        yield url, path
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(timeout=10)
        proc.stdout.close()
    output = "".join(lines)
    assert "Traceback" not in output, output  # no action of the page crashed


def _browser(playwright, folder: Path):
    return playwright.chromium.launch_persistent_context(
        str(folder),
        executable_path=str(CHROMIUM),
        args=FLAGS,
        headless=True,
        viewport={"width": 860, "height": 600},
    )


def _text(page, text: str):
    page.get_by_text(text).first.wait_for(timeout=WAIT_MS)


def _pick(page, name: str) -> None:
    page.get_by_label("object", exact=True).click()
    page.get_by_role("option", name=name, exact=True).click()
    _text(page, f"showing {name}")


def _upload(page, name: str, content: bytes) -> None:
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="load cloud file").click()
    mime = "application/octet-stream"
    chooser.value.set_files(files=[{"name": name, "mimeType": mime, "buffer": content}])


def _scene_ply(folder: Path) -> bytes:
    """A 6 x 6 x 12 cm box on a table, as a PLY file (points and the viewpoint)."""
    obj = primitive_view(Primitive("box", (0.06, 0.06, 0.12)), seed=1)
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, (6000, 2)), np.zeros(6000)]
    cloud = gx.PointCloud(np.r_[obj.points, table], viewpoint=obj.viewpoint)
    return cloud.to_file(folder / "scene.ply").read_bytes()


def _canvas_not_blank(page, out: Path) -> None:
    from PIL import Image

    page.screenshot(path=str(out))
    box = page.locator("canvas").first.bounding_box()
    assert box and box["width"] > 100 and box["height"] > 100
    shot = np.asarray(Image.open(io.BytesIO(out.read_bytes())).convert("RGB"), dtype=np.float64)
    x0, y0 = int(box["x"]), int(box["y"])
    region = shot[y0 : y0 + int(box["height"]), x0 : x0 + int(box["width"]) - 420]  # not the panel
    assert region.std() > 10.0, f"the 3D canvas looks blank: {out}"
    coloured = (region.max(axis=2) - region.min(axis=2)) > 80  # the points and hands, not the grid
    assert coloured.sum() > 500, f"the 3D canvas shows no object or hand: {out}"


def _fields(page, label: str):
    """The inputs of the panel row labelled ``label`` (viser's text fields' labels name no input)."""
    row = page.locator("label", has_text=label).first
    return row.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]//input")


def _raise_hand(page, dz: float) -> float:
    """Type the hand's height ``dz`` (m) higher into its position fields; returns the new z."""
    z_field = _fields(page, "hand position (m)").nth(2)
    z = round(float(z_field.input_value()) + dz, 4)
    z_field.fill(f"{z}")
    z_field.press("Tab")
    _text(page, "the hand moved to")
    return z


def _teach_through_the_page(page, other) -> float:
    page.get_by_role("button", name="label not afforded").click()  # the latest object, shown
    _text(page, "test mug does not afford pour")
    _pick(page, SPRAY)
    page.get_by_role("button", name="plan", exact=True).click()
    _text(page, f"grasps on {SPRAY} for pour")
    page.get_by_role("button", name="hand to grasp").click()
    _text(page, "the hand is at grasp #1")
    raised = _raise_hand(page, 0.01)
    page.get_by_role("button", name="teach for pour").click()
    _text(page, "grasped for pour at fraction")
    page.get_by_role("button", name="run trial").click()
    _text(page, "stage reached")
    # the other tab sees this tab's teaching on its next refresh
    other.get_by_role("button", name="refresh").click()
    _text(other, f"taught {SPRAY}: pour afforded at")
    _text(other, "taught test mug: pour not afforded")
    return raised


def test_teach_a_grasp_and_a_label_through_the_page(studio, tmp_path: Path) -> None:
    from playwright import sync_api

    url, path = studio
    with sync_api.sync_playwright() as pw:
        browser = _browser(pw, tmp_path / "chromium")
        try:
            page, other = browser.new_page(), browser.new_page()
            requested: list[str] = []
            page.on("request", lambda request: requested.append(request.url))
            for tab in (page, other):  # both load at once
                tab.goto(url, wait_until="commit")
            for tab in (page, other):
                _text(tab, "showing test mug")
            raised = _teach_through_the_page(page, other)
            _upload(page, "broken.ply", b"not a cloud")
            _text(page, "error: broken.ply")
            assert "Traceback" not in page.content()
            name = _fields(page, "name of a loaded cloud").first
            name.fill("juice box")
            name.press("Tab")
            _upload(page, "scene.ply", _scene_ply(tmp_path))
            _text(page, "observed juice box from scene.ply")
            _text(page, "juice box: 1 view(s)")  # its attributes are shown
            _canvas_not_blank(page, tmp_path / "studio.png")
            # the page needs nothing but the studio: viser's client ships in its wheel
            local = (url.rstrip("/"), url.replace("http", "ws", 1).rstrip("/"), "data:", "blob:")
            assert requested and all(u.startswith(local) for u in requested), requested
        finally:
            browser.close()
    with gx.KnowledgeBase.open(path) as kb:
        taught = [d for d in kb.demonstrations("pour") if d["source"] is None]
        grasp = next(d for d in taught if d["object"] == SPRAY)
        assert grasp["afforded"] and grasp["fraction"] is not None
        label = next(d for d in taught if d["object"] == "test mug")
        assert not label["afforded"] and label["fraction"] is None
        taught_pose = np.asarray(kb.history(kind="teach")[-1].payload["pose"])
        assert taught_pose[2, 3] == pytest.approx(raised, abs=1e-3)  # the typed height
        kinds = [e.kind for e in kb.history()[-4:]]
        assert kinds == ["teach", "teach", "trial", "observe"]
        names = [o.name for o in kb.objects()]
        assert "loaded object" not in names  # the bad file wrote nothing
        assert names[-1] == "juice box"  # the scene file, segmented: the table is gone
        assert kb.object("juice box").frame.length == pytest.approx(0.12, abs=0.02)
        assert kb.verify() == []
