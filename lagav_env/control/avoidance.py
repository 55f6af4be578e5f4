"""Collision avoidance, eqs. (9)-(11).

For a pair at distance ``d = ||q_i - q_j||`` with sensing radius ``R`` and full-avoidance
radius ``h`` (``r <= h < R``):

* eq. (10): ``V^a = 0`` for ``d >= R``; ``(d - R)^2 / (2 (R - h))`` for ``h <= d < R``;
  ``(R + h)/2 - d`` for ``d < h``. It is continuous, bounded by ``(R + h)/2``, symmetric in i, j;
* eq. (11): ``dV^a/dq_i = s(d) (q_i - q_j) / d`` with slope ``s = dV^a/dd`` equal to 0, ``(d - R)/(R - h)``
  or ``-1`` on the three pieces, so ``||dV^a/dq_i|| <= 1`` (Prop. 3.4) and the gradient is
  continuous at ``d = h`` and ``d = R``;
* eq. (9): ``u^a_i = -mubar_i sum_j dV^a_ij/dq_i``.

Coincident agents (``d = 0``), where eq. (11) is undefined: the gradient is taken as 0, the
least-norm element of the subdifferential of the cone ``(R + h)/2 - d`` at its apex. The
simulator rejects coincident initial states; in certified modes ``d > r > 0`` throughout.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def avoidance_value(d, R, h):
    """Eq. (10): avoidance function of one pair at distance ``d``."""
    if d >= R:
        return 0.0
    if d < h:
        return 0.5 * (R + h) - d
    return (d - R) * (d - R) / (2.0 * (R - h))


@njit(cache=True)
def avoidance_slope(d, R, h):
    """``dV^a/dd`` of eq. (10): 0 beyond R, ``(d - R)/(R - h)`` on [h, R), -1 below h."""
    if d >= R:
        return 0.0
    if d < h:
        return -1.0
    return (d - R) / (R - h)


@njit(cache=True)
def avoidance_scale(d, R, h):
    """Eq. (11) as ``dV^a/dq_i = avoidance_scale(d) * (q_i - q_j)``: ``s(d) / d``, 0 at ``d = 0``."""
    return avoidance_slope(d, R, h) / d if d > 0.0 else 0.0


@njit(cache=True)
def avoidance_gradient(qi, qj, R, h, out):
    """Eq. (11): ``out = dV^a_ij/dq_i = s(d) (q_i - q_j) / d``; returns ``d`` (0 gradient at d = 0)."""
    d = 0.0
    for k in range(qi.shape[0]):
        d += (qi[k] - qj[k]) ** 2
    d = math.sqrt(d)
    scale = avoidance_scale(d, R, h)
    for k in range(qi.shape[0]):
        out[k] = scale * (qi[k] - qj[k])
    return d
