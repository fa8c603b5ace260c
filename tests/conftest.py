"""Shared test fixtures and the marker for tests that need ../shared."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("GXPROB_SHARED", ROOT.parent / "shared"))
YCB = SHARED / "datasets" / "ycb"


def require_ycb() -> Path:
    """The YCB folder, or skip the test with the reason."""
    if not YCB.is_dir():
        pytest.skip(f"needs the YCB objects at {YCB} (../shared is absent in this checkout)")
    return YCB


@pytest.fixture
def ycb_dir() -> Path:
    return require_ycb()
