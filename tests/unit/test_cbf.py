"""The CBF-QP filter's maths: the exact small QP against brute-force references, and the barrier.

:func:`lagav_env.control.cbf.project_ball_halfspaces` is checked on random instances in 2-D and
3-D against a dense grid of the ball (every feasible grid point bounds the optimum's cost from
above, so a feasible answer at most as costly as the best grid point is optimal up to the grid's
resolution) and, where scipy is installed, against SLSQP from several starts; infeasible
instances must be reported as such. The barrier's derivative is checked by finite differences
along trajectories, and the linear constraint against it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lagav_env.control.cbf import (
    DEFAULT_GAMMA,
    INFEASIBLE,
    KEPT,
    PROJECTED,
    QP_TOL,
    barrier_rate,
    cbf_forces,
    cbf_forces_sensed,
    pair_barrier,
    pair_bound,
    project_ball_halfspaces,
    qp_scratch,
)
from lagav_env.control.faults import read_pair, sensor_faults

GRID = {2: 601, 3: 81}  # points per axis of the reference grid over [-1, 1]^n


def solve(y, G, c):
    """``(status, x)`` of the routine for one instance."""
    y, G, c = (np.asarray(a, dtype=float) for a in (y, G, c))
    G = G.reshape(len(c), y.shape[0])
    keep, sub, work = qp_scratch(len(c))
    x = np.empty(y.shape[0])
    status = project_ball_halfspaces(y, G, c, len(c), x, keep, sub, work, QP_TOL)
    return status, x


def grid_points(n: int) -> np.ndarray:
    axis = np.linspace(-1.0, 1.0, GRID[n])
    points = np.stack(np.meshgrid(*[axis] * n, indexing="ij"), -1).reshape(-1, n)
    return points[np.einsum("ij,ij->i", points, points) <= 1.0]


POINTS = {n: grid_points(n) for n in GRID}


def grid_reference(y, G, c):
    """The feasible grid points' least cost and the grid's largest feasibility margin."""
    P = POINTS[len(y)]
    margin = np.min(c[None, :] - P @ G.T, axis=1) if len(c) else np.full(len(P), np.inf)
    ok = margin >= 0
    cost = np.sum((P[ok] - y) ** 2, axis=1).min() if ok.any() else math.inf
    return cost, margin.max()


def random_instance(rng, n: int, kind: str):
    """Unit rows G, bounds c and a target y; ``kind`` steers whether the ball binds."""
    m = int(rng.integers(1, 7))
    G = rng.normal(size=(m, n))
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    c = rng.uniform(-0.9, 0.9, m)
    direction = rng.normal(size=n)
    direction /= np.linalg.norm(direction)
    radius = {"inside": rng.uniform(0.0, 0.9), "outside": rng.uniform(1.2, 3.0)}[kind]
    return radius * direction, G, c


def check_against_grid(y, G, c):
    status, x = solve(y, G, c)
    best, margin = grid_reference(y, G, c)
    spacing = 2.0 / (GRID[len(y)] - 1)
    if status == INFEASIBLE:
        assert margin < 0, f"reported infeasible, but a grid point is feasible (margin {margin})"
        return status
    assert np.linalg.norm(x) <= 1 + 1e-9 and np.all(G @ x <= c + 1e-9), "the answer is infeasible"
    cost = float(np.sum((x - y) ** 2))
    if margin > 2 * spacing:  # the grid surely has feasible points near the optimum
        assert cost <= best + 1e-12, (cost, best)
        assert cost >= best - 4 * spacing * (1 + np.linalg.norm(y)), (cost, best)
    if status == KEPT:
        np.testing.assert_array_equal(x, y)
    return status


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("kind", ["inside", "outside"])
def test_the_qp_matches_a_dense_grid_on_random_instances(n, kind):
    rng = np.random.default_rng(100 * n + len(kind))
    statuses = [check_against_grid(*random_instance(rng, n, kind)) for _ in range(50 if n == 2 else 25)]
    assert PROJECTED in statuses and INFEASIBLE in statuses  # not only y itself
    if kind == "inside":
        assert KEPT in statuses


@pytest.mark.parametrize("n", [2, 3])
def test_the_qp_matches_slsqp_from_several_starts(n):
    optimize = pytest.importorskip("scipy.optimize")
    rng = np.random.default_rng(7 + n)
    compared = 0
    for trial in range(80):
        y, G, c = random_instance(rng, n, "outside" if trial % 2 else "inside")
        status, x = solve(y, G, c)
        constraints = [
            {"type": "ineq", "fun": lambda z, G=G, c=c: c - G @ z, "jac": lambda z, G=G: -G},
            {"type": "ineq", "fun": lambda z: 1.0 - z @ z, "jac": lambda z: -2.0 * z},
        ]
        best = math.inf
        for start in [np.zeros(n), *rng.normal(scale=0.5, size=(4, n))]:
            res = optimize.minimize(
                lambda z, y=y: np.sum((z - y) ** 2), start, jac=lambda z, y=y: 2 * (z - y),
                constraints=constraints, method="SLSQP", options={"ftol": 1e-13, "maxiter": 500},
            )  # fmt: skip
            if max(np.max(G @ res.x - c), res.x @ res.x - 1.0) < 1e-8:
                best = min(best, res.fun)
        if status == INFEASIBLE:
            assert best == math.inf, f"SLSQP found a point of an instance called infeasible: {trial}"
            continue
        assert best < math.inf or status == KEPT
        if best < math.inf:
            assert np.sum((x - y) ** 2) <= best + 1e-7, trial
            compared += 1
    assert compared > 40


def test_infeasible_instances_are_detected():
    g = np.array([1.0, 0.0])
    assert solve([0.5, 0.0], [g], [-1.2])[0] == INFEASIBLE  # the half-plane misses the ball
    assert solve([0.5, 0.0], [g, -g], [-0.3, -0.3])[0] == INFEASIBLE  # two half-planes that miss each other
    # three half-planes around the origin, each wide but together empty inside the ball
    rows = [[math.cos(a), math.sin(a)] for a in (0.0, 2.0944, 4.1888)]
    assert solve([0.0, 0.0], rows, [-0.55] * 3)[0] == INFEASIBLE
    # 3-D: a slab thinner than nothing, and four planes closing a tetrahedron off the ball
    e = np.eye(3)
    assert solve([0.1, 0.2, 0.3], [e[2], -e[2]], [-0.1, -0.1])[0] == INFEASIBLE
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3)
    assert solve([0.0, 0.0, 0.0], tetra, [-0.4] * 4)[0] == INFEASIBLE
    assert solve([0.0, 0.0, 0.0], tetra, [-0.2] * 4)[0] == INFEASIBLE
    assert solve([0.0, 0.0, 0.0], tetra, [0.2] * 4)[0] == KEPT


def test_degenerate_instances():
    g = np.array([1.0, 0.0])
    # a half-plane tangent to the ball: the one feasible point (-1, 0)
    status, x = solve([0.3, 0.4], [g], [-1.0])
    assert status == PROJECTED and np.allclose(x, [-1.0, 0.0], atol=1e-9)
    # duplicate rows (a neighbour counted twice)
    status, x = solve([0.9, 0.3], [g, g], [0.2, 0.2])
    assert status == PROJECTED and np.allclose(x, [0.2, 0.3])
    # y on the axis of the plane's circle in 3-D (w = 0): the projection onto the plane is inside
    status, x = solve([2.0, 0.0, 0.0], [[1.0, 0.0, 0.0]], [0.6])
    assert status == PROJECTED and np.allclose(x, [0.6, 0.0, 0.0])
    # ... and with the ball binding as well: the nearest point of the circle x_1 = 0.6, |x| = 1
    status, x = solve([2.0, 2.0, 0.0], [[1.0, 0.0, 0.0]], [0.6])
    assert status == PROJECTED and np.allclose(x, [0.6, 0.8, 0.0])
    # rows with c >= 1 are implied by the ball and change nothing
    assert solve([0.3, 0.1], [g, -g], [1.0, 5.0])[0] == KEPT
    status, x = solve([3.0, 0.0], [[0.0, 1.0]], [1.5])
    assert status == PROJECTED and np.allclose(x, [1.0, 0.0])


def test_dependent_rows_met_before_the_optimum_are_skipped():
    # rows 0 and 1 coincide: their pair, the first pair tried, has a singular Gram matrix
    status, x = solve([3.0, 3.0], [[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [0.5, 0.5, 0.5])
    assert status == PROJECTED
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-12)


def test_a_dependent_triple_met_before_the_optimum_is_skipped():
    """Row 2 is ``0.5 g_0 + 2 g_1`` (normalised): the first triple tried, (0, 1, 2), has a singular
    Gram matrix. Solved regardless, it gives a point that passes the feasibility and multiplier
    tests but is not the optimum (found by a search over such instances)."""
    g0, g1 = np.array([-0.3, 0.5, -1.0]), np.array([0.8, -0.7, -0.8])
    G = np.array([g0, g1, 0.5 * g0 + 2.0 * g1, [-0.6, -0.3, -0.9]])
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    y, c = np.array([0.1, 0.2, -6.2]), np.array([0.49, 0.49, 0.14, 0.51])
    assert check_against_grid(y, G, c) == PROJECTED
    np.testing.assert_allclose(solve(y, G, c)[1], [-0.32187802, 0.05898743, -0.44115889], atol=1e-8)


def test_a_row_violated_by_less_than_the_tolerance_leaves_a_feasible_point():
    status, x = solve([0.3, 0.4], [[1.0, 0.0]], [-1.0 - 0.2 * QP_TOL])  # just past tangent
    assert status == PROJECTED and np.allclose(x, [-1.0, 0.0], atol=1e-9)
    assert solve([0.3, 0.4], [[1.0, 0.0]], [-1.0 - 5 * QP_TOL])[0] == INFEASIBLE


def test_a_feasible_point_of_the_sphere_without_kkt_multipliers_is_passed_over():
    """Row 0's circle point (0.5, 0.866) is feasible and tried first, but its multiplier is
    negative (``g.y - (1 + nu) c = 1.5 - 3.46 * 0.5 < 0``); the optimum lies on row 1's circle."""
    status, x = solve([1.5, 3.0], [[1.0, 0.0], [0.0, 1.0]], [0.5, 0.88])
    assert status == PROJECTED
    np.testing.assert_allclose(x, [math.sqrt(1 - 0.88**2), 0.88], atol=1e-12)


