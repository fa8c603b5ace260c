"""Crafted npz files (issue 18): size bombs are refused from their zip directory and array headers,
before anything is decompressed, in cloud files, in a pack's views and parts and in the clouds
stored in a knowledge base. Each is refused within 1 s, with little memory, by a message naming the
file and none of its content.
"""

from __future__ import annotations

import io
import shutil
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

import gxprob as gx
from gxprob.errors import FileFormatError, PackError
from gxprob.geometry.cloud_io import MAX_CLOUD_POINTS
from gxprob.knowledge import schema
from gxprob.knowledge.packs import read_part

ROOT = Path(gx.__file__).resolve().parent.parent
SECRET = "the-secret-token-7f3a"


def _npz(members: dict[str, tuple[tuple[int, ...], int]], dtype: str = "<f4") -> bytes:
    """A deflated npz whose members declare ``shape`` and hold that many zero bytes plus ``pad``:
    honest zip sizes and CRCs, so numpy would inflate it all."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, (shape, pad) in members.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as m:
                header = {"descr": dtype, "fortran_order": False, "shape": shape}
                np.lib.format.write_array_header_1_0(m, header)
                left = int(np.prod(shape)) * np.dtype(dtype).itemsize + pad
                chunk = bytes(1 << 20)
                while left > 0:
                    m.write(chunk[:left])
                    left -= len(chunk)
    return buf.getvalue()


BOMBS = {
    # 4M + 1 points: 48 MB inflated from 0.2 MB (the 0.93 MB file held 40M points)
    "too many points": (_npz({"points": ((MAX_CLOUD_POINTS + 1, 3), 0)}), "n at most"),
    # 25 junk members of 4 MB each, one of them named with a secret
    "junk members": (
        _npz({f"{SECRET}{i}" if i == 7 else f"junk{i}": ((1 << 20,), 0) for i in range(25)}),
        "an npz of 25 members",
    ),
    # a small array in a member that inflates to 128 MB
    "padded member": (
        _npz({"points": ((100, 3), 128 << 20)}),
        "refused before decompressing",
    ),
    # an unknown member name (the secret) beside the points
    "foreign member": (
        _npz({"points": ((10, 3), 0), SECRET: ((10, 3), 0)}),
        "expected arrays",
    ),
    "object dtype": (_npz({"points": ((10, 3), 0)}, dtype="|O"), "dtype"),
    "wrong shape": (_npz({"points": ((10, 7), 0)}), "declares the shape"),
}


def _refused(call, error=FileFormatError, match: str = "") -> str:
    """``call()``'s error message, checked to come within 1 s and 16 MB of allocations."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(error, match=match) as caught:
            call()
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert elapsed < 1.0
    assert peak < 16 << 20, f"{peak / 1e6:.0f} MB allocated"
    said = str(caught.value)
    assert SECRET not in said
    return said


@pytest.mark.parametrize("case", sorted(BOMBS))
def test_an_npz_bomb_file_is_refused_before_decompressing(tmp_path, case):
    data, match = BOMBS[case]
    path = tmp_path / "view.npz"
    path.write_bytes(data)
    said = _refused(lambda: gx.PointCloud.from_file(path), match=match)
    assert str(path) in said


@pytest.mark.parametrize("case", sorted(BOMBS))
def test_an_npz_bomb_in_stored_bytes_is_refused(case):
    data, match = BOMBS[case]
    said = _refused(lambda: gx.PointCloud.from_bytes(data), match=match)
    assert "the stored cloud" in said


def test_a_bomb_stored_in_a_knowledge_base_is_refused_on_read(location, can):
    _, url = location
    with gx.KnowledgeBase.open(url) as kb:
        kb.observe(can, "can")
        with kb._store.engine.begin() as conn:  # behind gxprob's back
            conn.execute(schema.views.update().values(cloud=BOMBS["too many points"][0]))
    with gx.KnowledgeBase.open(url) as kb:
        _refused(lambda: kb.view("can"), match="n at most")
        assert any("differs from the digest" in p for p in kb.verify())


@pytest.fixture
def pack(tmp_path):
    dest = tmp_path / "pack"
    shutil.copytree(ROOT / "kb" / "paper2014", dest)
    return dest


@pytest.mark.parametrize("case", ["too many points", "junk members", "padded member"])
def test_an_npz_bomb_as_a_pack_view_imports_nothing(pack, case):
    view = next((pack / "views").glob("*.npz"))
    view.write_bytes(BOMBS[case][0])
    with gx.KnowledgeBase.open() as kb:
        said = _refused(lambda: kb.load_pack(pack), error=PackError, match=BOMBS[case][1])
        assert view.name in said
        assert kb.objects() == [] and kb.history() == []


def test_an_npz_bomb_as_a_pack_part_is_refused(tmp_path):
    part = tmp_path / "part.npz"
    part.write_bytes(
        _npz(
            {
                "points": ((200_000, 3), 0),
                "normals": ((200_000, 3), 0),
                "weights": ((200_000,), 0),
                "bandwidths": ((2,), 0),
            }
        )
    )
    said = _refused(lambda: read_part(part), error=PackError, match="n at most")
    assert str(part) in said
