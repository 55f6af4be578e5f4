"""Boundaries of the discrete eq. (6) (:func:`setpoint_step`) and the sensed law (:func:`local_law`).

``setpoint_step`` takes eq. (6)'s rate-limited ("slow") branch only where moving ``q^o`` toward the
goal raises ``V^o`` to first order, ``dV^o/dq^o . e > 0``, i.e. ``c . e < 0`` for ``c = q - q^o``.
Where that derivative is 0 (``q`` exactly on ``q^o``, where the gradient is taken as 0, or ``c``
orthogonal to the way) it is the ``kappa^o`` flow, capped by the budget. ``local_law`` is eq. (3)
from what an agent senses; with every neighbour in range sensed it is :func:`control_law`, whatever
the set-point (which the analytic policy keeps away from the goal). Each test names the wrong code
it catches.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, SwarmParams, TerrainVehicle
from lagav_env.control.law import control_law, local_law
from lagav_env.control.objective import objective_slope, objective_value
from lagav_env.control.setpoint import (
    budget_distance,
    deadlock_direction,
    deadlock_rotate,
    dissipation_budget,
    lead_target,
    setpoint_step,
)
from lagav_env.state import kernel_config

ALPHA, BETA, KAPPA_O, DT = 1.0, 1.0, 8.0, 0.01


def step(q, qo, goal, budget):
    q, qo = np.array([q], float), np.array([qo], float)
    moved = setpoint_step(q, qo, 0, np.array(goal, float), budget, KAPPA_O, ALPHA, BETA, DT)
    return moved, qo[0]


def test_on_the_setpoint_with_speed_the_fast_branch_applies():
    """Catches the slow branch taken when ``q`` lands exactly on ``q^o`` with non-zero speed
    (``ce < 0`` as ``ce <= 0``). There ``dV^o/dq^o = 0`` (the cone's least-norm subgradient), so
    eq. (6) is ``q^o' = kappa^o (q* - q^o)``: the step is the exact flow ``gap (1 - exp(-kappa^o dt))``
    = 0.0769, inside the budget's reach (0.637); the slow branch would move ``budget / beta`` = 0.5."""
    budget = dissipation_budget(10.0, 1.0, 10.0, 0.5, DT)  # ||q'||^2 = 10, mubar 1, kappa 10, eps 1/2
    assert budget == pytest.approx(0.5, rel=1e-15)
    assert budget_distance(0.0, 0.0, ALPHA, BETA, budget) == pytest.approx(2 / math.pi, rel=1e-12)
    moved, qo = step([0.0, 0.0], [0.0, 0.0], [1.0, 0.0], budget)
    flow = -math.expm1(-KAPPA_O * DT)
    assert moved == pytest.approx(flow, rel=1e-15)
    np.testing.assert_allclose(qo, [flow, 0.0], rtol=1e-15)
    assert objective_value(np.linalg.norm(qo), ALPHA, BETA) <= budget  # V^o rose from 0 within budget


def test_on_the_setpoint_the_budget_still_caps_the_flow():
    """Catches the budget cap dropped from the fast branch at ``q = q^o``: with a small budget the
    flow (0.0769) is cut to the distance whose rise of ``V^o`` is exactly the budget."""
    budget = 1e-3
    moved, _ = step([0.0, 0.0], [0.0, 0.0], [1.0, 0.0], budget)
    cap = budget_distance(0.0, 0.0, ALPHA, BETA, budget)
    assert cap < -math.expm1(-KAPPA_O * DT)
    assert moved == pytest.approx(cap, rel=1e-15)
    assert objective_value(moved, ALPHA, BETA) == pytest.approx(budget, rel=1e-12)
    assert moved > budget / objective_slope(0.0, ALPHA, BETA)  # more than the slow branch's step


def test_orthogonal_offset_is_the_fast_branch():
    """Catches ``ce < 0`` as ``ce <= 0`` with ``q != q^o``: ``c = (0, 1)`` is orthogonal to the way
    ``e = (1, 0)``, so moving ``q^o`` along ``e`` raises ``V^o`` only at second order
    (``||c - s e||^2 = 1 + s^2``) and eq. (6) takes the ``kappa^o`` flow; the budget caps it at
    ``sqrt(d_a^2 - 1)``. The slow branch would move ``budget / slope(1)`` (~0.0035 << 0.077)."""
    budget = 1e-3
    moved, _ = step([0.0, 1.0], [0.0, 0.0], [1.0, 0.0], budget)
    flow = -math.expm1(-KAPPA_O * DT)
    cap = budget_distance(1.0, 0.0, ALPHA, BETA, budget)
    assert cap > flow
    assert moved == pytest.approx(flow, rel=1e-15)
    assert moved > 10 * budget / objective_slope(1.0, ALPHA, BETA)


def test_behind_the_setpoint_the_slow_branch_applies():
    """The other side of the switch (catches ``ce < 0`` as ``ce > 0``): ``q`` behind ``q^o``, so the
    step is ``budget / ||dV^o/dq^o||``, far below the flow."""
    budget = 1e-4
    moved, _ = step([-1.0, 0.0], [0.0, 0.0], [1.0, 0.0], budget)
    assert moved == pytest.approx(budget / objective_slope(1.0, ALPHA, BETA), rel=1e-12)
    assert moved < 0.1 * -math.expm1(-KAPPA_O * DT)


def test_the_step_never_passes_the_goal():
    """Catches ``gap`` dropped from the step's ``min``: the goal 0.01 m away is reached, not passed,
    even when the budget is unbounded (V^o + budget >= alpha)."""
    moved, qo = step([5.0, 0.0], [0.0, 0.0], [0.01, 0.0], 10.0)
    assert moved <= 0.01
    np.testing.assert_allclose(qo, [0.01 * -math.expm1(-KAPPA_O * DT), 0.0], rtol=1e-12)
    moved, qo = step([-5.0, 0.0], [0.0, 0.0], [0.01, 0.0], 10.0)  # slow branch, unbounded budget
    assert moved == pytest.approx(0.01, rel=1e-15)
    np.testing.assert_allclose(qo, [0.01, 0.0], rtol=1e-15)


# ---------------------------------------------------------------------------- lead_target


def target(goal, push, keep_right=0.3, lead=1.0, crowd_lead=2.0, turn=math.pi / 2, scale=5.0):
    out, side = np.empty(2), np.empty(2)
    lead_target(np.zeros((1, 2)), np.array(goal, float), 0, np.array(push, float), lead, crowd_lead, turn,
                keep_right, scale, out, side)  # fmt: skip
    return out


def test_the_lead_grows_linearly_and_stops_at_the_crowd_lead():
    """Catches the ``min(1, ||u^a|| / force_scale)`` cap dropped or turned into ``max``, and the
    interpolation toward ``crowd_lead`` mis-written (``lead * ...`` for ``(crowd_lead - lead) * ...``):
    lead 1 m, crowd lead 3 m; a sideways push (no turn) of half the force scale leads 2 m, of twice
    the scale 3 m (not 5 m)."""
    np.testing.assert_allclose(target([10.0, 0.0], [0.0, 2.5], crowd_lead=3.0), [2.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(target([10.0, 0.0], [0.0, 10.0], crowd_lead=3.0), [3.0, 0.0], rtol=1e-15)
    pushed_on = target([10.0, 0.0], [5.0, 0.0], crowd_lead=3.0)  # pushed toward the goal: no turn
    np.testing.assert_allclose(pushed_on, [3.0, 0.0], rtol=1e-15)


def test_a_weak_push_and_a_small_angle_still_turn_the_lead():
    """Catches the turn's thresholds moved off 0 (``against > 0`` or ``angle > 0`` as ``> 1``): the
    angle depends on the push's direction, not its size. A push of 0.5 N squarely against the way
    turns the lead by the full 90 degrees; one at 60 degrees from head-on by 45 degrees (< 1 rad)."""
    weak = target([10.0, 0.0], [-0.5, 0.0], keep_right=1.0)
    lead = 1.0 + 0.1 * (2.0 - 1.0)
    np.testing.assert_allclose(weak, [0.0, -lead], atol=1e-12)  # turned right by pi/2
    push = 5.0 * np.array([-0.5, -math.sqrt(3.0) / 2])  # against share 0.5, pushed to the right
    small = target([10.0, 0.0], push, keep_right=0.3)
    np.testing.assert_allclose(
        small, 2.0 * np.array([math.cos(math.pi / 4), -math.sin(math.pi / 4)]), rtol=1e-12
    )


def test_a_goal_exactly_one_lead_away_is_the_target():
    """Catches ``gap <= lead`` as ``<``: the goal 2 m away, the crowd lead 2 m, a push squarely
    against the way. The goal itself is the target (no turn), not a point turned 90 degrees."""
    np.testing.assert_array_equal(target([2.0, 0.0], [-10.0, 0.0]), [2.0, 0.0])
    turned = target([math.nextafter(2.0, 3.0), 0.0], [-10.0, 0.0])
    np.testing.assert_allclose(turned, [0.0, -2.0], atol=1e-12)  # one ulp farther: turned right


def test_head_on_with_keep_right_zero_keeps_right():
    """Catches ``left <= keep_right ...`` as ``<``: a push exactly head-on has no leftward share, and
    a share that does not exceed ``keep_right`` (here 0) turns right; any leftward share turns left."""
    np.testing.assert_allclose(target([10.0, 0.0], [-5.0, 0.0], keep_right=0.0), [0.0, -2.0], atol=1e-12)
    np.testing.assert_allclose(target([10.0, 0.0], [-5.0, 1e-6], keep_right=0.0), [0.0, 2.0], atol=1e-6)


def test_deadlock_direction_skips_a_first_choice_that_vanishes():
    """Catches ``norm_sq > 0`` as ``>= 0`` in eq. (22)'s choice of ``l``: for ``c = (0, 1, -1)``
    the choice ``l = 0`` gives ``w = 0`` (``c_0 = 0`` and the others cancel); ``l = 1`` gives
    ``w = (1, 1, 1)``, orthogonal to c and non-zero, which the escape needs."""
    out = np.full(3, 9.0)
    norm = deadlock_direction(np.array([0.0, 1.0, -1.0]), out)
    np.testing.assert_array_equal(out, [1.0, 1.0, 1.0])
    assert norm == math.sqrt(3.0)


def test_deadlock_rotate_turns_an_offset_of_exactly_one_metre():
    """Catches the "at the set-point" guard ``d == 0`` moved to another distance (``d == 1``): an
    agent exactly 1 m from its set-point turns it by ``kappa^o ||w|| dt / ||c||`` like any other,
    keeping ``||c||`` (in 2-D, ``c`` turns clockwise: ``q^o`` moves along ``w``, +90 degrees)."""
    q = np.zeros((1, 2))
    qo = np.array([[-1.0, 0.0]])  # c = q - q^o = (1, 0), w = (0, 1)
    angle = deadlock_rotate(q, qo, 0, 8.0, 0.01, np.empty((2, 2)))
    assert angle == pytest.approx(0.08, rel=1e-15)
    c = q[0] - qo[0]
    np.testing.assert_allclose(c, [math.cos(0.08), -math.sin(0.08)], rtol=1e-14)
    assert np.linalg.norm(c) == pytest.approx(1.0, rel=1e-15)


# ---------------------------------------------------------------------------- local_law


def swarm(n=2, seed=0, terrain=False) -> SwarmParams:
    rng = np.random.default_rng(seed)
    agents = []
    for i in range(4):
        veh = (
            TerrainVehicle(2.0, 0.3, 0.8, n)
            if terrain and i % 2
            else DoubleIntegrator(float(rng.uniform(1, 3)))
        )
        agents.append(
            AgentParams(
                vehicle=veh,
                mu=float(rng.uniform(100, 500)),
                kappa=float(rng.uniform(5, 10)),
                alpha=float(rng.uniform(0.2, 2.0)),
                beta=float(rng.uniform(0.5, 2.0)),
            )
        )
    return SwarmParams(agents=tuple(agents), R=6.0, r=2.0, h=4.5, n=n)


def sensed(q, R):
    """Every other agent within R, as ``local_law`` receives it: offsets and a mask."""
    N, n = q.shape
    pos = np.zeros((N, N - 1, n))
    mask = np.zeros((N, N - 1))
    for i in range(N):
        s = 0
        for j in range(N):
            if j != i and np.linalg.norm(q[j] - q[i]) < R:
                pos[i, s] = q[j] - q[i]
                mask[i, s] = 1.0
                s += 1
    return pos, mask


def laws(params, q, v, qo, goals, pos, mask):
    N, n = q.shape
    cfg = kernel_config(params)
    ag = params.kernel
    ref = [np.empty((N, n)) for _ in range(3)]
    control_law(q, v, qo, ag, cfg, *ref, np.empty(N), np.empty(N, dtype=np.int64))
    out = [np.empty((N, n)) for _ in range(3)]
    local_law(goals - q, v, qo - goals, pos, mask, ag, cfg, *out)
    return ref, out


@pytest.mark.parametrize(("n", "seed", "terrain"), [(2, 0, False), (2, 1, True), (3, 2, False)])
def test_local_law_with_the_setpoint_away_from_the_goal_is_the_law(n, seed, terrain):
    """Catches ``local_law`` reading the set-point wrongly (``q - q^o = -(goal + qo_offset)``: the
    offset dropped, its sign flipped, ``goal - qo_offset``), a wrong sign of ``u^o``, ``u^a`` or the
    damping, and a neighbour's force not summed: with the set-points 1-4 m from the goals and every
    neighbour within R sensed, it equals :func:`control_law` to rounding."""
    params = swarm(n, seed, terrain)
    rng = np.random.default_rng(100 + seed)
    q = np.zeros((4, n))
    q[1:, 0] = [3.0, 7.5, 12.0]  # pairs at 3 (inner), 4.5, 7.5 (ramp) and 9, 12 (out of range)
    q[1:, 1] = [0.4, -0.3, 0.8]
    v = rng.normal(0, 1, (4, n))
    goals = q + rng.normal(0, 10, (4, n))
    qo = goals + rng.uniform(1, 4, (4, 1)) * rng.normal(0, 1, (4, n)) / np.sqrt(n)  # away from the goal
    pos, mask = sensed(q, params.R)
    assert mask.sum() >= 4
    (uo, ua, u), (uo2, ua2, u2) = laws(params, q, v, qo, goals, pos, mask)
    scale = params.mubar.max()
    for mine, ref in ((uo2, uo), (ua2, ua), (u2, u)):
        np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-12 * scale)
    assert np.all(np.linalg.norm(ua, axis=1)[[0, 1]] > 0)  # the avoidance force acted


def test_local_law_by_hand():
    """One agent, no neighbour: ``u = mubar slope(d) / d (goal + qo_offset) - kappa v`` with
    ``d = ||goal + qo_offset||`` (catches every wrong term of the objective part)."""
    params = SwarmParams(
        agents=(AgentParams(vehicle=DoubleIntegrator(2.0), mu=100.0, kappa=3.0, alpha=0.5, beta=1.5),),
        R=6.0,
        r=2.0,
        h=4.5,
    )
    goal = np.array([[3.0, 4.0]])
    qo_offset = np.array([[-1.0, -1.0]])  # q^o - q* : the set-point 1.41 m short of the goal
    v = np.array([[0.5, -0.25]])
    out = [np.empty((1, 2)) for _ in range(3)]
    local_law(
        goal, v, qo_offset, np.zeros((1, 1, 2)), np.zeros((1, 1)), params.kernel, kernel_config(params), *out
    )
    uo, ua, u = out
    d = math.sqrt(13.0)
    mubar = params.mubar[0]
    expected = mubar * objective_slope(d, 0.5, 1.5) / d * np.array([2.0, 3.0])
    np.testing.assert_allclose(uo[0], expected, rtol=1e-14)
    np.testing.assert_array_equal(ua, 0.0)
    np.testing.assert_allclose(u[0], expected - 3.0 * v[0], rtol=1e-14)
    assert np.linalg.norm(uo[0]) < mubar * 1.5  # ||u^o|| <= mubar beta (Prop. 3.3)


def test_local_law_ignores_masked_slots_and_neighbours_at_R():
    """Catches a masked slot counted, and the sensing boundary misplaced: a neighbour exactly R away
    exerts no force (V^a and its gradient vanish at d >= R), one a hair inside R does."""
    params = swarm()
    cfg = kernel_config(params)
    ag = params.kernel
    N = 4
    goal = np.zeros((N, 2))
    vel = np.zeros((N, 2))
    pos = np.zeros((N, 2, 2))
    mask = np.zeros((N, 2))
    pos[0, 0] = [params.R, 0.0]  # exactly at R, sensed
    mask[0, 0] = 1.0
    pos[0, 1] = [3.0, 0.0]  # within R, but the slot is empty
    pos[1, 0] = [math.nextafter(params.R, 0.0), 0.0]
    mask[1, 0] = 1.0
    out = [np.empty((N, 2)) for _ in range(3)]
    local_law(goal, vel, np.zeros((N, 2)), pos, mask, ag, cfg, *out)
    ua = out[1]
    np.testing.assert_array_equal(ua[0], 0.0)
    assert ua[1, 0] < 0.0  # pushed away from the neighbour at +x, however slightly
    np.testing.assert_array_equal(ua[2:], 0.0)
