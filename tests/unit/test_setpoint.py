"""Independent checks of the set-point progression: eqs. (6), (7) and the deadlock escape (22).

The discrete eq. (6) (``setpoint_step``) is checked against what it must guarantee: the increase of
``V^o`` fits the damping budget ``eps kappa ||q'||^2 dt / mubar``, ``q^o`` moves along the segment
toward the goal and never past it, the fast branch is the exact ``kappa^o`` flow unless the budget
binds, and the slow branch tends to the rate of eq. (6) as ``dt -> 0``.
"""

from __future__ import annotations

import inspect
import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lagav_env.control import objective, setpoint
from lagav_env.control.objective import objective_slope, objective_value
from lagav_env.control.setpoint import deadlock_direction, near_deadlock, setpoint_initial

seeds = st.integers(0, 2**31 - 1)


def _params(f):
    return list(inspect.signature(getattr(f, "py_func", f)).parameters)


def budget_distance(c, e, alpha, beta, budget):
    """The module's budget_distance for offset ``c`` and unit ``e``, whichever argument form it takes:
    ``(c, e, ...)`` or ``(d0 = ||c||, ce = c . e, ...)``."""
    c, e = np.asarray(c, float), np.asarray(e, float)
    if _params(setpoint.budget_distance)[0] == "c":
        return setpoint.budget_distance(c, e, alpha, beta, budget)
    return setpoint.budget_distance(float(np.sqrt(c @ c)), float(c @ e), alpha, beta, budget)


def _call_agent(fn, **kw):
    """Call a per-agent ``@njit`` function by parameter name, for one agent.

    Accepts the single-agent form ``f(q, qo, ...)`` with 1-D ``q``, ``qo`` and the indexed form
    ``f(q, qo, i, ...)`` with (N, n) arrays (row ``i = 0`` used; ``qo[None]`` is a view, so the
    in-place update of ``qo`` is kept). A ``scratch`` argument, if any, gets two rows of length n.
    """
    names = _params(fn)
    indexed = "i" in names
    q = np.asarray(kw["q"], dtype=float)
    vals = dict(kw, i=0, scratch=np.empty((2, len(q))))
    if indexed:
        vals["q"] = q[None, :]
        vals["qo"] = kw["qo"][None, :]
    return fn(*[vals[name] for name in names])


def deadlock_rotate(q, qo, kappa_o, dt):
    """The module's deadlock_rotate for one agent (``qo`` updated in place)."""
    return _call_agent(setpoint.deadlock_rotate, q=q, qo=qo, kappa_o=kappa_o, dt=dt)


def setpoint_step(q, qo, goal, speed_sq, mubar, kappa, eps, kappa_o, alpha, beta, dt):
    """The module's setpoint_step for one agent (``qo`` updated in place)."""
    return _call_agent(
        setpoint.setpoint_step,
        q=q,
        qo=qo,
        goal=np.asarray(goal, dtype=float),
        budget=setpoint.dissipation_budget(speed_sq, mubar, kappa, eps, dt),
        kappa_o=kappa_o,
        alpha=alpha,
        beta=beta,
        dt=dt,
    )


def _grad_norm(c, alpha, beta):
    """``||dV^o/dq||`` at offset ``c`` from the module's objective_gradient (either argument form)."""
    out = np.empty(len(c))
    if _params(objective.objective_gradient)[0] == "c":
        objective.objective_gradient(c, alpha, beta, out)
    else:
        objective.objective_gradient(c, np.zeros(len(c)), alpha, beta, out)
    return float(np.linalg.norm(out))


alphas = st.floats(0.05, 5.0)
betas = st.floats(0.1, 5.0)


def _vo(c, alpha, beta):
    """Eq. (5) in numpy: ``(2 alpha / pi) atan(beta pi ||c|| / (2 alpha))``."""
    return 2 * alpha / np.pi * np.arctan(beta * np.pi * np.linalg.norm(c) / (2 * alpha))


def _unit(rng, n):
    e = rng.normal(size=n)
    return e / np.linalg.norm(e)


