"""What imperfect sensing does to the energy, and the margin that restores a guarantee.

Let agent i apply the avoidance term at its readings ``p~_ij`` (:mod:`lagav_env.control.faults`)
instead of the true ``p_ij = q_i - q_j``, and write ``g(p) = dV^a/dp`` (eq. 11). The set-point
shield's ``W = V + sum_i B_i`` (eq. 18 plus the banks) and the tank shield's ``W`` then obey, in
continuous time, with ``rho`` the refill share of the damping's dissipation,

    dW/dt = sum_i q_i' . sum_j (g(p_ij) - g(p~_ij)) - (1 - rho) sum_i kappa_i ||q_i'||^2 / mubar_i,

since every other term cancels exactly as with perfect sensing (the bank or tank is credited with
the damping's dissipation, at the share ``rho``, and pays for everything else). Per kernel step
``dt`` the rise is therefore at most ``dt sum_i ||q_i'|| c_i`` (plus the O(dt^2) discretisation the
perfect-sensing margin already covers), where ``c_i`` bounds ``sum_j ||g(p_ij) - g(p~_ij)||``:

* ``g`` is continuous, ``||g|| <= 1`` (Prop. 3.4), and Lipschitz with constant
  ``L(d) = max(1/(R - h), 1/d)`` where every distance on the segment is ``>= d``;
* **noise** ``||e_ij|| <= sigma`` and **delay** ``k`` steps (``||q_j(t) - q_j(t - k dt)|| <=
  k dt vbar``) give ``||p~_ij - p_ij|| <= eps = sigma + k dt vbar``, so each pair adds at most
  ``min(2, L(r - eps) eps)`` while pairs are more than ``r`` apart, and only the neighbours read
  within ``R``, i.e. truly within ``R + eps``, count: at most ``K(R + eps)`` of them (the valid
  packing bound);
* **dropout** leaves out ``g(p_ij)`` whole: up to 1 per missed pair per step, at a random count
  that is not bounded in probability over an episode (every neighbour can be missed at once, the
  swarm then runs without avoidance), so no margin gives a guarantee: it is measured instead.

While ``W <= W* = (R + h)/2 - r`` every speed obeys ``||q_i'||^2 <= vbar_i^2 = 2 mubar_i W* /
lam_lo_i`` and every pair is more than ``r`` apart. Bounding ``||q_i'|| c_i`` by ``vbar_i c_i``, or
with ``rho < 1`` by its maximum over the speed against the residual damping, ``mubar_i c_i^2 / (4
(1 - rho) kappa_i)``, gives a rise rate ``rho_W`` that holds as long as the barrier does. The
**robust margin** for a horizon ``T`` is the reserve ``T rho_W`` added to the certificate's left
side (``W(0) + reserve < W*``): then W cannot reach the barrier before T, no pair comes within r,
and the readings, more than ``r - eps`` apart, keep the avoidance force inside the actuation
split if ``mubar`` is valid for ``K(R + eps)`` neighbours. It is a worst case (the error aligned
with every velocity at every step): the measured rises are far below it (docs/faults.md).
"""

from __future__ import annotations

import math

import numpy as np

from lagav_env.control.faults import Sensor
from lagav_env.control.packing import nbar_valid
from lagav_env.params import SwarmParams


def speed_bound(params: SwarmParams) -> np.ndarray:
    """``vbar_i = sqrt(2 mubar_i W* / lam_lo_i)`` (N,): the speeds ``W <= W*`` allows."""
    barrier = 0.5 * (params.R + params.h) - params.r
    lam_lo = np.array([a.vehicle.lam_lo for a in params.agents])
    return np.sqrt(2 * params.mubar * barrier / lam_lo)


def reading_error(params: SwarmParams, sensor: Sensor, dt: float) -> float:
    """``eps = sigma + k dt max_j vbar_j``: the largest ``||p~_ij - p_ij||`` of a reading."""
    return sensor.noise + sensor.delay * dt * float(speed_bound(params).max())


def fault_premises(params: SwarmParams, sensor: Sensor, dt: float) -> dict[str, bool]:
    """The premises of the robust margin: no dropout, readings closer than ``r`` to the truth, and
    ``mubar`` valid for the ``K(R + eps)`` neighbours that can be read within R."""
    eps = reading_error(params, sensor, dt)
    premises = {"no sensing dropout": sensor.dropout == 0, "reading error eps < r": eps < params.r}
    if math.isfinite(eps):
        count = min(nbar_valid(params.R + eps, params.r, params.n), params.N - 1)
        valid = np.array([a.eps * a.mu / (count + a.beta) for a in params.agents])
        premises["mubar valid for the neighbours read within R"] = bool(
            np.all(params.mubar <= valid * (1 + 1e-12))
        )
    return premises


def rise_rate(params: SwarmParams, sensor: Sensor, dt: float, refill: float) -> float:
    """The largest ``dW/dt`` bounded noise and delay can cause (module docstring); ``inf`` when no
    bound exists (dropout, or ``eps >= r``), 0 for perfect sensing."""
    if sensor.dropout > 0:
        return math.inf
    eps = reading_error(params, sensor, dt)
    if eps == 0:
        return 0.0
    if eps >= params.r:
        return math.inf
    slope = max(1.0 / (params.R - params.h), 1.0 / (params.r - eps))
    count = min(nbar_valid(params.R + eps, params.r, params.n), params.N - 1)
    c = count * min(2.0, slope * eps)
    rate = speed_bound(params) * c
    if refill < 1:
        kappa = params.column("kappa")
        rate = np.minimum(rate, params.mubar * c**2 / (4 * (1 - refill) * kappa))
    return float(rate.sum())


def fault_reserve(params: SwarmParams, sensor: Sensor, dt: float, refill: float, horizon: float) -> float:
    """The robust margin: ``horizon * rise_rate``, the most W can rise over ``horizon`` seconds."""
    rate = rise_rate(params, sensor, dt, refill)
    return 0.0 if rate == 0 else rate * horizon
