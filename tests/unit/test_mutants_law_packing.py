"""Known answers at the boundaries of :mod:`lagav_env.control.law` (and one error of
:mod:`lagav_env.control.packing`), written to kill what
``bench/mutation.py`` left alive (see docs/mutation.md).

A pair exactly ``r`` apart is inside the avoidance region (``close`` counts ``d <= r``); a row
of agents ``5`` apart with ``r = 5 < h = 6 < R = 8`` has every neighbouring pair on the inner
piece of eq. (10), ``V^a = (R + h)/2 - d = 2``, and pushing apart with the unit slope of eq. (11).
The same row is summed by the all-pairs loop (3 agents) and by the cell list (40 agents).
"""

from __future__ import annotations

import numpy as np
import pytest

from lagav_env.control.law import avoidance_sum
from lagav_env.control.packing import _ceil, _floor, mn
from lagav_env.neighbors import use_cells

R, H, RMIN = 8.0, 6.0, 5.0


def summed(q):
    N, n = q.shape
    grad, nearest, close = np.full((N, n), np.nan), np.full(N, np.nan), np.full(N, -1, dtype=np.int64)
    pair_sum = avoidance_sum(q, R, H, RMIN, grad, nearest, close)
    return pair_sum, grad, nearest, close


@pytest.mark.parametrize("N", [3, 40])
def test_a_row_exactly_r_apart_is_close_on_the_inner_piece(N):
    assert use_cells(N, 2) == (N == 40)  # both paths of avoidance_sum
    q = np.array([[RMIN * i, 0.0] for i in range(N)])  # distances 5 exactly (sqrt(25))
    pair_sum, grad, nearest, close = summed(q)
    assert pair_sum == (N - 1) * ((R + H) / 2 - RMIN)  # eq. (10), inner piece; the next pairs are 10 > R
    expected = np.zeros((N, 2))
    expected[0, 0], expected[-1, 0] = 1.0, -1.0  # eq. (11): s = -1 times the unit vector to the neighbour
    np.testing.assert_allclose(grad, expected, rtol=0, atol=1e-15)  # the inner agents' two pushes cancel
    np.testing.assert_array_equal(nearest, RMIN)
    np.testing.assert_array_equal(close, [1] + [2] * (N - 2) + [1])  # d = r counts as close


@pytest.mark.parametrize("N", [3, 40])
def test_pairs_on_the_ramp_are_summed_but_not_close(N):
    """Spacing 7 (h <= d < R): ``V^a = (d - R)^2 / (2 (R - h)) = 1/4``, slope ``(d - R)/(R - h) = -1/2``."""
    q = np.array([[7.0 * i, 0.0] for i in range(N)])
    pair_sum, grad, nearest, close = summed(q)
    assert pair_sum == (N - 1) * 0.25
    expected = np.zeros((N, 2))
    expected[0, 0], expected[-1, 0] = 0.5, -0.5
    np.testing.assert_allclose(grad, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(nearest, 7.0)
    np.testing.assert_array_equal(close, 0)


@pytest.mark.parametrize("n", [0, 1])
def test_a_dimension_below_two_is_named_first(n):
    """``mn`` checks the dimension before the radii (eqs. 12-13 need ``n >= 2``): with both wrong the
    error names the dimension (killed packing.py:74, ``n < 2`` dropped or moved to ``n < 1``, which
    left the dimension to ``sigma`` after the radius check)."""
    with pytest.raises(ValueError, match="dimension n must be an integer >= 2"):
        mn(1.0, 1.0, n)  # L < 2 l as well


def test_the_integer_tolerance_is_relative():
    """``_ceil`` and ``_floor`` treat ``x`` within ``1e-9 max(1, |x|)`` of an integer as that integer:
    at 1e9 that is within 1 (killed packing.py:84, ``max`` -> ``min``: an absolute 1e-9), near 0
    within 1e-9 (``max(0, |x|)``: a purely relative tolerance, nothing near 0)."""
    assert _ceil(1e9 + 0.5) == 10**9
    assert _floor(1e9 - 0.5) == 10**9
    assert _ceil(1e-10) == 0 and _floor(-1e-10) == 0
    assert _ceil(2.5) == 3 and _floor(2.5) == 2  # far from an integer at this scale


def test_the_integer_tolerance_includes_its_edge():
    """A value exactly ``1e-9`` from an integer (near 0, where the tolerance is absolute) is that
    integer: the comparison is ``<=`` (``<`` would round 1e-9 up to 1)."""
    assert _ceil(1e-9) == 0 and _floor(-1e-9) == 0
    assert _ceil(1.1e-9) == 1