def _s_max_bisect(c, e, alpha, beta, budget):
    """Largest s >= 0 with V^o(c - s e) - V^o(c) <= budget, by bisection (inf if unbounded)."""
    v0 = _vo(c, alpha, beta)
    if v0 + budget >= alpha:
        return math.inf
    lo, hi = 0.0, 1.0
    while _vo(c - hi * e, alpha, beta) - v0 <= budget:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _vo(c - mid * e, alpha, beta) - v0 <= budget:
            lo = mid
        else:
            hi = mid
    return lo


# ---------------------------------------------------------------- eq. (7)


def test_setpoint_initial_shape_N_n():
    rng = np.random.default_rng(0)
    N, n = 5, 3
    q0, goal = rng.normal(size=(N, n)), rng.normal(size=(N, n))
    a, b = rng.uniform(0, 2, N), rng.uniform(0.5, 3, N)
    out = setpoint_initial(q0, goal, a, b)
    assert out.shape == (N, n)
    for i in range(N):
        np.testing.assert_allclose(out[i], (a[i] * q0[i] + b[i] * goal[i]) / (a[i] + b[i]), rtol=1e-14)


def test_setpoint_initial_shape_B_N_n():
    rng = np.random.default_rng(1)
    B, N, n = 4, 6, 2
    q0, goal = rng.normal(size=(B, N, n)), rng.normal(size=(B, N, n))
    a, b = rng.uniform(0, 2, (B, N)), rng.uniform(0.5, 3, (B, N))
    out = setpoint_initial(q0, goal, a, b)
    assert out.shape == (B, N, n)
    for k in range(B):
        for i in range(N):
            ref = (a[k, i] * q0[k, i] + b[k, i] * goal[k, i]) / (a[k, i] + b[k, i])
            np.testing.assert_allclose(out[k, i], ref, rtol=1e-14)
    # per-agent weights (N,) broadcast over the batch
    out = setpoint_initial(q0, goal, a[0], b[0])
    for k in range(B):
        np.testing.assert_allclose(out[k], setpoint_initial(q0[k], goal[k], a[0], b[0]), rtol=1e-14)


def test_setpoint_initial_special_weights():
    rng = np.random.default_rng(2)
    q0, goal = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    np.testing.assert_allclose(setpoint_initial(q0, goal, np.zeros(3), np.ones(3)), goal, rtol=1e-15)
    np.testing.assert_allclose(setpoint_initial(q0, goal, 1.0, 1.0), 0.5 * (q0 + goal), rtol=1e-14)
    # Table I: a = 1, b = 2 -> one third of the way from the goal to q(0)
    np.testing.assert_allclose(setpoint_initial(q0, goal, 1.0, 2.0), (q0 + 2 * goal) / 3, rtol=1e-14)


# ---------------------------------------------------------------- budget_distance


@settings(max_examples=80, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, log_budget=st.floats(-6, 0.5), n=st.sampled_from([2, 3]))
def test_budget_distance_fits_and_is_maximal(alpha, beta, seed, log_budget, n):
    rng = np.random.default_rng(seed)
    c = rng.normal(0, 5, n)
    e = _unit(rng, n)
    budget = alpha * 10.0**log_budget
    s = budget_distance(c, e, alpha, beta, budget)
    v0 = _vo(c, alpha, beta)
    if math.isinf(s):
        # unbounded exactly when V^o can never exceed V^o(c) + budget (V^o < alpha)
        assert v0 + budget >= alpha * (1 - 1e-12)
        return
    assert v0 + budget < alpha * (1 + 1e-12)
    assert s >= 0.0
    assert _vo(c - s * e, alpha, beta) - v0 <= budget + 1e-12
    # maximal: the boundary of the budget is reached, and a little further exceeds it
    assert _vo(c - s * e, alpha, beta) - v0 == pytest.approx(budget, rel=1e-8, abs=1e-12)
    ds = 1e-6 * (1.0 + s)
    assert _vo(c - (s + ds) * e, alpha, beta) - v0 > budget
    assert s == pytest.approx(_s_max_bisect(c, e, alpha, beta, budget), rel=1e-8, abs=1e-10)


@settings(max_examples=40, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds)
def test_budget_distance_zero_budget(alpha, beta, seed):
    rng = np.random.default_rng(seed)
    c = rng.normal(0, 5, 3)
    e = _unit(rng, 3)
    ce = c @ e
    assume(abs(ce) > 1e-3)
    s = budget_distance(c, e, alpha, beta, 0.0)
    if ce < 0:
        # moving along e only moves away from q: no distance at all is affordable
        assert abs(s) <= 1e-9 * (1 + np.linalg.norm(c))
    else:
        # moving along e first approaches q; the distance is regained at s = 2 c.e
        assert s == pytest.approx(2 * ce, rel=1e-8, abs=1e-9)
    assert _vo(c - s * e, alpha, beta) - _vo(c, alpha, beta) <= 1e-12


