"""Issue 14's new-shape-family item in PyBullet: one grasp taught on the knob of a lid makes the top
plan succeed on another lid, never taught, where it failed before (tests/knowledge/_new_family.py
builds both lids and measures).

Measured (session 7, ``scripts/new_family_eval.py lid store``): the test lid's store 0 -> 11 of 16
fresh scene seeds (Wilson 95 %: [0, 19] % -> [44, 86] %). Before, the top plans grasp the plate's
rim, which the hand cannot close on, and meet the table or the plate on the approach; after, the
taught prototype scores the knob from above highest. Not in this test: the shake, where the
built-in dictionary already takes the knob (13 -> 11 of 16).
"""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_a_taught_knob_grasp_carries_to_another_lid(tmp_path) -> None:
    from tests.knowledge._new_family import lid_gain

    r = lid_gain("store", str(tmp_path))
    assert r["taught_trial"] and len(r["opened"]) == 1, r  # the demonstration holds and is new
    assert r["before"] <= r["n"] // 4, r  # measured 0 of 16: the built-in dictionary fails
    # measured 11 of 16; floor 8 (half), three trials below the measurement
    assert r["after"] >= r["n"] // 2 and r["after"] - r["before"] >= 6, r
    assert r["verify"] == [], r
