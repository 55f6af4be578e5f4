"""The cell list against the all-pairs loops: same neighbours, slots, nearest distances, counts, forces."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lagav_env
from lagav_env.control.law import (
    avoidance_sum,
    avoidance_sum_cells,
    avoidance_sum_listed,
    avoidance_sum_pairs,
)
from lagav_env.neighbors import (
    SKIN,
    build_grid,
    empty_grid,
    outgrown,
    pair_list,
    pair_list_pays,
    sort_ascending,
    use_cells,
    within,
)
from lagav_env.sensing import (
    BASE_FIELDS,
    ObservationLayout,
    base_layout,
    observe_swarms,
    sense_neighbors,
    sense_neighbors_on,
)
from lagav_env.sim import run_steps
from lagav_env.state import (
    MAX_CLOSE,
    MODE_ADDITIVE,
    MODE_FORCE,
    NEAREST,
    Diagnostics,
    SwarmState,
    kernel_config,
)

R, H, RMIN = 6.0, 4.0, 2.0


def _swarm(seed, N, n, layout):
    """A swarm of one of the layouts that stress the grid (all with pairs inside and beyond R)."""
    rng = np.random.default_rng(seed)
    side = 1.6 * R * N ** (1.0 / n)
    if layout == "spread":
        return rng.uniform(-side / 2, side / 2, (N, n))
    if layout == "clustered":  # a few tight clusters far apart: crowded cells, empty cells, isolated agents
        centres = rng.uniform(-5 * side, 5 * side, (3, n))
        return centres[rng.integers(0, 3, N)] + rng.normal(0.0, R, (N, n))
    if layout == "lattice":  # exact spacing R on the axes: pairs exactly R apart, agents on cell faces
        m = int(np.ceil(N ** (1.0 / n)))
        idx = np.stack(np.unravel_index(rng.choice(m**n, N, replace=False), (m,) * n), axis=1)
        return idx * R + rng.integers(-3, 3) * R
    if layout == "coincident":  # repeated positions (d = 0) and one cell holding many agents
        base = rng.uniform(-R, R, (max(N // 4, 1), n))
        return base[rng.integers(0, base.shape[0], N)]
    if layout == "outliers":  # a few agents far out: the box of cells is capped, the hashed grid is not
        q = rng.uniform(-side / 2, side / 2, (N, n))
        q[: max(N // 20, 1)] *= 1e4
        return q
    if layout == "huge":  # far from the origin, the swarm small against its coordinates
        return 1e12 + rng.uniform(-side / 2, side / 2, (N, n))
    raise AssertionError(layout)


layouts = st.sampled_from(["spread", "clustered", "lattice", "coincident", "outliers", "huge"])
swarms = dict(
    seed=st.integers(0, 2**32 - 1), N=st.integers(2, 300), n=st.sampled_from([2, 3]), layout=layouts
)


def _dist(q):
    d = np.sqrt(((q[:, None, :] - q[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return d


def _avoidance(fn, q, *grid, far=True):
    """``fn``'s pair sum, gradients, nearest and close counts at ``q`` (``far=None``: ``fn`` takes
    no ``far``, its last arguments are ``grid``)."""
    N, n = q.shape
    grad, nearest, close = np.full((N, n), np.nan), np.full(N, np.nan), np.full(N, -1, dtype=np.int64)
    pair_sum = fn(q, R, H, RMIN, grad, nearest, close, *grid, *(() if far is None else (far,)))
    return pair_sum, grad, nearest, close


@settings(max_examples=60, deadline=None)
@given(**swarms, moved=st.floats(0.0, 0.999), threads=st.sampled_from([1, 2, 3]))
def test_the_pair_list_gives_all_pairs_bits_until_it_is_outgrown(seed, N, n, layout, moved, threads):
    """Built at one state, the Verlet list gives the all-pairs bits (without ``far``) at any state
    whose agents are each at most ``SKIN c / 2`` from it, and :func:`outgrown` says when one is
    farther. Its rows are ascending and split at i."""
    q0 = _swarm(seed, N, n, layout)
    pairs = pair_list(q0, R)
    if not use_cells(N, n):  # the all-pairs path keeps no list
        assert pairs[0].shape == (0,)
        return
    offsets, members, split = pairs[0], pairs[1], pairs[2]
    d0 = _dist(q0)
    for i in range(N):
        row = members[offsets[i] : offsets[i + 1]]
        np.testing.assert_array_equal(row, np.flatnonzero(d0[i] < R * (1 + SKIN) * (1 + 1e-6)))
        assert (row[: split[i] - offsets[i]] < i).all() and (row[split[i] - offsets[i] :] > i).all()
    rng = np.random.default_rng(seed)
    step = rng.normal(size=(N, n))
    step *= moved * 0.5 * SKIN * R / np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-300)
    q = q0 + step if layout != "huge" else q0  # at 1e12 the step rounds away
    assert not outgrown(q, pairs, R)
    ref = _avoidance(avoidance_sum_pairs, q, far=False)
    got = _avoidance(avoidance_sum_listed, q, pairs, threads, far=None)
    assert got[0] == ref[0]
    for a, b in zip(got[1:], ref[1:], strict=True):
        np.testing.assert_array_equal(a, b)
    beyond = q0.copy()
    beyond[N // 2, 0] += 0.5 * SKIN * R * 1.001
    assert outgrown(beyond, pairs, R)


@settings(max_examples=60, deadline=None)
@given(**swarms, far=st.booleans())
def test_avoidance_cells_equal_all_pairs_bitwise(seed, N, n, layout, far):
    """Pair sum, forces, nearest and close counts: identical bits on both paths; nearest exact at any
    distance with ``far``, and without it exact below R and inf from R on."""
    q = _swarm(seed, N, n, layout)
    ref = _avoidance(avoidance_sum_pairs, q, far=far)
    for hashed in (False,) if far else (False, True):  # the ring search of far takes the box
        got = _avoidance(avoidance_sum_cells, q, build_grid(q, R, hashed), far=far)
        assert got[0] == ref[0]
        for a, b in zip(got[1:], ref[1:], strict=True):
            np.testing.assert_array_equal(a, b)
    d = _dist(q).min(axis=1)
    np.testing.assert_array_equal(ref[2], d if far else np.where(d < R, d, np.inf))
    np.testing.assert_array_equal(ref[3], (_dist(q) <= RMIN).sum(axis=1))
    dispatched = _avoidance(avoidance_sum, q, far=far)
    assert dispatched[0] == ref[0]
    np.testing.assert_array_equal(dispatched[1], ref[1])
    np.testing.assert_array_equal(dispatched[2], ref[2])


@settings(max_examples=60, deadline=None)
@given(**swarms, K=st.integers(0, 12))
def test_sensed_slots_equal_all_pairs(seed, N, n, layout, K):
    """Same slots in the same order (distance, then index) and the same in-range counts."""
    q = _swarm(seed, N, n, layout)
    v = np.random.default_rng(seed).normal(size=q.shape)
    K = min(K, N - 1)
    out = []
    for grid in (empty_grid(), build_grid(q, R), build_grid(q, R, True)):
        rel_pos, rel_vel, mask = (
            np.full((N, K, n), np.nan),
            np.full((N, K, n), np.nan),
            np.full((N, K), np.nan),
        )
        in_range = sense_neighbors_on(q, v, R, rel_pos, rel_vel, mask, grid)
        out.append((in_range, rel_pos, rel_vel, mask))
    for other in out[1:]:
        for a, b in zip(out[0], other, strict=True):
            np.testing.assert_array_equal(a, b)
    d = _dist(q)
    in_range, rel_pos, _, mask = out[0]
    np.testing.assert_array_equal(in_range, (d <= R).sum(axis=1))
    for i in range(N):
        order = np.lexsort((np.arange(N), d[i]))[: min(K, int(in_range[i]))]
        np.testing.assert_array_equal(mask[i], np.arange(K) < order.size)
        np.testing.assert_array_equal(rel_pos[i, : order.size], q[order] - q[i])
    dispatched = np.zeros((N, K, n)), np.zeros((N, K, n)), np.zeros((N, K))
    np.testing.assert_array_equal(sense_neighbors(q, v, R, *dispatched), in_range)
    np.testing.assert_array_equal(dispatched[2], mask)


@settings(max_examples=40, deadline=None)
@given(
    **swarms,
    K=st.integers(0, 12),
    swarms_seen=st.lists(st.integers(0, 2), min_size=1, max_size=3),
    threads=st.integers(1, 3),
)
def test_observed_vectors_equal_the_sensed_slots_flattened(seed, N, n, layout, K, swarms_seen, threads):
    """The observation writer gives, for each swarm it is pointed at and on any number of threads
    per swarm, bit for bit the float32 vector of the sensed slots flattened in the layout (and
    their counts); a layout with more fields after the base ones keeps its other entries."""
    K = min(K, N - 1)
    q = np.stack([_swarm(seed + b, N, n, layout) for b in range(3)])
    rng = np.random.default_rng(seed)
    v, goals = rng.normal(size=q.shape), q + rng.normal(0.0, 10.0, q.shape)
    layout_ = ObservationLayout((*base_layout(n, K).fields, ("extra", (2,))))
    rows = np.array(swarms_seen, dtype=np.int64)
    out = np.full((rows.size, N, layout_.size), 7.0, dtype=np.float32)
    in_range = np.full((3, N), -1, dtype=np.int64)
    observe_swarms(goals, q, v, R, K, rows, layout_.starts(BASE_FIELDS), out, in_range, threads)
    for k, b in enumerate(rows):
        slots = np.zeros((N, K, n)), np.zeros((N, K, n)), np.zeros((N, K))
        np.testing.assert_array_equal(in_range[b], sense_neighbors(q[b], v[b], R, *slots))
        parts = dict(zip(BASE_FIELDS[2:], slots, strict=True), goal=goals[b] - q[b], velocity=v[b])
        np.testing.assert_array_equal(out[k, :, :-2], base_layout(n, K).flatten(parts))
        np.testing.assert_array_equal(out[k, :, -2:], 7.0)
    unseen = np.setdiff1d(np.arange(3), rows)
    np.testing.assert_array_equal(in_range[unseen], -1)


@settings(max_examples=40, deadline=None)
@given(**swarms)
def test_within_lists_the_neighbours_ascending(seed, N, n, layout):
    """The CBF-QP's neighbour lists: every j with d < R (so pairs exactly R apart are out), ascending."""
    q = _swarm(seed, N, n, layout)
    d = _dist(q)
    out = np.empty(N, dtype=np.int64)
    for grid in (build_grid(q, R), build_grid(q, R, True)):
        for i in range(N):
            m = within(q, i, R, grid, out)
            np.testing.assert_array_equal(out[:m], np.flatnonzero(d[i] < R))


