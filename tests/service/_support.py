"""Helpers of the service tests: a real ``gxprob serve`` in a child process on a free loopback
port, real httpx clients, and small views to observe.

The server runs as the user runs it (``python -m gxprob.cli serve --kb ... --token-file ...``),
so the tests see the CLI's checks, uvicorn's HTTP handling and the process's own memory.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import httpx
import pytest

from gxprob.geometry.pointcloud import PointCloud
from gxprob.geometry.synthetic import Primitive, primitive_view

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "test-token-0123456789abcdef"
START_TIMEOUT_S = 120.0


@cache
def view(kind: str = "cylinder", size: tuple[float, ...] = (0.033, 0.12), seed: int = 0) -> bytes:
    """The npz bytes of a ray-cast Kinect view of a primitive (points and viewpoint, no normals);
    ``size`` is a box's extents or a cylinder's (radius, height)."""
    prim = Primitive.box(size) if kind == "box" else Primitive.cylinder(*size)
    cloud = primitive_view(prim, elevation=math.radians(15.0), seed=seed)
    return cloud.to_bytes()


def cloud_of(data: bytes) -> PointCloud:
    return PointCloud.from_bytes(data)


def free_port() -> int:
    """A port no one listens on now (the server binds it right after)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def token_file(folder: Path, token: str = TOKEN) -> Path:
    path = folder / "token"
    path.write_text(token + "\n")
    path.chmod(0o600)
    return path


@dataclass
class Server:
    """A running server: its base URL, process and log."""

    url: str
    kb: str
    process: subprocess.Popen
    log: Path

    def client(self, token: str | None = TOKEN, timeout: float = 120.0) -> httpx.Client:
        headers = {} if token is None else {"Authorization": f"Bearer {token}"}
        return httpx.Client(base_url=self.url, headers=headers, timeout=timeout)

    def reset_peak_rss(self) -> None:
        """Reset the process's peak resident memory to its current one (Linux clear_refs 5)."""
        Path(f"/proc/{self.process.pid}/clear_refs").write_text("5")

    def peak_rss_kib(self) -> int:
        """The server process's peak resident memory (VmHWM, KiB)."""
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
        raise AssertionError("no VmHWM in /proc/PID/status")


@contextmanager
def running_server(kb: str, folder: Path, *extra: str) -> Iterator[Server]:
    """``gxprob serve --kb KB`` in a child process until the block ends (then Ctrl-C, as a user)."""
    port = free_port()
    log = folder / f"server-{port}.log"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "gxprob.cli", "serve", "--kb", kb, "--port", str(port),
           "--token-file", str(token_file(folder)), *extra]  # fmt: skip
    with log.open("wb") as out:
        process = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
    server = Server(f"http://127.0.0.1:{port}", kb, process, log)
    try:
        _wait_until_up(server)
        yield server
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(10)


def _wait_until_up(server: Server) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if server.process.poll() is not None:
            pytest.fail(
                f"the server exited with {server.process.returncode}:\n{server.log.read_text()}"
            )
        try:
            if httpx.get(server.url + "/health", timeout=2.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    pytest.fail(
        f"the server did not answer /health in {START_TIMEOUT_S} s:\n{server.log.read_text()}"
    )