@pytest.mark.parametrize(
    ("y", "rows", "c", "optimum"),
    [  # the lens of the next test (its vertex), and a 3-D corner whose vertex needs three rows
        ([5.0, 0.0], [[math.cos(0.2), math.sin(0.2)], [math.cos(0.2), -math.sin(0.2)]], [0.5, 0.5],
         [0.5 / math.cos(0.2), 0.0]),
        ([3.0, 2.0, 1.0], np.eye(3), [0.3, 0.3, 0.3], [0.3, 0.3, 0.3]),
    ],
    ids=["2-D", "3-D"],
)  # fmt: skip
def test_only_the_kept_rows_are_read(y, rows, c, optimum):
    """A row with c >= 1 is dropped, so ``keep`` lists fewer rows than ``G`` has: the entries of
    the scratch beyond the kept ones (here a sentinel no row has) must never be read."""
    n = len(y)
    G = np.vstack([rows, np.eye(n)[:1]])
    c = np.array([*c, 5.0])  # a last row that the ball implies
    keep, sub, work = qp_scratch(len(c))
    keep[:], sub[:] = 2**40, 2**40
    x = np.empty(n)
    assert project_ball_halfspaces(np.array(y), G, c, len(c), x, keep, sub, work, QP_TOL) == PROJECTED
    np.testing.assert_allclose(x, optimum, atol=1e-12)


