"""Known answers of the set-point rules (lagav_env.control.setpoint) at the exact inputs the
sampled tests of test_setpoint.py never draw: the plateau of the arctan cone, where every move is
affordable, and eq. (22)'s rotation of an offset of length exactly 1."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lagav_env.control.objective import objective_value
from lagav_env.control.setpoint import budget_distance, deadlock_rotate


def test_far_out_on_the_cones_plateau_every_move_is_affordable():
    # k d0 = pi/2 * 1e20: atan(k d0) rounds to pi/2 and V^o(d0) to alpha, its supremum, so no move
    # can raise V^o by the budget (the tangent of the rounded pi/2 would give a finite, wrong reach)
    d0 = 1e20
    assert objective_value(d0, 1.0, 1.0) == 1.0
    assert budget_distance(d0, -d0, 1.0, 1.0, 1e-30) == math.inf


@pytest.mark.parametrize("c", [np.array([1.0, 0.0]), np.array([0.6, -0.8])])
def test_eq22_turns_an_offset_of_unit_length(c):
    # in 2-D ||w|| = ||c||, here exactly 1: the rotation still turns by kappa^o dt
    q = np.array([[3.0, -2.0]])
    qo = q - c
    angle = deadlock_rotate(q, qo, 0, 2.0, 0.05, np.empty((2, 2)))
    assert angle == pytest.approx(0.1, rel=1e-15)
    turned = q[0] - qo[0]
    assert np.linalg.norm(turned) == pytest.approx(1.0, rel=1e-15)
    assert turned @ c == pytest.approx(math.cos(0.1), rel=1e-14)


def test_eq22_has_no_direction_in_one_dimension():
    # eq. (22)'s w is 0 for every c in 1-D: the set-point stays and the angle is 0 (not NaN)
    q = np.array([[2.0]])
    qo = np.array([[0.5]])
    assert deadlock_rotate(q, qo, 0, 2.0, 0.05, np.empty((2, 1))) == 0.0
    np.testing.assert_array_equal(qo, [[0.5]])