@pytest.mark.parametrize(
    ("N", "speed"), [(12, 2.0), (200, 2.0), (200, 60.0)]
)  # all pairs; the cell list with a pair list; too fast for one: the lonely agents skipped
def test_a_calls_nearest_is_every_steps_below_R_and_the_end_states_beyond(N, speed):
    """The kernel's per-agent ``NEAREST`` over a call of 10 steps: the least distance below
    ``max(R, r)`` over the states the call moves through, and at least the end state's at any range."""
    rng = np.random.default_rng(N)
    params = lagav_env.parallel_env("random", N=N).scenario.params
    side = 1.6 * params.R * np.sqrt(N)
    q0 = rng.uniform(-side / 2, side / 2, (N, 2))
    state = SwarmState(q0.copy(), rng.normal(0.0, speed, (N, 2)), q0.copy(), 0.0)
    assert pair_list_pays(state.v, 0.01, max(params.R, params.r)) == (speed < 10)
    cfg, dt, force = kernel_config(params, mode=MODE_FORCE), 0.01, rng.normal(0.0, 5.0, (N, 2))
    expected = np.full(N, np.inf)
    walk = state.copy()
    for step in range(10):
        run_steps(params, walk, dt, 1, Diagnostics(N), cfg, u_ext=force)
        d = _dist(walk.q).min(axis=1)
        expected = np.minimum(expected, d if step == 9 else np.where(d < max(params.R, params.r), d, np.inf))
    diagnostics = Diagnostics(N)
    run_steps(params, state, dt, 10, diagnostics, cfg, u_ext=force)
    np.testing.assert_array_equal(state.q, walk.q)
    np.testing.assert_array_equal(diagnostics.window[:, NEAREST], expected)
    assert diagnostics.min_pair_distance == expected.min()
    assert np.isfinite(expected).all() and (expected >= params.R).any()  # both kinds of agent occur