def test_a_two_dimensional_lens_has_its_vertex_as_optimum():
    # two half-planes whose intersection with the ball is a thin lens; y far beyond its vertex
    a = 0.2
    rows = [[math.cos(a), math.sin(a)], [math.cos(a), -math.sin(a)]]
    status, x = solve([5.0, 0.0], rows, [0.5, 0.5])
    assert status == PROJECTED
    np.testing.assert_allclose(x, [0.5 / math.cos(a), 0.0], atol=1e-12)


# -- the barrier ---------------------------------------------------------------------------------


def test_the_barrier_rate_matches_finite_differences_along_trajectories():
    rng = np.random.default_rng(3)
    A, Ds, eps = 7.0, 2.0, 1e-6
    for _ in range(50):
        n = int(rng.choice([2, 3]))
        p0 = rng.normal(size=n) * 3
        p0 *= (Ds + rng.uniform(0.2, 4.0)) / np.linalg.norm(p0)
        v0, a = rng.normal(size=(2, n)) * [[2.0], [3.0]]
        jerk = rng.normal(size=n)

        def state(t, p0=p0, v0=v0, a=a, jerk=jerk):  # relative motion with a changing acceleration
            return (
                p0 + v0 * t + a * t**2 / 2 + jerk * t**3 / 6,
                v0 + a * t + jerk * t**2 / 2,
                a + jerk * t,
            )

        t = 0.05
        ahead, behind = pair_barrier(*state(t + eps)[:2], A, Ds), pair_barrier(*state(t - eps)[:2], A, Ds)
        numeric = (ahead - behind) / (2 * eps)
        dp, dv, da = state(t)
        assert barrier_rate(dp, dv, da, A, Ds) == pytest.approx(numeric, rel=1e-6, abs=1e-6)