@pytest.mark.parametrize("d0", [1.0, 7.3, 31.7])
def test_budget_distance_is_never_negative_example(d0):
    """The contract is "largest s >= 0"; s = 0 always fits, so a negative s is never the answer.

    Moving along e = +x away from q at distance d0 with no budget: the answer is exactly 0.
    """
    c = np.array([-d0, 0.0])
    e = np.array([1.0, 0.0])
    s = budget_distance(c, e, 0.125, 5.0, 0.0)
    assert s >= 0.0
    assert s <= 1e-12 * d0


@settings(max_examples=60, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, budget=st.sampled_from([0.0, 1e-300, 1e-18, 1e-15]))
def test_budget_distance_is_never_negative(alpha, beta, seed, budget):
    rng = np.random.default_rng(seed)
    c = rng.normal(0, 10, 3)
    e = _unit(rng, 3)
    if c @ e > 0:
        c = -c  # the case where the answer is (nearly) 0
    assert budget_distance(c, e, alpha, beta, budget) >= 0.0


def test_setpoint_step_never_moves_backward_example():
    """q behind q^o (moving toward the goal raises V^o) and no speed: q^o must stay put, not back off."""
    q = np.array([-31.7, 0.0])
    qo = np.zeros(2)
    goal = np.array([10.0, 0.0])
    qo_new, moved = _step(
        q, qo, goal, 0.0, dict(mubar=50, kappa=10, eps=0.5, kappa_o=8, alpha=0.125, beta=5), 0.1
    )
    assert moved >= 0.0
    assert qo_new[0] >= 0.0
    assert np.linalg.norm(goal - qo_new) <= np.linalg.norm(goal - qo)


def test_budget_distance_unbounded_budget():
    c = np.array([1.0, 0.0])
    e = np.array([-1.0, 0.0])
    assert math.isinf(budget_distance(c, e, 1.0, 1.0, 1.0))  # V^o + budget >= alpha
    assert math.isfinite(budget_distance(c, e, 1.0, 1.0, 0.1))


# ---------------------------------------------------------------- setpoint_step, discrete eq. (6)


def _draw_step(rng, n, alpha, beta):
    q = rng.uniform(-10, 10, n)
    qo = q + rng.normal(0, 3, n)
    goal = qo + rng.normal(0, 5, n)
    return (
        q,
        qo,
        goal,
        dict(
            mubar=float(rng.uniform(10, 100)),
            kappa=float(rng.uniform(1, 20)),
            eps=float(rng.uniform(0.05, 0.95)),
            kappa_o=float(rng.uniform(0.5, 10)),
            alpha=alpha,
            beta=beta,
        ),
    )


def _step(q, qo, goal, speed_sq, p, dt):
    qo_new = qo.copy()
    moved = setpoint_step(
        q, qo_new, goal, speed_sq, p["mubar"], p["kappa"], p["eps"], p["kappa_o"], p["alpha"], p["beta"], dt
    )
    return qo_new, moved


def _budget(p, speed_sq, dt):
    return p["eps"] * p["kappa"] * speed_sq * dt / p["mubar"]


