"""The closed-loop control law (3) and the Lyapunov function (18) for a whole swarm.

``u_i = u^o_i + u^a_i - kappa_i q_i'`` (eq. 3) with ``u^o_i = -mubar_i dV^o_i/dq_i`` (eq. 4) and
``u^a_i = -mubar_i sum_j dV^a_ij/dq_i`` (eq. 9).

``V = 1/2 sum_i sum_{j != i} V^a_ij + sum_i (V^o_i + q_i'^T M_i q_i' / (2 mubar_i))`` (eq. 18);
``V^a`` is symmetric, so the double sum is the sum over unordered pairs.

The actuator limit ``||u_i|| <= mu_i`` is a property of the plant, applied by the simulator.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from lagav_env._jit import njit_leaf
from lagav_env.control.avoidance import avoidance_scale, avoidance_value
from lagav_env.control.objective import objective_scale, objective_value
from lagav_env.neighbors import (
    distance,
    distance_sq,
    gather,
    grid_for,
    ring_nearest,
    sort_ascending,
    use_cells,
)
from lagav_env.vehicles import kinetic_energy


@njit(cache=True)
def avoidance_sum(q, R, h, r, grad_sum, nearest, close, far=True, threads=1):
    """``grad_sum[i] = sum_j dV^a_ij/dq_i`` (eq. 9 without ``-mubar``) over all pairs within R.

    Also fills ``nearest[i]``, the distance from agent i to its nearest other agent, and
    ``close[i]``, how many others are within ``r`` of it (inside its avoidance region). With
    ``far``, ``nearest`` is exact at any distance (``inf`` alone); without, it is exact below
    ``max(R, r)`` and ``inf`` from there on, where no pair term acts: the kernel's inner steps take
    it so (a far nearest costs a widening search on the cell list), and the state each call ends in
    with ``far``. Returns the sum of ``V^a`` over pairs (each pair once), added row by row:
    ``sum_i (sum_{j > i} V^a_ij)``, both sums in ascending order. Takes the cell list or the
    all-pairs loop by swarm size (:mod:`lagav_env.neighbors`), on the cell list spread over
    ``threads`` threads when ``threads > 1``; every path gives the same bits.
    """
    far_flag, n_threads = np.bool_(far), np.int64(threads)  # one type for the callees (lagav_env._jit)
    if not use_cells(q.shape[0], q.shape[1]):
        return avoidance_sum_pairs(q, R, h, r, grad_sum, nearest, close, far_flag)
    grid = grid_for(q, max(R, r), not far_flag)  # the ring search of far takes the box
    if grid[1] > 0.0:
        if n_threads > 1:
            return avoidance_sum_threaded(q, R, h, r, grad_sum, nearest, close, grid, far_flag, n_threads)
        return avoidance_sum_cells(q, R, h, r, grad_sum, nearest, close, grid, far_flag)
    return avoidance_sum_pairs(q, R, h, r, grad_sum, nearest, close, far_flag)


@njit_leaf
def avoidance_sum_pairs(q, R, h, r, grad_sum, nearest, close, far=True):
    """:func:`avoidance_sum` by the all-pairs loop: pairs ``i < j`` in lexicographic order.

    A pair takes its square root only when its squared distance can be within ``max(R, r)``
    (with a relative slack of ``1e-9`` for rounding); ``nearest`` keeps the smallest squared
    distances and takes their roots at the end: ``sqrt`` is correctly rounded and monotone, so
    ``sqrt(min d^2) = min sqrt(d^2)``, the same bits as the root of every pair."""
    N = q.shape[0]
    grad_sum[:] = 0.0
    nearest[:] = math.inf
    close[:] = 0
    reach = max(R, r)
    near_sq = (reach * (1.0 + 1e-9)) ** 2
    pair_sum = 0.0
    for i in range(N):
        row = 0.0
        for j in range(i + 1, N):
            d_sq = distance_sq(q, i, j)
            nearest[i] = min(nearest[i], d_sq)
            nearest[j] = min(nearest[j], d_sq)
            if d_sq <= near_sq:
                d = math.sqrt(d_sq)
                if d <= r:
                    close[i] += 1
                    close[j] += 1
                if d < R:
                    row += _add_pair(q, i, j, d, R, h, grad_sum)
        pair_sum += row
    for i in range(N):
        nearest[i] = math.sqrt(nearest[i])
        if not far and nearest[i] >= reach:
            nearest[i] = math.inf
    return pair_sum


@njit(cache=True)
def avoidance_sum_cells(q, R, h, r, grad_sum, nearest, close, grid, far=True, lonely=None):
    """:func:`avoidance_sum` over the cell list ``grid`` (:func:`lagav_env.neighbors.build_grid` of
    radius ``>= max(R, r)``): the pairs within R are summed in the all-pairs loop's order, so the
    results are bitwise those of :func:`avoidance_sum_pairs`. Agents marked in ``lonely`` (N,), which
    the caller knows to have nobody within ``max(R, r)``, are not searched (without ``far`` only)."""
    N = q.shape[0]
    grad_sum[:] = 0.0
    cand = np.empty(N, dtype=np.int64)
    later = np.empty(N, dtype=np.int64)
    pair_sum = 0.0
    for i in range(N):
        if lonely is not None and lonely[i]:
            nearest[i] = math.inf
            close[i] = 0
            continue
        m, nearest_i, close_i = _scan_block(q, i, R, r, grid, far, cand, later, True)
        nearest[i] = nearest_i
        close[i] = close_i
        row = 0.0
        for a in range(m):
            j = later[a]
            row += _add_pair(q, i, j, distance(q, i, j), R, h, grad_sum)
        pair_sum += row
    return pair_sum


@njit(cache=True, parallel=True)
def avoidance_sum_threaded(q, R, h, r, grad_sum, nearest, close, grid, far, threads, lonely=None):
    """:func:`avoidance_sum_cells` with the agents split into ``threads`` runs of consecutive
    indices, one per thread. Each agent sums its own gradient over all its neighbours in ascending
    order (the order in which :func:`avoidance_sum_pairs` adds to it: ``q_j - q_i = -(q_i - q_j)``
    exactly) and its row of the pair sum; the rows are added in order afterwards. Same bits, and
    each pair's eq. (11) factor is computed twice, once by each agent. ``lonely``: as in
    :func:`avoidance_sum_cells`."""
    N, n = q.shape
    rows = np.empty(N)
    for c in prange(threads):
        cand = np.empty(N, dtype=np.int64)
        found = np.empty(N, dtype=np.int64)
        for i in range(c * N // threads, (c + 1) * N // threads):
            for k in range(n):
                grad_sum[i, k] = 0.0
            rows[i] = 0.0
            if lonely is not None and lonely[i]:
                nearest[i] = math.inf
                close[i] = 0
                continue
            m, nearest_i, close_i = _scan_block(q, i, R, r, grid, far, cand, found, False)
            nearest[i] = nearest_i
            close[i] = close_i
            row = 0.0
            for a in range(m):
                j = found[a]
                d = distance(q, i, j)
                scale = avoidance_scale(d, R, h)  # eq. (11)
                for k in range(n):
                    grad_sum[i, k] += scale * (q[i, k] - q[j, k])
                if j > i:
                    row += avoidance_value(d, R, h)
            rows[i] = row
    pair_sum = 0.0
    for i in range(N):
        pair_sum += rows[i]
    return pair_sum


@njit(cache=True)
def avoidance_sum_sparse(q, R, h, r, grad_sum, nearest, close, lonely, threads=1):
    """:func:`avoidance_sum` without ``far`` on the cell list, the agents marked in ``lonely`` (known
    to have nobody within ``max(R, r)``) not searched: the same bits (all pairs, where the grid
    cannot be built)."""
    grid = grid_for(q, max(R, r))
    if grid[1] <= 0.0:
        return avoidance_sum_pairs(q, R, h, r, grad_sum, nearest, close, False)
    if threads > 1:
        return avoidance_sum_threaded(q, R, h, r, grad_sum, nearest, close, grid, False, threads, lonely)
    return avoidance_sum_cells(q, R, h, r, grad_sum, nearest, close, grid, False, lonely)


@njit(cache=True)
def avoidance_sum_listed(q, R, h, r, grad_sum, nearest, close, pairs, threads=1):
    """:func:`avoidance_sum` without ``far`` over the pair list ``pairs``
    (:func:`lagav_env.neighbors.pair_list` of radius ``max(R, r)``, not outgrown): the same bits,
    without a grid or a sort per call. ``threads > 1`` spreads the agents as
    :func:`avoidance_sum_threaded` does."""
    if threads > 1:
        return _listed_threaded(q, R, h, r, grad_sum, nearest, close, pairs, threads)
    offsets, members, split = pairs[0], pairs[1], pairs[2]
    reach = max(R, r)
    grad_sum[:] = 0.0
    pair_sum = 0.0
    for i in range(q.shape[0]):
        best = math.inf
        n_close = 0
        for a in range(offsets[i], offsets[i + 1]):
            d = distance(q, i, members[a])
            best = min(best, d)
            if d <= r:
                n_close += 1
        nearest[i] = best if best < reach else math.inf
        close[i] = n_close
        row = 0.0
        for a in range(split[i], offsets[i + 1]):
            j = members[a]
            d = distance(q, i, j)
            if d < R:
                row += _add_pair(q, i, j, d, R, h, grad_sum)
        pair_sum += row
    return pair_sum


@njit(cache=True, parallel=True)
def _listed_threaded(q, R, h, r, grad_sum, nearest, close, pairs, threads):
    """:func:`avoidance_sum_listed` in ``threads`` runs of agents, agent-centric as
    :func:`avoidance_sum_threaded`: the same bits."""
    offsets, members = pairs[0], pairs[1]
    N, n = q.shape
    reach = max(R, r)
    rows = np.empty(N)
    for c in prange(threads):
        for i in range(c * N // threads, (c + 1) * N // threads):
            best = math.inf
            n_close = 0
            for k in range(n):
                grad_sum[i, k] = 0.0
            row = 0.0
            for a in range(offsets[i], offsets[i + 1]):
                j = members[a]
                d = distance(q, i, j)
                best = min(best, d)
                if d <= r:
                    n_close += 1
                if d < R:
                    scale = avoidance_scale(d, R, h)  # eq. (11)
                    for k in range(n):
                        grad_sum[i, k] += scale * (q[i, k] - q[j, k])
                    if j > i:
                        row += avoidance_value(d, R, h)
            nearest[i] = best if best < reach else math.inf
            close[i] = n_close
            rows[i] = row
    pair_sum = 0.0
    for i in range(N):
        pair_sum += rows[i]
    return pair_sum


@njit_leaf
def _scan_block(q, i, R, r, grid, far, cand, found, later_only):
    """Agent i's pass over its ``3^n`` block of cells: writes into ``found`` the agents within R
    (only those after i if ``later_only``), ascending; returns ``(how many, nearest, close)`` as
    :func:`avoidance_sum` defines them (``cand``: scratch (N,))."""
    best = math.inf
    close = 0
    m = 0
    for a in range(gather(grid, i, 1, False, cand)):
        j = cand[a]
        d = distance(q, i, j)
        best = min(best, d)
        if d <= r:
            close += 1
        if d < R and (j > i or not later_only):
            found[m] = j
            m += 1
    if far:
        nearest = best if best <= grid[1] else ring_nearest(q, i, grid, best, cand)
    else:
        nearest = best if best < max(R, r) else math.inf
    sort_ascending(found, m)
    return m, nearest, close


@njit_leaf
def _add_pair(q, i, j, d, R, h, grad_sum):
    """Add the pair's eq. (11) gradient to ``grad_sum[i]`` and its negative to ``grad_sum[j]``;
    returns its ``V^a`` (eq. 10)."""
    scale = avoidance_scale(d, R, h)  # eq. (11)
    for k in range(q.shape[1]):
        g = scale * (q[i, k] - q[j, k])
        grad_sum[i, k] += g
        grad_sum[j, k] -= g
    return avoidance_value(d, R, h)


@njit(cache=True)
def control_law(q, v, qo, ag, cfg, uo, ua, u, nearest, close, far=True, threads=1):
    """Eqs. (3), (4), (9) at one state; fills ``uo``, ``ua``, ``u`` (N, n), ``nearest``, ``close`` (N,)
    (``nearest`` beyond ``max(R, r)`` only with ``far``; the pair terms on ``threads`` threads: see
    :func:`avoidance_sum`).

    ``ag`` is a :class:`lagav_env.params.KernelAgents` and ``cfg`` a
    :class:`lagav_env.state.KernelConfig` (radii ``R, h, r``). Returns ``V`` of eq. (18).
    """
    pair_sum = avoidance_sum(q, cfg.R, cfg.h, cfg.r, ua, nearest, close, np.bool_(far), np.int64(threads))
    return law_from_pairs(q, v, qo, ag, uo, ua, u, pair_sum)


@njit(cache=True)
def law_from_pairs(q, v, qo, ag, uo, ua, u, pair_sum):
    """:func:`control_law` given the pair terms: ``ua`` holds ``sum_j dV^a_ij/dq_i`` and
    ``pair_sum`` the sum of ``V^a`` over pairs (:func:`avoidance_sum`); ``ua`` becomes eq. (9)."""
    N, n = q.shape
    V = pair_sum
    for i in range(N):
        d = 0.0
        for k in range(n):
            d += (q[i, k] - qo[i, k]) ** 2
        d = math.sqrt(d)
        scale = objective_scale(d, ag.alpha[i], ag.beta[i])  # eq. (8)
        V += objective_value(d, ag.alpha[i], ag.beta[i])
        V += kinetic_energy(ag.kind[i], ag.vp, q, v, i) / ag.mubar[i]
        for k in range(n):
            uo[i, k] = -ag.mubar[i] * scale * (q[i, k] - qo[i, k])
            ua[i, k] = -ag.mubar[i] * ua[i, k]
            u[i, k] = uo[i, k] + ua[i, k] - ag.kappa[i] * v[i, k]
    return V


@njit(cache=True)
def local_law(goal, vel, qo_offset, nbr_pos, nbr_mask, ag, cfg, uo, ua, u):
    """Eqs. (3), (4), (9) from what each agent senses: fills ``uo``, ``ua``, ``u`` (N, n).

    Per agent i: ``goal[i] = q*_i - q_i``, ``vel[i] = q_i'``, ``qo_offset[i] = q^o_i - q*_i``,
    ``nbr_pos[i, s] = q_j - q_i`` for the sensed neighbours (``nbr_mask[i, s] = 1``). The same sums
    as :func:`control_law`, which sees absolute positions; they agree whenever every agent within
    ``R`` fills a slot.
    """
    N, n = goal.shape
    for i in range(N):
        d = 0.0
        for k in range(n):
            d += (goal[i, k] + qo_offset[i, k]) ** 2  # q - q^o = -(goal + qo_offset)
        d = math.sqrt(d)
        scale = objective_scale(d, ag.alpha[i], ag.beta[i])  # eq. (8)
        for k in range(n):
            uo[i, k] = ag.mubar[i] * scale * (goal[i, k] + qo_offset[i, k])
            ua[i, k] = 0.0
        for s in range(nbr_mask.shape[1]):
            if nbr_mask[i, s] == 0.0:
                continue
            dj = 0.0
            for k in range(n):
                dj += nbr_pos[i, s, k] ** 2
            dj = math.sqrt(dj)
            if dj < cfg.R:
                scale = avoidance_scale(dj, cfg.R, cfg.h)  # eq. (11)
                for k in range(n):
                    ua[i, k] += ag.mubar[i] * scale * nbr_pos[i, s, k]  # -mubar dV^a/dq_i
        for k in range(n):
            u[i, k] = uo[i, k] + ua[i, k] - ag.kappa[i] * vel[i, k]