def test_the_linear_constraint_is_the_condition_on_h_dot():
    """``-dp.da <= b`` holds exactly when ``h' >= -gamma h^3``: ``h' + gamma h^3 = (b + dp.da) / d``."""
    rng = np.random.default_rng(4)
    A, Ds, gamma = 1000.0, 2.0, 0.3
    for _ in range(200):
        dp = rng.normal(size=2) * 4
        dp *= (Ds + rng.uniform(0.01, 4.0)) / np.linalg.norm(dp)
        dv, da = rng.normal(size=2) * 10, rng.normal(size=2) * 500
        h, b = pair_bound(dp, dv, A, Ds, gamma)
        assert h == pytest.approx(pair_barrier(dp, dv, A, Ds))
        lhs = barrier_rate(dp, dv, da, A, Ds) + gamma * h**3
        assert lhs == pytest.approx((b + dp @ da) / np.linalg.norm(dp), rel=1e-9, abs=1e-6)
    assert pair_bound(np.array([1.5, 0.0]), np.zeros(2), A, Ds, gamma) == (-math.inf, -math.inf)
    assert pair_barrier(np.array([0.0, 2.0]), np.ones(2), A, Ds) == -math.inf  # d = D_s: left the domain


def test_the_barrier_is_the_braking_condition():
    """``h >= 0`` exactly when braking the approach at ``A`` stops it before ``D_s``."""
    A, Ds, d = 10.0, 2.0, 3.0
    stop = math.sqrt(2 * A * (d - Ds))  # the fastest approach that can still stop in time
    dp = np.array([d, 0.0])
    assert pair_barrier(dp, np.array([-stop, 0.0]), A, Ds) == pytest.approx(0.0, abs=1e-12)
    assert pair_barrier(dp, np.array([-stop * 1.01, 0.0]), A, Ds) < 0
    assert pair_barrier(dp, np.array([-stop * 0.99, 3.0]), A, Ds) > 0  # tangential speed does not count


def test_at_the_safety_distance_no_barrier_is_left():
    """At ``d = D_s`` exactly the pair is already at the distance it must keep: ``h = -inf`` and no
    bound, whatever the relative velocity (``sqrt(2 A (d - D_s))`` would be 0 and the bound divide by it)."""
    Ds = 2.0
    dp = np.array([Ds, 0.0])
    for dv in (np.array([1.0, 0.0]), np.array([-1.0, 0.5])):
        assert pair_barrier(dp, dv, 10.0, Ds) == -math.inf
        assert pair_bound(dp, dv, 10.0, Ds, 1.0) == (-math.inf, -math.inf)


# -- the swarm filter ----------------------------------------------------------------------------


def filter_swarm(q, v, u_ext, mu, mass, R=6.0, Ds=2.0, gamma=1.0, dt=0.01):
    N, n = q.shape
    keep, sub, work = qp_scratch(N)
    u = np.empty((N, n))
    status = np.empty(N, dtype=np.int64)
    h_min = cbf_forces(
        q, v, u_ext, mu, mass, R, Ds, gamma, dt, u, status, np.empty((N, n)), np.empty(N), keep, sub, work,
        np.empty(n), np.empty(n),
    )  # fmt: skip
    return u, status, h_min


