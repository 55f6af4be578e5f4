"""Set-point progression, eqs. (6), (7) and the deadlock escape (22).

The set-point ``q^o`` moves toward the goal ``q*``. Eq. (6), the rule of the paper
(``setpoint="paper"``; the package's default is the banked progression, :func:`bank_step` and
:func:`lead_target`, derived in docs/design.md#banked):

* if moving ``q^o`` toward ``q*`` would raise ``V^o`` (``dV^o/dq^o . (q* - q^o) > 0``), its speed
  is ``eps kappa / mubar * ||q'||^2 / ||dV^o/dq^o||`` along ``(q* - q^o) / ||q* - q^o||``;
* otherwise ``q^o' = kappa^o (q* - q^o)``.

The rate limit caps the growth of ``V^o`` by ``eps kappa ||q'||^2 / mubar``, which the damping
pays for, so ``dV/dt <= 0`` in eq. (19) whatever the goal does.

**Discrete form** (a deliberate deviation from a naive step). Eq. (6) switches branches on a
surface that an explicit step overshoots, and its fast branch can push ``q^o`` across the cone
of ``V^o`` at ``q = q^o``; both let a naive step raise ``V``. :func:`setpoint_step` moves
``q^o`` along ``q* - q^o`` by the step of the active branch, but never further than the largest
distance whose exact increase of ``V^o`` fits the step's budget ``eps kappa ||q'||^2 dt / mubar``.
Since ``V^o`` is an arctan of a distance, that distance has a closed form. The fast branch uses
the exact flow ``1 - exp(-kappa^o dt)`` of ``q^o' = kappa^o (q* - q^o)`` for a goal held over the step.

**Deadlock escape** (eq. 22). Near the unwanted equilibria of Prop. 5.1 (``||q'|| <= delta``,
``u^o != 0``, ``u^a != 0``, ``||u^o + u^a|| <= upsilon``), ``q^o' = kappa^o w`` where ``w`` has every
entry equal to ``c_l`` except the l-th, ``-sum_{k != l} c_k`` (``c = q - q^o``), so ``w . c = 0``.
Here ``l = 0`` unless that makes ``w = 0`` (the paper allows any ``l`` with ``c_l != 0``): a fixed
choice keeps the sense of rotation (in 2-D, ``w`` is ``c`` turned by +90 degrees), whereas picking
the largest ``|c_l|`` flips the sense on the diagonals and stalls the escape there. The
step is applied as an exact rotation of ``c`` in the plane of ``c`` and ``w``, by the angle
``kappa^o ||w|| dt / ||c||``: ``||c||``, hence ``V^o``, is unchanged, as eq. (22) is in continuous time.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lagav_env.control.objective import objective_slope, objective_value


def setpoint_initial(q0: np.ndarray, goal0: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. (7): ``q^o(0) = (a q(0) + b q*(0)) / (a + b)`` for ``a >= 0, b > 0``, per agent.

    ``q0`` and ``goal0`` have shape ``(..., N, n)``; ``a`` and ``b`` broadcast against ``(..., N)``.
    """
    a = np.asarray(a, dtype=float)[..., None]
    b = np.asarray(b, dtype=float)[..., None]
    return (a * np.asarray(q0, float) + b * np.asarray(goal0, float)) / (a + b)


@njit(cache=True)
def budget_distance(d0, ce, alpha, beta, budget):
    """Largest ``s >= 0`` with ``V^o(||c - s e||) - V^o(||c||) <= budget``, ``e`` a unit vector.

    Arguments are ``d0 = ||c||`` and ``ce = c . e``. With ``k = beta pi / (2 alpha)``:
    ``V^o <= V^o(d0) + budget`` iff ``atan(k d) <= atan(k d0) + budget pi / (2 alpha)``; if that
    reaches ``pi/2`` any ``s`` does. Otherwise ``d <= d_a = tan(...) / k``, and
    ``||c - s e||^2 = d0^2 - 2 s c.e + s^2`` gives ``s = c.e + sqrt((c.e)^2 + d_a^2 - d0^2)``.
    """
    kk = beta * math.pi / (2.0 * alpha)
    phi = math.atan(kk * d0) + budget * math.pi / (2.0 * alpha)
    if phi >= 0.5 * math.pi:
        return math.inf
    d_a = math.tan(phi) / kk
    # rounding can put d_a a hair below d0, which would make s slightly negative
    return max(0.0, ce + math.sqrt(max(ce * ce + d_a * d_a - d0 * d0, 0.0)))


