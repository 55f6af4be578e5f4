"""Known answers of eqs. (5), (8), (10), (11) at their corners, written to kill what
``bench/mutation.py`` left alive (see docs/mutation.md).

At ``d = 0`` (coincident agents, an agent on its set-point) both gradients are taken as 0, the
least-norm element of the cone's subdifferential: the *scale* ``s(d) / d`` returned there is 0 too,
not merely multiplied by a zero vector. At the breakpoints ``d = h`` and ``d = R`` the pieces of
eq. (10) and of its slope agree, which is why the comparisons there may go either way.
"""

from __future__ import annotations

import math

import pytest

from lagav_env.control.avoidance import avoidance_scale, avoidance_slope, avoidance_value
from lagav_env.control.objective import objective_scale, objective_slope

R, H = 6.0, 4.0


def test_the_scales_are_zero_at_zero_distance():
    assert avoidance_scale(0.0, R, H) == 0.0
    assert objective_scale(0.0, 1.5, 2.0) == 0.0


@pytest.mark.parametrize("d", [0.25, 1.0, 3.0])
def test_the_scales_are_slope_over_distance_on_the_cones(d):
    """Below h the avoidance slope is -1 (eq. 11); near its set-point the objective's is eq. (8)'s
    ``4 alpha^2 beta / (4 alpha^2 + beta^2 pi^2 d^2)``, here with ``alpha = pi / 2`` and ``beta = 1``:
    ``1 / (1 + d^2)``."""
    assert avoidance_scale(d, R, H) == pytest.approx(-1.0 / d, rel=1e-15)
    slope = 1.0 / (1.0 + d * d)
    assert objective_slope(d, math.pi / 2, 1.0) == pytest.approx(slope, rel=1e-14)
    assert objective_scale(d, math.pi / 2, 1.0) == pytest.approx(slope / d, rel=1e-14)


def test_the_pieces_agree_at_the_breakpoints():
    """Eq. (10) at d = h: ``(h - R)^2 / (2 (R - h)) = (R + h)/2 - h = 1``; slope -1 from both sides.
    At d = R: value and slope 0 from both sides."""
    assert avoidance_value(H, R, H) == 1.0 == 0.5 * (R + H) - H
    assert avoidance_slope(H, R, H) == -1.0
    assert avoidance_value(R, R, H) == 0.0 == (R - R) ** 2 / (2 * (R - H))
    assert avoidance_slope(R, R, H) == 0.0