@settings(max_examples=100, deadline=None)
@given(
    alpha=alphas,
    beta=betas,
    seed=seeds,
    speed_sq=st.floats(0.0, 25.0),
    dt=st.floats(1e-4, 0.5),
    n=st.sampled_from([2, 3]),
)
def test_setpoint_step_budget_and_segment(alpha, beta, seed, speed_sq, dt, n):
    rng = np.random.default_rng(seed)
    q, qo, goal, p = _draw_step(rng, n, alpha, beta)
    qo_new, moved = _step(q, qo, goal, speed_sq, p, dt)
    # V^o never grows by more than the damping budget of the step
    dv = _vo(q - qo_new, alpha, beta) - _vo(q - qo, alpha, beta)
    assert dv <= _budget(p, speed_sq, dt) + 1e-12
    # q^o moves along the segment toward the goal and never past it. Rounding: budget_distance goes
    # through tan(atan(k d)), whose error grows like k d, so allow 1e-9 at the problem's scale here;
    # the exact sign of the step is checked by the *_never_negative / *_never_moves_backward tests.
    gap = np.linalg.norm(goal - qo)
    e = (goal - qo) / gap
    delta = qo_new - qo
    along = delta @ e
    tol = 1e-9 * (1 + gap + np.linalg.norm(q - qo))
    np.testing.assert_allclose(delta - along * e, 0.0, atol=1e-12)
    assert -tol <= along <= gap + tol
    assert np.linalg.norm(goal - qo_new) <= gap + tol
    assert abs(moved) == pytest.approx(np.linalg.norm(delta), rel=1e-9, abs=1e-12)
    assert moved == pytest.approx(along, rel=1e-9, abs=1e-12)
    assert np.all(np.isfinite(qo_new))


@settings(max_examples=60, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, dt=st.floats(1e-4, 0.5), n=st.sampled_from([2, 3]))
def test_setpoint_step_no_speed_no_rise(alpha, beta, seed, dt, n):
    rng = np.random.default_rng(seed)
    q, qo, goal, p = _draw_step(rng, n, alpha, beta)
    c = q - qo
    e = (goal - qo) / np.linalg.norm(goal - qo)
    # make moving toward the goal raise V^o: put q behind q^o (c.e < 0)
    if c @ e >= 0:
        q = qo - c
        c = -c
    assume(c @ e < -1e-6)
    qo_new, moved = _step(q, qo, goal, 0.0, p, dt)
    assert _vo(q - qo_new, alpha, beta) <= _vo(q - qo, alpha, beta) + 1e-15
    tol = 1e-9 * (1 + np.linalg.norm(c))  # rounding (see above); the sign: *_never_moves_backward
    assert moved == pytest.approx(0.0, abs=tol)
    np.testing.assert_allclose(qo_new, qo, atol=tol)


@settings(max_examples=60, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, speed_sq=st.floats(0.0, 25.0), dt=st.floats(1e-4, 0.5))
def test_setpoint_step_fast_branch_is_kappa_o_flow(alpha, beta, seed, speed_sq, dt):
    rng = np.random.default_rng(seed)
    n = 2
    q, qo, goal, p = _draw_step(rng, n, alpha, beta)
    c = q - qo
    gap = np.linalg.norm(goal - qo)
    e = (goal - qo) / gap
    if c @ e <= 0:
        q = qo - c
        c = -c
    assume(c @ e > 1e-6)  # moving toward the goal lowers V^o: the kappa^o branch of eq. (6)
    qo_new, _ = _step(q, qo, goal, speed_sq, p, dt)
    flow_step = gap * (1 - math.exp(-p["kappa_o"] * dt))
    cap = _s_max_bisect(c, e, alpha, beta, _budget(p, speed_sq, dt))
    new_gap = np.linalg.norm(goal - qo_new)
    if flow_step <= cap * (1 - 1e-7):
        assert new_gap == pytest.approx(gap * math.exp(-p["kappa_o"] * dt), rel=1e-9, abs=1e-12)
    else:
        # the budget cap binds: q^o stops where V^o has risen by exactly the budget
        assert gap - new_gap == pytest.approx(min(cap, gap), rel=1e-7, abs=1e-10)
        assert new_gap >= gap * math.exp(-p["kappa_o"] * dt) - 1e-9


def test_setpoint_step_fast_branch_cap_binds_example():
    """q sits between q^o and the goal, close to q^o: the kappa^o flow would carry q^o far past q."""
    q = np.array([0.1, 0.0])
    qo = np.array([0.0, 0.0])
    goal = np.array([10.0, 0.0])
    p = dict(mubar=50.0, kappa=10.0, eps=0.5, kappa_o=8.0, alpha=1.0, beta=1.0)
    dt = 0.5
    qo_new, moved = _step(q, qo, goal, 0.0, p, dt)
    # with no budget, q^o may only go as far as the mirror image of its distance to q
    assert moved == pytest.approx(0.2, rel=1e-9)
    np.testing.assert_allclose(qo_new, [0.2, 0.0], atol=1e-12)
    assert _vo(q - qo_new, 1.0, 1.0) <= _vo(q - qo, 1.0, 1.0) + 1e-15