@njit(cache=True)
def dissipation_budget(speed_sq, mubar, kappa, eps, dt):
    """Eq. (6)'s budget for one step: ``eps kappa ||q'||^2 dt / mubar``, the share of the damping."""
    return eps * kappa * speed_sq * dt / mubar


@njit(cache=True)
def setpoint_step(q, qo, i, goal, budget, kappa_o, alpha, beta, dt):
    """Discrete eq. (6): move agent ``i``'s set-point ``qo[i]`` (in place) toward ``goal`` over ``dt``.

    ``q`` (N, n) holds the positions after the step, ``goal`` (n,) the goal at the step's end and
    ``budget`` the increase of ``V^o`` the step may cause (:func:`dissipation_budget` for eq. (6)).
    Returns the distance moved.
    """
    n = q.shape[1]
    gap = 0.0
    for k in range(n):
        gap += (goal[k] - qo[i, k]) ** 2
    gap = math.sqrt(gap)
    if gap == 0.0:
        return 0.0
    ce = 0.0  # c . e with c = q - qo, e = (goal - qo) / gap
    d_sq = 0.0
    for k in range(n):
        c = q[i, k] - qo[i, k]
        ce += c * (goal[k] - qo[i, k]) / gap
        d_sq += c * c
    d = math.sqrt(d_sq)
    if ce < 0.0:
        # dV^o/dq^o . e = -slope c.e / d > 0: speed eps kappa ||q'||^2 / (mubar ||dV^o/dq^o||)
        step = budget / objective_slope(d, alpha, beta)
    else:
        step = gap * -math.expm1(-kappa_o * dt)
    step = min(step, gap, budget_distance(d, ce, alpha, beta, budget))
    for k in range(n):
        qo[i, k] += step * (goal[k] - qo[i, k]) / gap
    return step


@njit(cache=True)
def bank_step(q, qo, i, target, level, vo, kappa_o, alpha, beta, dt):
    """Banked progression: move ``qo[i]`` (in place) toward ``target`` as far as the bank pays.

    The move is :func:`setpoint_step` with the bank's ``level`` as its budget: where it raises ``V^o``
    it goes as far toward ``target`` as ``level`` pays, elsewhere it follows eq. (6)'s fast-branch flow
    (gain ``kappa^o``), and it never raises ``V^o`` by more than ``level``. The bank then pays the exact
    change of ``V^o_i`` that the move caused, and is credited when the move lowers it. ``vo`` is
    ``V^o_i`` before the move (at ``q[i]`` and the old ``qo[i]``). Returns ``(new level, distance
    moved, V^o_i after the move)``; the level is never below 0 for ``level >= 0``. With a bank of
    zero capacity whose only credit is eq. (6)'s budget this is the discrete eq. (6) itself.
    """
    moved = setpoint_step(q, qo, i, target, level, kappa_o, alpha, beta, dt)
    after = 0.0
    for k in range(q.shape[1]):
        after += (q[i, k] - qo[i, k]) ** 2
    vo_after = objective_value(math.sqrt(after), alpha, beta)
    return max(level - (vo_after - vo), 0.0), moved, vo_after