def test_each_agent_takes_its_share_of_the_pair_constraint():
    """Heterogeneous pair: each agent's filtered acceleration meets ``-dp.a_i <= alpha_i b / A``, so
    the two together meet the pair's ``-dp.(a_i - a_j) <= b``; the tighter ones bind."""
    q = np.array([[0.0, 0.0], [3.0, 0.5]])
    v = np.array([[4.0, 0.0], [-3.0, 0.2]])
    mu, mass = np.array([50.0, 80.0]), np.array([1.0, 2.0])
    u_ext = np.array([[50.0, 0.0], [-80.0, 0.0]])  # both push at the full force toward the other
    u, status, h_min = filter_swarm(q, v, u_ext, mu, mass, gamma=0.01)
    assert list(status) == [PROJECTED, PROJECTED]
    alpha = mu / mass
    A = alpha.sum()
    dp, dv = q[0] - q[1], v[0] - v[1]
    h, b = pair_bound(dp, dv, A, 2.0, 0.01)
    assert h_min == pytest.approx(h)
    a = u / mass[:, None]
    assert -dp @ a[0] == pytest.approx(alpha[0] * b / A)  # binding: the push is cut back to the share
    assert dp @ a[1] == pytest.approx(alpha[1] * b / A)
    assert -dp @ (a[0] - a[1]) == pytest.approx(b)
    assert np.all(np.linalg.norm(u, axis=1) <= mu + 1e-9)


def test_a_lone_agent_keeps_its_force_exactly_and_neighbours_beyond_R_do_not_count():
    q = np.array([[0.0, 0.0], [6.0, 0.0]])  # exactly R apart: not sensed
    u_ext = np.array([[500.0, 0.0], [-500.0, 0.0]])
    u, status, h_min = filter_swarm(q, np.zeros((2, 2)), u_ext, np.full(2, 500.0), np.ones(2))
    assert list(status) == [KEPT, KEPT] and h_min == math.inf
    np.testing.assert_array_equal(u, u_ext)


def test_inside_the_safety_distance_the_agent_brakes_without_reversing():
    q = np.array([[0.0, 0.0], [1.5, 0.0]])  # closer than D_s = 2: the barrier is undefined
    v = np.array([[2.0, 0.0], [-30.0, 40.0]])
    u, status, h_min = filter_swarm(q, v, np.zeros((2, 2)), np.full(2, 500.0), np.ones(2), dt=0.01)
    assert list(status) == [INFEASIBLE, INFEASIBLE] and h_min == -math.inf
    np.testing.assert_allclose(u[0], [-200.0, 0.0])  # m |v| / dt = 200 N stops it within the step
    np.testing.assert_allclose(u[1], -500.0 * v[1] / 50.0)  # 50 m/s: the full force, against v
    u, _, _ = filter_swarm(
        q, np.array([[0.5, 0.0], [0.0, 0.0]]), np.ones((2, 2)), np.full(2, 500.0), np.ones(2)
    )
    np.testing.assert_allclose(u[0], [-50.0, 0.0])  # slow: m |v| / dt = 50 N
    np.testing.assert_array_equal(u[1], 0.0)  # at rest: no force


def closest_approach_of_a_pushed_pair(gamma: float, dt: float = 0.01, steps: int = 300) -> float:
    """Two unit masses at rest 5.9 m apart (R = 6, D_s = 2), each pushed at the full mu = 500 N
    toward the other through the filter, integrated by semi-implicit Euler: the smallest distance."""
    q, v = np.array([[0.0, 0.0], [5.9, 0.0]]), np.zeros((2, 2))
    push = np.array([[500.0, 0.0], [-500.0, 0.0]])
    closest = math.inf
    for _ in range(steps):
        u, _, _ = filter_swarm(q, v, push, np.full(2, 500.0), np.ones(2), gamma=gamma, dt=dt)
        v += dt * u
        q += dt * v
        closest = min(closest, float(np.linalg.norm(q[0] - q[1])))
    return closest