def test_setpoint_step_at_goal_does_nothing():
    q = np.array([1.0, 2.0, 3.0])
    qo = np.array([0.5, 0.5, 0.5])
    qo_new, moved = _step(
        q, qo, qo.copy(), 4.0, dict(mubar=50, kappa=10, eps=0.5, kappa_o=8, alpha=1, beta=1), 0.1
    )
    assert moved == 0.0
    np.testing.assert_array_equal(qo_new, qo)


@settings(max_examples=40, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, speed_sq=st.floats(0.01, 25.0), n=st.sampled_from([2, 3]))
def test_setpoint_step_rate_limited_continuous_limit(alpha, beta, seed, speed_sq, n):
    """Slow branch of eq. (6): ``||q^o'|| = eps kappa / mubar ||q'||^2 / ||dV^o/dq^o||``."""
    rng = np.random.default_rng(seed)
    q, qo, goal, p = _draw_step(rng, n, alpha, beta)
    c = q - qo
    c *= rng.uniform(0.3, 5.0) / np.linalg.norm(c)
    gap = np.linalg.norm(goal - qo)
    e = (goal - qo) / gap
    if c @ e >= 0:
        c = -c
    q = qo + c
    d = np.linalg.norm(c)
    cos = -(c @ e) / d  # cosine of the angle between dV^o/dq^o and the direction of motion
    assume(cos > 0.05)
    grad_norm = _grad_norm(c, alpha, beta)  # ||dV^o/dq|| = ||dV^o/dq^o||
    assert grad_norm == pytest.approx(objective_slope(d, alpha, beta), rel=1e-12)
    rate = p["eps"] * p["kappa"] / p["mubar"] * speed_sq / grad_norm
    for tau in (1e-5, 1e-6):
        dt = tau * min(gap, d) / rate  # small against both the gap and ||q - q^o||
        qo_new, moved = _step(q, qo, goal, speed_sq, p, dt)
        assert moved / dt == pytest.approx(rate, rel=1e-9)
        np.testing.assert_allclose((qo_new - qo) / dt, rate * e, rtol=1e-6, atol=1e-6 * rate)
        # V^o grows at the rate eq. (19) charges to the damping, times cos(angle(dV^o/dq^o, e))
        dv = _vo(q - qo_new, alpha, beta) - _vo(q - qo, alpha, beta)
        expected = p["eps"] * p["kappa"] * speed_sq / p["mubar"] * cos
        assert dv == pytest.approx(expected * dt, rel=1e-3, abs=1e-14 * alpha)
        assert dv <= _budget(p, speed_sq, dt) + 1e-15


@settings(max_examples=30, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, n=st.sampled_from([2, 3]))
def test_setpoint_step_fast_branch_continuous_limit(alpha, beta, seed, n):
    rng = np.random.default_rng(seed)
    q, qo, goal, p = _draw_step(rng, n, alpha, beta)
    c = q - qo
    gap = np.linalg.norm(goal - qo)
    e = (goal - qo) / gap
    if c @ e <= 0:
        q = qo - c
        c = -c
    assume(c @ e > 1e-2)
    dt = 1e-7
    qo_new, _ = _step(q, qo, goal, 0.0, p, dt)
    np.testing.assert_allclose((qo_new - qo) / dt, p["kappa_o"] * (goal - qo), rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------- eq. (22)


def _w_ref(c):
    """Eq. (22) with l the first index for which w != 0."""
    n = len(c)
    for l in range(n):
        w = np.full(n, c[l])
        w[l] = -(c.sum() - c[l])
        if np.any(w != 0):
            return w
    return np.zeros(n)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n=st.sampled_from([2, 3, 4, 5]))
def test_deadlock_direction_orthogonal(seed, n):
    rng = np.random.default_rng(seed)
    c = rng.normal(0, 5, n)
    out = np.empty(n)
    norm = deadlock_direction(c, out)
    assert abs(out @ c) <= 1e-12 * (c @ c)
    assert norm == pytest.approx(np.linalg.norm(out), rel=1e-14)
    np.testing.assert_allclose(out, _w_ref(c), rtol=1e-14, atol=1e-14)
    if n == 2:
        np.testing.assert_allclose(out, [-c[1], c[0]], rtol=1e-15)  # +90 degrees


