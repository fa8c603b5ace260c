"""Robustness of an ellipse from per-step successes: eq. (1)-(5) by hand."""

from __future__ import annotations

import numpy as np
import pytest

from gxprob.decomposition.robustness import (
    DIRECTIONS,
    area_difference,
    direction_probability,
    learn_threshold,
    step_success,
)
from gxprob.errors import ShapeError, ValidationError


def test_directions_match_the_simulation_sweep():
    from gxprob.sim.perturbation import DIRECTIONS as SIM_DIRECTIONS

    assert DIRECTIONS == SIM_DIRECTIONS == ("+x", "-x", "+y", "-y", "+z", "-z")


def test_eq5_step_success_by_hand():
    np.testing.assert_array_equal(step_success([0.1, 0.3, 0.5], 0.3), [1.0, 0.0, 0.0])  # strict <
    np.testing.assert_array_equal(step_success([[0.0, 0.2]], 0.25), [[1.0, 1.0]])
    with pytest.raises(ValidationError, match="threshold"):
        step_success([0.1], -1.0)
    with pytest.raises(ValidationError):
        step_success([-0.1], 0.3)


def test_area_difference_by_hand():
    shifted = np.array([[[2.0, 3.0]] * 6])  # (1, 6, 2)
    got = area_difference([2.5], shifted)
    np.testing.assert_allclose(got, np.full((1, 6, 2), 0.5))
    with pytest.raises(ShapeError, match="6, S"):
        area_difference([1.0], np.ones((1, 5, 2)))


def test_eq1_to_eq4_marginalise_the_steps_by_hand():
    p_step = np.array(
        [
            [1, 1, 0, 0],  # +x: 2 of 4 steps succeed -> 0.5
            [1, 1, 1, 1],  # -x -> 1
            [0, 0, 0, 0],  # +y -> 0
            [1, 0, 0, 0],  # -y -> 0.25
            [1, 1, 1, 0],  # +z -> 0.75
            [0.5, 0.5, 0.5, 0.5],  # -z, success rates of repeated trials -> 0.5
        ]
    )
    np.testing.assert_allclose(direction_probability(p_step), [0.5, 1.0, 0.0, 0.25, 0.75, 0.5])
    # non-uniform p(s_j | m_i, e): 0.4 + 0.3 = 0.7 for +x
    w = np.array([0.4, 0.3, 0.2, 0.1])
    np.testing.assert_allclose(direction_probability(p_step, w)[:2], [0.7, 1.0])
    # eq. (2)-(3): sum_j p(g, s_j, m_i, e) / p(m_i, e) with an arbitrary joint p(m_i, e)
    p_me = np.array([0.1, 0.2, 0.05, 0.3, 0.25, 0.1])
    joint = p_step * w[None] * p_me[:, None]  # p(g | s, m, e) p(s | m, e) p(m, e)
    np.testing.assert_allclose(joint.sum(axis=1) / p_me, direction_probability(p_step, w))
    batch = np.stack([p_step, 1.0 - p_step])  # (2, 6, 4)
    np.testing.assert_allclose(direction_probability(batch)[1], 1.0 - direction_probability(p_step))


def test_eq5_feeds_eq4():
    area = np.array([1.0])
    shifted = np.tile(np.array([1.0, 1.1, 1.3, 1.6]), (1, 6, 1))  # differences 0, .1, .3, .6
    p = direction_probability(step_success(area_difference(area, shifted), t=0.2))
    np.testing.assert_allclose(p, np.full((1, 6), 0.5))


def test_learn_threshold_is_the_largest_successful_difference():
    diff = np.array([0.1, 0.4, 0.2, 0.9])
    ok = np.array([True, True, False, False])
    t = learn_threshold(diff, ok)
    assert t > 0.4 and t == np.nextafter(0.4, 1.0)
    np.testing.assert_array_equal(step_success(diff[ok], t), [1.0, 1.0])  # training reproduced
    assert learn_threshold(diff, np.zeros(4, dtype=bool)) == 0.0
    with pytest.raises(ShapeError, match="boolean"):
        learn_threshold(diff, [1, 1, 0, 0])


def test_bad_shapes_and_values():
    with pytest.raises(ShapeError, match="6, S"):
        direction_probability(np.ones((5, 3)))
    with pytest.raises(ValidationError, match="\\[0, 1\\]"):
        direction_probability(np.full((6, 3), 1.5))
    with pytest.raises(ValidationError, match="sum"):
        direction_probability(np.ones((6, 2)), [0.5, 0.6])
