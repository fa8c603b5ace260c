"""The headline claims on objects that chose nothing (issue 16 item 5): both planners, with execution
noise (3 mm, 5 degrees), on procedural objects that no training, tuning or design choice looked
at, each asserting a floor on the lower end of its Wilson 95 % interval with a margin of several
trials.

Reporting sets (never used to choose anything; do not tune on them): ``procedural:250-269`` for
the task planner and ``procedural:400-459`` for the decomposition. The design-selection sets are
the pack and the eight YCB objects of ``tests/planning/test_sim_execution.py`` (the planner) and
the 17 held-out objects of ``tests/decomposition/test_table2.py`` (the camera rig): their tests
guard against regressions, they do not measure generality.

Measured (session 7): the planner 41 / 60 (68.3 %, [55.8, 78.7]); the decomposition 47 / 60
lifted and held (78.3 %, [66.4, 86.9]), 54 / 60 past closing, 59 / 60 planned.
"""

from __future__ import annotations

import pytest

from gxprob.evaluation import evaluate

PLANNER_SET = "procedural:250-269"
DECOMPOSITION_SET = "procedural:400-459"


@pytest.mark.slow
def test_the_task_planner_on_unseen_objects(tmp_path):
    summary, _ = evaluate("planner", [PLANNER_SET], tmp_path, seeds=1, workers=2, figures=False)
    r = summary.overall
    assert r.n == 60 and not summary.skipped
    # floor 0.44 on the lower end (34 of 60); measured 41 of 60 (lower end 0.558): 7 trials of margin
    assert r.interval[0] >= 0.44, str(r)
    assert all(t.k >= 8 for t in summary.by_task.values()), summary.by_task  # each task 12-15 / 20


@pytest.mark.slow
def test_the_decomposition_on_unseen_objects(tmp_path):
    summary, _ = evaluate(
        "decomposition", [DECOMPOSITION_SET], tmp_path, pairs=2, workers=2, figures=False
    )
    r = summary.overall
    assert r.n == 60 and not summary.skipped
    # floor 0.55 on the lower end (41 of 60); measured 47 of 60 (lower end 0.664): 6 of margin
    assert r.interval[0] >= 0.55, str(r)
    assert summary.planned.k >= summary.ellipse.k >= r.k
    # floor 0.77 (53 of 60); measured 59 of 60 (lower end 0.911)
    assert summary.planned.interval[0] >= 0.77, str(summary.planned)