def test_deadlock_direction_2d_rotation_sense():
    out = np.empty(2)
    for c in ([1.0, 0.0], [1.0, 1.0], [-2.0, 3.0], [0.5, -0.25], [-1.0, -1.0]):
        c = np.array(c)
        deadlock_direction(c, out)
        np.testing.assert_array_equal(out, [-c[1], c[0]])
        assert c[0] * out[1] - c[1] * out[0] > 0  # counter-clockwise
    # c_1 = 0: l = 1 still gives w = (-c_2, c_1) = (-2, 0) != 0, the same +90 degree sense
    c = np.array([0.0, 2.0])
    norm = deadlock_direction(c, out)
    np.testing.assert_array_equal(out, [-2.0, 0.0])
    assert norm == 2.0


def test_deadlock_direction_zero_and_leading_zeros():
    out = np.full(3, 9.0)
    assert deadlock_direction(np.zeros(3), out) == 0.0
    np.testing.assert_array_equal(out, 0.0)
    c = np.array([0.0, 1.5, -2.0])
    deadlock_direction(c, out)
    np.testing.assert_allclose(out, _w_ref(c))
    assert out @ c == pytest.approx(0.0, abs=1e-14)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n=st.sampled_from([2, 3, 4]), kappa_o=st.floats(0.1, 10.0), dt=st.floats(1e-4, 0.2))
def test_deadlock_rotate_exact_rotation(seed, n, kappa_o, dt):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-10, 10, n)
    c = rng.normal(0, 3, n)
    assume(np.linalg.norm(c) > 1e-3)
    qo = q - c
    d = np.linalg.norm(c)
    w = _w_ref(c)
    qo_new = qo.copy()
    angle = deadlock_rotate(q, qo_new, kappa_o, dt)
    c_new = q - qo_new
    assert np.linalg.norm(c_new) == pytest.approx(d, abs=1e-12 * (1 + d))
    assert angle == pytest.approx(kappa_o * np.linalg.norm(w) * dt / d, rel=1e-13)
    assume(angle < 3.0)
    # the angle actually turned, and its sense: q^o moves along +w, so c turns toward -w
    cos_t = (c @ c_new) / d**2
    sin_t = -(c_new @ w) / (d * np.linalg.norm(w))
    assert math.atan2(sin_t, cos_t) == pytest.approx(angle, rel=1e-9, abs=1e-12)
    # c_new stays in the plane of c and w
    basis = np.stack([c / d, w / np.linalg.norm(w)])
    np.testing.assert_allclose(basis.T @ (basis @ c_new), c_new, atol=1e-10)


def test_deadlock_rotate_small_step_is_eq_22():
    rng = np.random.default_rng(5)
    for n in (2, 3):
        q = rng.normal(size=n)
        c = rng.normal(size=n)
        qo = q - c
        kappa_o, dt = 8.0, 1e-7
        qo_new = qo.copy()
        deadlock_rotate(q, qo_new, kappa_o, dt)
        np.testing.assert_allclose((qo_new - qo) / dt, kappa_o * _w_ref(c), rtol=1e-5, atol=1e-6)
        # V^o is unchanged by the step, as in continuous time
        assert objective_value(np.linalg.norm(q - qo_new), 1.0, 1.0) == pytest.approx(
            objective_value(np.linalg.norm(c), 1.0, 1.0), abs=1e-14
        )


def test_deadlock_rotate_at_setpoint_is_noop():
    q = np.array([1.0, 2.0])
    qo = q.copy()
    assert deadlock_rotate(q, qo, 8.0, 0.1) == 0.0
    np.testing.assert_array_equal(qo, q)


DELTA, UPSILON = 0.2, 0.5


@pytest.mark.parametrize(
    ("speed", "uo", "ua", "uoa"),
    list(
        itertools.product(
            [0.0, DELTA / 2, DELTA, 2 * DELTA],
            [0.0, 1.0],
            [0.0, 1.0],
            [0.0, UPSILON / 2, UPSILON, 2 * UPSILON],
        )
    ),
)
def test_near_deadlock_truth_table(speed, uo, ua, uoa):
    expected = speed <= DELTA and uo != 0.0 and ua != 0.0 and uoa <= UPSILON
    assert bool(near_deadlock(speed, uo, ua, uoa, DELTA, UPSILON)) is expected
