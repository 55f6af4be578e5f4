"""Objective (set-point) control, eqs. (4), (5) and (8).

All functions act on one agent at distance ``d = ||q - q^o||`` from its set-point. With
``k = beta pi / (2 alpha)``:

* eq. (5): ``V^o = (2 alpha / pi) atan(k d)``, so ``0 <= V^o < alpha`` (Props. 3.1-3.2);
* eq. (8): ``dV^o/dq = 4 alpha^2 beta / (4 alpha^2 + beta^2 pi^2 d^2) * c / d``, of norm at most
  ``beta`` (Prop. 3.3); ``dV^o/dq^o = -dV^o/dq``;
* eq. (4): ``u^o = -mubar dV^o/dq``.

At ``d = 0`` the function is a cone (its gradient tends to norm ``beta`` from every side); the
gradient returned there is 0, the element of the subdifferential with least norm.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def objective_value(d, alpha, beta):
    """Eq. (5): ``V^o = (2 alpha / pi) atan(beta pi d / (2 alpha))`` at distance ``d`` from q^o."""
    return 2.0 * alpha / math.pi * math.atan(beta * math.pi * d / (2.0 * alpha))


@njit(cache=True)
def objective_slope(d, alpha, beta):
    """Eq. (8): ``||dV^o/dq|| = 4 alpha^2 beta / (4 alpha^2 + beta^2 pi^2 d^2)`` (<= beta)."""
    a2 = 4.0 * alpha * alpha
    return a2 * beta / (a2 + beta * beta * math.pi * math.pi * d * d)


@njit(cache=True)
def objective_scale(d, alpha, beta):
    """Eq. (8) as ``dV^o/dq = objective_scale(d) * (q - q^o)``: ``slope(d) / d``, 0 at ``d = 0``."""
    return objective_slope(d, alpha, beta) / d if d > 0.0 else 0.0


@njit(cache=True)
def objective_gradient(q, qo, alpha, beta, out):
    """Eq. (8): ``out = dV^o/dq`` at ``q`` with set-point ``qo`` (0 at ``q = qo``); returns ``d``."""
    d = 0.0
    for k in range(q.shape[0]):
        d += (q[k] - qo[k]) ** 2
    d = math.sqrt(d)
    scale = objective_scale(d, alpha, beta)
    for k in range(q.shape[0]):
        out[k] = scale * (q[k] - qo[k])
    return d