@pytest.mark.parametrize(
    ("push", "speed"), [(5.0, 15.0), (3000.0, 15.0), (5.0, 100.0)]
)  # the list rebuilt; the swarm outruns it mid-call; too fast for a list, the lonely agents skipped
def test_a_call_that_outgrows_its_pair_list_steps_as_one_step_calls(push, speed):
    """Agents crowded inside R under the additive filter, slow enough at the start for a pair list,
    then several skins in a call of 40 steps (or, pushed hard, too fast for the list within a few
    steps): one call steps exactly as 40 calls of one step, each of which searches its pairs afresh."""
    N = 200
    rng = np.random.default_rng(5)
    params = lagav_env.parallel_env("random", N=N).scenario.params
    q0 = rng.uniform(-2 * params.R, 2 * params.R, (N, 2)) * np.sqrt(N) / 4
    v0 = rng.normal(0.0, 5.0, (N, 2))
    v0 *= np.minimum(1.0, speed / np.linalg.norm(v0, axis=1, keepdims=True))
    if speed > 15:  # half of them at rest, the others crossing them at the speed
        v0 *= speed / np.linalg.norm(v0, axis=1, keepdims=True)
        v0[: N // 2] = 0.0
    state = SwarmState(q0.copy(), v0, q0.copy(), 0.0)
    # additive: u = u_ext + u^a - kappa q', so a pair the list missed would change the motion
    cfg, dt, force = kernel_config(params, mode=MODE_ADDITIVE), 0.01, rng.normal(0.0, push, (N, 2))
    assert pair_list_pays(state.v, dt, max(params.R, params.r)) == (speed <= 15)
    walk = state.copy()
    for _ in range(40):
        run_steps(params, walk, dt, 1, Diagnostics(N), cfg, u_ext=force)
    diagnostics = Diagnostics(N)
    run_steps(params, state, dt, 40, diagnostics, cfg, u_ext=force)
    np.testing.assert_array_equal(state.q, walk.q)
    np.testing.assert_array_equal(state.v, walk.v)
    assert np.linalg.norm(state.q - q0, axis=1).max() > 2 * SKIN * params.R  # outgrown, several times
    assert diagnostics.window[:, MAX_CLOSE].max() > 0 and (_dist(q0) < params.R).any()


def test_nearest_beyond_R_through_rings_and_edges():
    """Agents with nobody within R: the ring search finds the exact nearest, far or across the grid."""
    rng = np.random.default_rng(3)
    q = np.concatenate(
        [rng.uniform(0, 3 * R, (60, 2)), [[40 * R, 0.0], [40 * R, 7.5 * R], [-9 * R, 100 * R]]]
    )
    _, _, nearest, _ = _avoidance(avoidance_sum_cells, q, build_grid(q, R))
    np.testing.assert_array_equal(nearest, _dist(q).min(axis=1))
    assert nearest[-3] == nearest[-2] == 7.5 * R
    assert nearest[-1] > 90 * R


def test_pairs_exactly_R_apart():
    """At d = R exactly the pair is sensed (d <= R) but exerts no avoidance force (V^a = 0 from R on)."""
    q = np.array([[i * R, 0.0] for i in range(50)])
    pair_sum, grad, nearest, _ = _avoidance(avoidance_sum_cells, q, build_grid(q, R))
    assert pair_sum == 0.0
    np.testing.assert_array_equal(grad, 0.0)
    np.testing.assert_array_equal(nearest, R)
    mask = np.zeros((50, 2))
    in_range = sense_neighbors_on(q, q, R, np.zeros((50, 2, 2)), np.zeros((50, 2, 2)), mask, build_grid(q, R))
    np.testing.assert_array_equal(in_range, [1] + [2] * 48 + [1])


def test_grid_refuses_what_it_cannot_hold():
    """Non-finite coordinates, radii outside (0, inf) and n > 3 give the empty grid: all pairs."""
    q = np.random.default_rng(0).uniform(size=(50, 2))
    assert build_grid(q, R)[1] > 0.0
    for bad_q, bad_R in [(np.where(np.arange(50)[:, None] == 7, np.nan, q), R), (q, 0.0), (q, np.inf)]:
        assert build_grid(bad_q, bad_R)[1] == 0.0
    assert build_grid(np.zeros((50, 4)), R)[1] == 0.0
    spread = np.array([[0.0, 0.0], [1e300, 1e300]] * 25)
    for hashed in (False, True):  # beyond 2^40 cells an axis the hashed grid falls back to the box
        grid = build_grid(spread, R, hashed)
        assert grid[2].prod() <= 4 * 50 + 8 and grid[7] == 0  # wide cells, not a huge grid
        np.testing.assert_array_equal(_avoidance(avoidance_sum_cells, spread, grid)[2], 0.0)


def test_a_dispersed_swarm_keeps_cells_of_R_in_the_hashed_grid():
    """One agent 1e6 m out caps the box's cells at about 1e6 / sqrt(4 N) m; the hashed grid keeps
    cells of side R in 2N or more slots (and the box only where it fits)."""
    q = np.random.default_rng(1).uniform(0, 20 * R, (100, 2))
    q[0] = 1e6
    box, hashed = build_grid(q, R), build_grid(q, R, True)
    assert box[0] > 1000 * R and box[7] == 0
    assert hashed[0] == pytest.approx(R, rel=1e-5)
    assert hashed[7] + 1 >= 200 and hashed[4].size == hashed[7] + 2
    assert build_grid(q[1:], R, True)[7] == 0  # without the outlier the box holds cells of R


@pytest.mark.parametrize("m", [0, 1, 2, 31, 32, 33, 34, 100, 257])  # insertion sort, heapsort
def test_sort_ascending_sorts_the_prefix_in_place(m):
    rng = np.random.default_rng(m)
    a = rng.permutation(400).astype(np.int64)
    head, tail = np.sort(a[:m]), a[m:].copy()
    sort_ascending(a, m)
    np.testing.assert_array_equal(a[:m], head)
    assert (np.diff(a[:m]) > 0).all()
    np.testing.assert_array_equal(a[m:], tail)
    repeated = np.repeat(np.arange(m // 2 + 1), 2)[:m][::-1].copy()
    sort_ascending(repeated, m)
    np.testing.assert_array_equal(repeated, np.sort(repeated))


def test_a_swarm_whose_state_stops_being_finite_steps_without_the_cell_list():
    """An agent at infinite speed leaves the steps after the first without a grid (its coordinate is
    infinite): they fall back to all pairs instead of reading a grid that is not there."""
    N = 200
    rng = np.random.default_rng(2)
    params = lagav_env.parallel_env("random", N=N).scenario.params
    q0 = rng.uniform(-40 * params.R, 40 * params.R, (N, 2))
    state = SwarmState(q0.copy(), rng.normal(0.0, 100.0, (N, 2)), q0.copy(), 0.0)
    state.v[3] = np.inf
    cfg = kernel_config(params, mode=MODE_FORCE)
    with np.errstate(all="ignore"):
        run_steps(params, state, 0.01, 10, Diagnostics(N), cfg, u_ext=np.zeros((N, 2)))
    assert not np.isfinite(state.q[3]).any() and np.isfinite(np.delete(state.q, 3, axis=0)).all()
