"""Independent checks of the objective (eqs. 4, 5, 8), avoidance (eqs. 9-11) and the swarm law / V (3, 18).

Gradients are compared with central finite differences of the value functions; the swarm's V is
recomputed in plain numpy from the paper's formulas.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lagav_env.control import avoidance, objective
from lagav_env.control.avoidance import avoidance_slope, avoidance_value
from lagav_env.control.law import avoidance_sum, control_law
from lagav_env.control.objective import objective_slope, objective_value
from lagav_env.params import AgentParams, SwarmParams
from lagav_env.state import kernel_config
from lagav_env.vehicles import DoubleIntegrator, TerrainVehicle


def _params(f):
    return list(inspect.signature(getattr(f, "py_func", f)).parameters)


def objective_gradient(q, qo, alpha, beta, out):
    """The module's eq. (8) gradient into ``out``, returns ``d``; called by parameter name, so the
    offset form ``(c, ...)``, the ``(q, qo, ...)`` form and an indexed ``(q, qo, i, ...)`` form all work."""
    q, qo = np.asarray(q, float), np.asarray(qo, float)
    fn = objective.objective_gradient
    names = _params(fn)
    vals = {"c": q - qo, "q": q, "qo": qo, "alpha": alpha, "beta": beta, "out": out, "i": 0}
    if "i" in names:
        vals["q"], vals["qo"] = q[None, :], qo[None, :]
    return fn(*[vals[name] for name in names])


def avoidance_gradient(qi, qj, R, h, out):
    """The module's eq. (11) gradient ``dV^a_ij/dq_i`` into ``out``, returns ``d``; called by
    parameter name: ``(diff, ...)``, ``(qi, qj, ...)`` or an indexed ``(q, i, j, ...)`` form."""
    qi, qj = np.asarray(qi, float), np.asarray(qj, float)
    fn = avoidance.avoidance_gradient
    names = _params(fn)
    vals = {"diff": qi - qj, "qi": qi, "qj": qj, "q": np.stack([qi, qj]), "i": 0, "j": 1}
    vals.update(R=R, h=h, out=out)
    return fn(*[vals[name] for name in names])


FD = 1e-6
alphas = st.floats(0.05, 5.0)
betas = st.floats(0.1, 5.0)
seeds = st.integers(0, 2**31 - 1)


def _fd_grad(f, x, h=FD):
    g = np.empty_like(x)
    for k in range(len(x)):
        e = np.zeros_like(x)
        e[k] = h
        g[k] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def _vo(q, qo, alpha, beta):
    return objective_value(float(np.linalg.norm(q - qo)), alpha, beta)


def _va(qi, qj, R, h):
    return avoidance_value(float(np.linalg.norm(qi - qj)), R, h)


def _vo_ref(d, alpha, beta):
    """Eq. (5), written out independently."""
    return 2 * alpha / np.pi * np.arctan(beta * np.pi * d / (2 * alpha))


def _va_ref(d, R, h):
    """Eq. (10), written out independently."""
    if d >= R:
        return 0.0
    if d < h:
        return (R + h) / 2 - d
    return (d - R) ** 2 / (2 * (R - h))


# ---------------------------------------------------------------- objective, eqs. (5), (8)


@settings(max_examples=60, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds, n=st.sampled_from([2, 3, 4]))
def test_objective_gradient_matches_finite_differences(alpha, beta, seed, n):
    rng = np.random.default_rng(seed)
    qo = rng.uniform(-10, 10, n)
    c = rng.normal(size=n)
    c *= rng.uniform(0.01, 30.0) / np.linalg.norm(c)
    q = qo + c
    out = np.empty(n)
    d = objective_gradient(q, qo, alpha, beta, out)
    assert d == pytest.approx(np.linalg.norm(q - qo), rel=1e-12)
    fd_q = _fd_grad(lambda x: _vo(x, qo, alpha, beta), q)
    np.testing.assert_allclose(out, fd_q, atol=1e-7, rtol=1e-6)
    # dV^o/dq^o = -dV^o/dq
    fd_qo = _fd_grad(lambda x: _vo(q, x, alpha, beta), qo)
    np.testing.assert_allclose(-out, fd_qo, atol=1e-7, rtol=1e-6)
    # eq. (8) closed form and the slope function
    slope = 4 * alpha**2 * beta / (4 * alpha**2 + beta**2 * np.pi**2 * d**2)
    np.testing.assert_allclose(out, slope * (q - qo) / d, rtol=1e-12, atol=1e-15)
    assert objective_slope(d, alpha, beta) == pytest.approx(slope, rel=1e-12)
    assert np.linalg.norm(out) == pytest.approx(slope, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(alpha=alphas, beta=betas, d=st.floats(1e-9, 1e4))
def test_objective_properties_3_1_to_3_3(alpha, beta, d):
    v = objective_value(d, alpha, beta)
    assert v == pytest.approx(_vo_ref(d, alpha, beta), rel=1e-12)
    assert 0.0 < v < alpha  # Property 3.1
    assert 0.0 < objective_slope(d, alpha, beta) <= beta * (1 + 1e-15)  # Property 3.3 (to 1 ulp)
    # V^o is increasing in d, and its slope is the derivative of the value
    h = 1e-6 * max(d, 1e-3)
    if d > h:
        fd = (objective_value(d + h, alpha, beta) - objective_value(d - h, alpha, beta)) / (2 * h)
        assert fd == pytest.approx(objective_slope(d, alpha, beta), rel=1e-5, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(alpha=alphas, beta=betas, n=st.sampled_from([1, 2, 3]))
def test_objective_at_setpoint(alpha, beta, n):
    assert objective_value(0.0, alpha, beta) == 0.0  # Property 3.2
    assert objective_slope(0.0, alpha, beta) == pytest.approx(beta, rel=1e-15)  # cone: slope -> beta
    out = np.full(n, 7.0)
    d = objective_gradient(np.ones(n), np.ones(n), alpha, beta, out)
    assert d == 0.0
    np.testing.assert_array_equal(out, np.zeros(n))


@settings(max_examples=40, deadline=None)
@given(alpha=alphas, beta=betas, seed=seeds)
def test_objective_gradient_norm_bounded(alpha, beta, seed):
    rng = np.random.default_rng(seed)
    out = np.empty(3)
    for c in rng.normal(0, 10, (20, 3)) * rng.uniform(1e-6, 1, (20, 1)):
        objective_gradient(c, np.zeros(3), alpha, beta, out)
        assert np.linalg.norm(out) <= beta * (1 + 1e-12)


# ---------------------------------------------------------------- avoidance, eqs. (10), (11)

radii = st.tuples(st.floats(0.5, 10.0), st.floats(0.05, 0.95)).map(lambda t: (t[0], t[0] * t[1]))


@settings(max_examples=60, deadline=None)
@given(Rh=radii, piece=st.sampled_from(["inner", "ramp", "outer"]), u=st.floats(0.02, 0.98), seed=seeds)
def test_avoidance_gradient_matches_finite_differences(Rh, piece, u, seed):
    R, h = Rh
    d = {"inner": u * h, "ramp": h + u * (R - h), "outer": R * (1 + 2 * u)}[piece]
    # stay away from the breakpoints by more than the FD step
    gap = min(abs(d - h), abs(d - R), d)
    assume(gap > 1e-4)
    step = min(FD, 1e-3 * gap)  # the stencil must not straddle a breakpoint, nor see ||.||'s curvature
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 4))
    qj = rng.uniform(-10, 10, n)
    e = rng.normal(size=n)
    qi = qj + d * e / np.linalg.norm(e)
    out = np.empty(n)
    dd = avoidance_gradient(qi, qj, R, h, out)
    assert dd == pytest.approx(d, rel=1e-12)
    assert avoidance_value(d, R, h) == pytest.approx(_va_ref(d, R, h), rel=1e-12, abs=1e-15)
    fd_i = _fd_grad(lambda x: _va(x, qj, R, h), qi, step)
    np.testing.assert_allclose(out, fd_i, atol=1e-7, rtol=1e-6)
    # symmetric pair: dV^a/dq_j = -dV^a/dq_i
    fd_j = _fd_grad(lambda x: _va(qi, x, R, h), qj, step)
    np.testing.assert_allclose(-out, fd_j, atol=1e-7, rtol=1e-6)
    # eq. (11) as printed (with the distance of the rounded difference)
    diff = qi - qj
    d = np.linalg.norm(diff)
    if piece == "outer":
        ref = np.zeros(n)
    elif piece == "inner":
        ref = -diff / d
    else:
        ref = (1 - R / d) * diff / (R - h)
    np.testing.assert_allclose(out, ref, atol=1e-14, rtol=1e-12)
    assert np.linalg.norm(out) <= 1 + 1e-12  # Property 3.4


@settings(max_examples=40, deadline=None)
@given(Rh=radii)
def test_avoidance_continuity_at_breakpoints(Rh):
    R, h = Rh
    for b in (h, R):
        left, right = b * (1 - 1e-12), b * (1 + 1e-12)
        assert avoidance_value(left, R, h) == pytest.approx(avoidance_value(b, R, h), abs=1e-10)
        assert avoidance_value(right, R, h) == pytest.approx(avoidance_value(b, R, h), abs=1e-10)
        assert avoidance_slope(left, R, h) == pytest.approx(avoidance_slope(right, R, h), abs=1e-9)
        # the gradient vector, from the function that returns it
        gl, gr = np.empty(2), np.empty(2)
        avoidance_gradient(np.array([left, 0.0]), np.zeros(2), R, h, gl)
        avoidance_gradient(np.array([right, 0.0]), np.zeros(2), R, h, gr)
        np.testing.assert_allclose(gl, gr, atol=1e-9)
    assert avoidance_value(h, R, h) == pytest.approx((R - h) / 2, rel=1e-12)
    assert avoidance_slope(h * (1 - 1e-12), R, h) == -1.0
    assert avoidance_slope(h, R, h) == pytest.approx(-1.0, rel=1e-12)
    assert avoidance_value(R, R, h) == 0.0
    assert avoidance_slope(R, R, h) == 0.0


@settings(max_examples=60, deadline=None)
@given(Rh=radii, d=st.floats(0.0, 30.0))
def test_avoidance_bounds(Rh, d):
    R, h = Rh
    v = avoidance_value(d, R, h)
    assert 0.0 <= v <= (R + h) / 2
    assert -1.0 <= avoidance_slope(d, R, h) <= 0.0
    assert v == pytest.approx(_va_ref(d, R, h), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_avoidance_gradient_zero_at_coincidence(n):
    out = np.full(n, 3.0)
    d = avoidance_gradient(np.full(n, 2.0), np.full(n, 2.0), 6.0, 5.5, out)
    assert d == 0.0
    np.testing.assert_array_equal(out, np.zeros(n))
    assert avoidance_value(0.0, 6.0, 5.5) == pytest.approx((6.0 + 5.5) / 2)


# ---------------------------------------------------------------- the swarm: eqs. (3), (9), (18)

R_SW, H_SW, R_MIN = 6.0, 4.5, 4.0


def _swarm(n, N, seed):
    rng = np.random.default_rng(seed)
    agents = []
    for i in range(N):
        if i % 2 == 0:
            veh = DoubleIntegrator(float(rng.uniform(1.0, 4.0)))
        else:
            veh = TerrainVehicle(2.0, 0.3, 0.8, n)
        agents.append(
            AgentParams(
                vehicle=veh,
                mu=float(rng.uniform(500, 1500)),
                kappa=float(rng.uniform(5, 12)),
                alpha=float(rng.uniform(0.1, 3.0)),
                beta=float(rng.uniform(0.5, 2.0)),
            )
        )
    return SwarmParams(agents=tuple(agents), R=R_SW, r=R_MIN, h=H_SW, n=n)


def _state(params, seed):
    """Random positions with pairs on every piece of eq. (10), all away from breakpoints."""
    rng = np.random.default_rng(seed)
    N, n = params.N, params.n
    for _ in range(1000):
        q = rng.uniform(-6, 6, (N, n))
        qo = q + rng.normal(0, 3, (N, n))
        dist = np.linalg.norm(q[:, None] - q[None], axis=-1)[np.triu_indices(N, 1)]
        if (
            np.min(np.abs(dist - H_SW)) > 1e-3
            and np.min(np.abs(dist - R_SW)) > 1e-3
            and np.min(dist) > 1e-3
            and np.min(np.linalg.norm(q - qo, axis=1)) > 1e-3
        ):
            v = rng.normal(0, 2, (N, n))
            return q, v, qo
    raise AssertionError("could not draw a state")


def _V_ref(params, q, v, qo):
    """Eq. (18) in numpy: 1/2 sum_i sum_{j != i} V^a_ij + sum_i (V^o_i + v^T M v / (2 mubar_i))."""
    ag = params.kernel
    N = params.N
    total = 0.0
    for i in range(N):
        for j in range(N):
            if i != j:
                total += 0.5 * _va_ref(np.linalg.norm(q[i] - q[j]), params.R, params.h)
        total += _vo_ref(np.linalg.norm(q[i] - qo[i]), ag.alpha[i], ag.beta[i])
        M = params.agents[i].vehicle.mass_matrix(q[i])
        total += 0.5 * v[i] @ M @ v[i] / ag.mubar[i]
    return total


def _run_law(params, q, v, qo):
    N, n = q.shape
    uo, ua, u = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    nearest, close = np.empty(N), np.empty(N, dtype=np.int64)
    V = control_law(q, v, qo, params.kernel, kernel_config(params), uo, ua, u, nearest, close)
    dist = np.linalg.norm(q[:, None] - q[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    np.testing.assert_allclose(nearest, dist.min(axis=1), rtol=1e-14)
    np.testing.assert_array_equal(close, (dist <= params.r).sum(axis=1))
    return V, nearest.min(), uo, ua, u


@pytest.mark.parametrize(("n", "N", "seed"), [(2, 5, 10), (2, 7, 11), (3, 6, 12), (3, 4, 13)])
def test_control_law_V_and_forces(n, N, seed):
    params = _swarm(n, N, seed)
    ag = params.kernel
    q, v, qo = _state(params, seed + 100)
    V, dmin, uo, ua, u = _run_law(params, q, v, qo)

    assert V == pytest.approx(_V_ref(params, q, v, qo), rel=1e-12, abs=1e-12)
    dist = np.linalg.norm(q[:, None] - q[None], axis=-1)[np.triu_indices(N, 1)]
    assert dmin == pytest.approx(dist.min(), rel=1e-14)

    zero_v = np.zeros_like(v)

    def potential(qq, which, i):
        """V with v = 0 (eq. 18's potential part), or its V^o / V^a pieces, as a function of q_i."""
        Q = q.copy()
        Q[i] = qq
        if which == "all":
            return _V_ref(params, Q, zero_v, qo)
        if which == "obj":
            return _vo_ref(np.linalg.norm(Q[i] - qo[i]), ag.alpha[i], ag.beta[i])
        return _V_ref(params, Q, zero_v, Q)  # qo = q: V^o = 0, only the pair terms remain

    for i in range(N):
        g_all = _fd_grad(lambda x, i=i: potential(x, "all", i), q[i])
        g_obj = _fd_grad(lambda x, i=i: potential(x, "obj", i), q[i])
        g_avo = _fd_grad(lambda x, i=i: potential(x, "avo", i), q[i])
        scale = ag.mubar[i]
        np.testing.assert_allclose(u[i], -scale * g_all - ag.kappa[i] * v[i], atol=1e-6 * scale, rtol=1e-6)
        np.testing.assert_allclose(uo[i], -scale * g_obj, atol=1e-6 * scale, rtol=1e-6)
        np.testing.assert_allclose(ua[i], -scale * g_avo, atol=1e-6 * scale, rtol=1e-6)
        np.testing.assert_allclose(u[i], uo[i] + ua[i] - ag.kappa[i] * v[i], rtol=1e-14, atol=1e-12)


def test_control_law_pieces_exercised():
    """The random states above really do cover the three pieces of eq. (10)."""
    seen = set()
    for n, N, seed in [(2, 5, 10), (2, 7, 11), (3, 6, 12), (3, 4, 13)]:
        params = _swarm(n, N, seed)
        q, _, _ = _state(params, seed + 100)
        dist = np.linalg.norm(q[:, None] - q[None], axis=-1)[np.triu_indices(N, 1)]
        seen |= {"inner" if d < H_SW else "ramp" if d < R_SW else "outer" for d in dist}
    assert seen == {"inner", "ramp", "outer"}


def _avoidance_sum(q, grad, r=1.0):
    """avoidance_sum, returning (pair sum, smallest pair distance) after checking nearest/close."""
    N = q.shape[0]
    nearest, close = np.empty(N), np.empty(N, dtype=np.int64)
    pair_sum = avoidance_sum(q, R_SW, H_SW, r, grad, nearest, close)
    dist = np.linalg.norm(q[:, None] - q[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    np.testing.assert_allclose(nearest, dist.min(axis=1), rtol=1e-14)
    np.testing.assert_array_equal(close, (dist <= r).sum(axis=1))
    return pair_sum, nearest.min()


@settings(max_examples=30, deadline=None)
@given(seed=seeds, N=st.integers(2, 8), n=st.sampled_from([2, 3]))
def test_avoidance_sum(seed, N, n):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-8, 8, (N, n))
    grad = np.full((N, n), 99.0)
    pair_sum, dmin = _avoidance_sum(q, grad)
    dist = np.linalg.norm(q[:, None] - q[None], axis=-1)
    iu = np.triu_indices(N, 1)
    assert dmin == pytest.approx(dist[iu].min(), rel=1e-14)
    assert pair_sum == pytest.approx(sum(_va_ref(d, R_SW, H_SW) for d in dist[iu]), rel=1e-12, abs=1e-14)
    ref = np.zeros((N, n))
    out = np.empty(n)
    for i in range(N):
        for j in range(N):
            if i != j:
                avoidance_gradient(q[i], q[j], R_SW, H_SW, out)
                ref[i] += out
    np.testing.assert_allclose(grad, ref, atol=1e-12)
    # Newton's third law for the avoidance forces: they sum to zero
    np.testing.assert_allclose(grad.sum(axis=0), 0.0, atol=1e-10)


def test_avoidance_sum_single_agent_and_far_apart():
    grad = np.full((1, 2), 5.0)
    pair_sum, dmin = _avoidance_sum(np.zeros((1, 2)), grad)
    assert pair_sum == 0.0
    assert math.isinf(dmin)
    np.testing.assert_array_equal(grad, 0.0)
    q = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 50.0]])
    grad = np.full((3, 2), 5.0)
    pair_sum, dmin = _avoidance_sum(q, grad)
    assert pair_sum == 0.0
    assert dmin == pytest.approx(50.0)
    np.testing.assert_array_equal(grad, 0.0)