@njit(cache=True)
def lead_target(q, goal, i, push, lead, crowd_lead, turn, keep_right, force_scale, out, side):
    """The banked progression's target for agent ``i``, filled into ``out`` (n,).

    ``push`` (n,) is the avoidance force ``u^a_i`` of eq. (9), all that the agent senses of its
    neighbours. The lead grows from ``lead`` (m) with no neighbour in range to ``crowd_lead`` (m)
    once ``||u^a_i||`` reaches ``force_scale`` (``mubar_i beta_i``, the objective's largest force),
    linearly in between. The target is the goal itself when it is within the lead of ``q_i``;
    otherwise the point a lead ahead of ``q_i`` along ``e``, the unit direction to the goal turned
    by the angle ``turn * b`` (radians), where ``b = max(0, -push . e) / ||push||`` in [0, 1] says
    how squarely the neighbours' force opposes the way to the goal. The turn is toward ``+w(e)``
    if ``push . w / (||push|| ||w||) > keep_right``, and toward ``-w(e)`` otherwise, where ``w`` is
    eq. (22)'s direction (``e`` turned by +90 degrees in 2-D): an agent passes its neighbours on
    the side their force pushes it to, and on its right when they meet it (nearly) head-on, so two
    that meet head-on pass on the same side and a crowd circulates instead of jamming.
    ``keep_right = 1`` always turns right. ``side`` (n,) is scratch.
    """
    push_norm = 0.0
    for k in range(push.shape[0]):
        push_norm += push[k] * push[k]
    push_norm = math.sqrt(push_norm)
    lead += min(1.0, push_norm / force_scale) * (crowd_lead - lead)
    n = q.shape[1]
    gap = 0.0
    for k in range(n):
        out[k] = goal[k] - q[i, k]
        gap += out[k] * out[k]
    gap = math.sqrt(gap)
    if gap <= lead:
        for k in range(n):
            out[k] = goal[k]
        return
    against = 0.0
    for k in range(n):
        out[k] /= gap
        against -= push[k] * out[k]
    angle = turn * against / push_norm if against > 0.0 else 0.0
    cos_a = math.cos(angle)
    sin_a = 0.0  # times w / ||w||: > 0 turns left, < 0 right
    if angle > 0.0:
        w_norm = deadlock_direction(out, side)  # > 0, e being a unit vector
        left = 0.0
        for k in range(n):
            left += push[k] * side[k]
        sin_a = math.sin(angle) / w_norm
        if left <= keep_right * push_norm * w_norm:  # not pushed clearly to its left: keep right
            sin_a = -sin_a
    for k in range(n):  # side is filled only when the target turns
        out[k] = q[i, k] + lead * (cos_a * out[k] + sin_a * side[k] if angle > 0.0 else cos_a * out[k])


@njit(cache=True)
def deadlock_direction(c, out):
    """Eq. (22): ``out = w`` with ``w_k = c_l`` for ``k != l`` and ``w_l = -sum_{k != l} c_k``.

    ``w . c = 0`` for every ``l``. ``l`` is the first index for which ``w != 0`` (``l = 0`` unless
    ``c_0 = 0`` and the other entries cancel), so in 2-D ``w`` is always ``c`` turned by +90 degrees.
    Returns ``||w||`` (0 only for ``c = 0``).
    """
    n = c.shape[0]
    for lead in range(n):
        rest = 0.0
        for k in range(n):
            if k != lead:
                rest += c[k]
        norm_sq = 0.0
        for k in range(n):
            out[k] = -rest if k == lead else c[lead]
            norm_sq += out[k] * out[k]
        if norm_sq > 0.0:
            return math.sqrt(norm_sq)
    return 0.0


@njit(cache=True)
def near_deadlock(speed, uo_norm, ua_norm, uoa_norm, delta, upsilon):
    """Trigger of eq. (22): ``||q'|| <= delta``, ``u^o != 0``, ``u^a != 0``, ``||u^o + u^a|| <= upsilon``."""
    return speed <= delta and uo_norm > 0.0 and ua_norm > 0.0 and uoa_norm <= upsilon


@njit(cache=True)
def deadlock_rotate(q, qo, i, kappa_o, dt, scratch):
    """Apply eq. (22) to agent ``i`` over ``dt`` as an exact rotation of ``c = q_i - qo_i``.

    ``qo[i]`` moves along ``w``, so ``c`` turns toward ``-w`` at angular rate
    ``kappa^o ||w|| / ||c||``. ``scratch`` holds two rows of length n. Returns the angle turned
    (0 at ``q_i = qo_i``).
    """
    n = q.shape[1]
    c = scratch[0]
    w = scratch[1]
    d = 0.0
    for k in range(n):
        c[k] = q[i, k] - qo[i, k]
        d += c[k] * c[k]
    d = math.sqrt(d)
    if d == 0.0:
        return 0.0
    w_norm = deadlock_direction(c, w)
    if w_norm == 0.0:
        return 0.0
    angle = kappa_o * w_norm * dt / d
    cos_a = math.cos(angle)
    sin_a = math.sin(angle)
    for k in range(n):
        qo[i, k] = q[i, k] - (cos_a * c[k] - sin_a * d * w[k] / w_norm)
    return angle