def test_the_default_gain_keeps_a_pushed_pair_apart_where_the_references_does_not():
    """Why DEFAULT_GAMMA is 1e-3: with gamma h^2 dt far above 1 (the reference's gamma = 1) the
    sampled filter overshoots h = 0 within a step and the pair ends inside D_s."""
    assert closest_approach_of_a_pushed_pair(DEFAULT_GAMMA) > 2.0
    assert closest_approach_of_a_pushed_pair(1.0) < 2.0


def sensing_swarm():
    """Agent 0 pushed toward agent 1 (5.95 m off, approaching: inside R, its row binds); agent 2
    8 m off and closing at 100 m/s (beyond R: no row, though it would bind); agent 3 alone."""
    q = np.array([[0.0, 0.0], [5.95, 0.0], [0.0, 8.0], [20.0, 20.0]])
    v = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, -100.0], [0.0, 0.0]])
    u_ext = np.array([[500.0, 0.0], [-500.0, 0.0], [0.0, 0.0], [-500.0, 0.0]])
    return q, v, u_ext, np.full(4, 500.0), np.ones(4)


def filter_sensed(q, v, u_ext, mu, mass, sensor, qh, vh, tick=5, R=6.0, Ds=2.0, gamma=DEFAULT_GAMMA, dt=0.01):
    N, n = q.shape
    keep, sub, work = qp_scratch(N)
    u = np.empty((N, n))
    status = np.empty(N, dtype=np.int64)
    cbf_forces_sensed(
        q, v, u_ext, mu, mass, R, Ds, gamma, dt, u, status, np.empty((N, n)), np.empty(N), keep, sub, work,
        np.empty(n), np.empty(n), sensor, qh, vh, tick,
    )  # fmt: skip
    return u, status


def test_the_sensing_path_with_exact_readings_is_the_perfect_filter():
    """A delayed sensor whose history holds the current state reads the truth: the all-pairs path
    it takes must give the perfect filter's forces bit for bit (rows by range R, none for self)."""
    q, v, u_ext, mu, mass = sensing_swarm()
    expected, expected_status, _ = filter_swarm(q, v, u_ext, mu, mass, gamma=DEFAULT_GAMMA)
    assert list(expected_status) == [PROJECTED, PROJECTED, KEPT, KEPT]
    np.testing.assert_array_equal(expected[3], u_ext[3])
    history = np.stack([q, q]), np.stack([v, v])
    u, status = filter_sensed(q, v, u_ext, mu, mass, sensor_faults(delay=1), *history)
    np.testing.assert_array_equal(status, expected_status)
    np.testing.assert_array_equal(u, expected)


def test_each_agent_filters_against_its_own_noisy_readings():
    """Under noise, agent i's force is the perfect filter's for the swarm as i reads it: neighbour
    j at ``q_i - dp~_ij`` with velocity ``v_i - dv~_ij`` (:func:`read_pair`)."""
    q, v, u_ext, mu, mass = sensing_swarm()
    sensor = sensor_faults(noise=0.3, vel_noise=2.0, seed=11)
    history = q[None].copy(), v[None].copy()
    u, status = filter_sensed(q, v, u_ext, mu, mass, sensor, *history)
    N, n = q.shape
    for i in range(N):
        seen_q, seen_v = [q[i]], [v[i]]
        for j in range(N):
            dp, dv = np.empty(n), np.empty(n)
            if j != i and read_pair(q, v, *history, 5, sensor, i, j, dp, dv, np.empty(n)):
                seen_q.append(q[i] - dp)
                seen_v.append(v[i] - dv)
        k = len(seen_q)
        rows = np.r_[i, [j for j in range(N) if j != i]][:k]  # mu = 500, m = 1 for all: any order
        alone, alone_status, _ = filter_swarm(
            np.array(seen_q), np.array(seen_v), u_ext[rows], mu[:k], mass[:k], gamma=DEFAULT_GAMMA
        )
        assert status[i] == alone_status[0], i
        np.testing.assert_allclose(u[i], alone[0], rtol=1e-12, atol=1e-9)
    assert list(status[:2]) == [PROJECTED, PROJECTED]  # the noise leaves the binding rows binding
