"""Limited sensing: the neighbours within the sensing radius, and the named observation layout.

Agent i senses the agents in its detection region ``||q_i - q_j|| <= R`` (Section II-B): their
positions and velocities relative to its own, nearest first, in ``K`` slots with a presence mask.
``K = min(nbar_valid, N - 1)`` (:attr:`lagav_env.params.SwarmParams.neighbor_slots`): while every
pair stays more than ``r`` apart, the valid packing bound says no more than that many agents fit
within ``R``, so guaranteed modes lose nothing. Policies that let agents crowd closer than ``r``
can bring more than ``K`` into range; then the nearest ``K`` are kept.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit, prange

from lagav_env._jit import PARALLEL_MIN_SWARMS, njit_inline, njit_leaf
from lagav_env.neighbors import distance_sq, empty_grid, gather, grid_for, use_cells


@njit(cache=True)
def sense_neighbors(q, v, R, rel_pos, rel_vel, mask):
    """Fill ``rel_pos``, ``rel_vel`` (N, K, n) and ``mask`` (N, K) with each agent's nearest ``K``
    neighbours within ``R`` (``q_j - q_i``, ``v_j - v_i``), nearest first, equal distances in index
    order; empty slots are zero. Takes the cell list or all pairs by swarm size
    (:mod:`lagav_env.neighbors`), with the same result.

    Returns the number of agents within ``R`` of each agent, (N,), which may exceed ``K``.
    """
    return sense_neighbors_on(q, v, R, rel_pos, rel_vel, mask, grid_for(q, R))


@njit(cache=True, parallel=True)
def sense_swarms(q, v, R, rel_pos, rel_vel, mask, in_range):
    """:func:`sense_neighbors` of B swarms at once: ``q``, ``v`` (B, N, n), ``rel_pos``, ``rel_vel``
    (B, N, K, n), ``mask`` (B, N, K) and the counts ``in_range`` (B, N) filled in place; threads
    from :data:`~lagav_env._jit.PARALLEL_MIN_SWARMS` swarms on."""
    if q.shape[0] < PARALLEL_MIN_SWARMS:
        for b in range(q.shape[0]):
            in_range[b] = sense_neighbors(q[b], v[b], R, rel_pos[b], rel_vel[b], mask[b])
        return
    for b in prange(q.shape[0]):
        in_range[b] = sense_neighbors(q[b], v[b], R, rel_pos[b], rel_vel[b], mask[b])


def perturb_readings(rng, rel_pos, rel_vel, mask, R, noise, dropout) -> None:
    """A sensor's imperfections, in place, drawn from ``rng`` in this order: each filled slot is
    dropped with probability ``dropout`` (mask 0), then Gaussian noise of standard deviation
    ``noise`` is added to the positions (clipped to ``[-R, R]``: a sensor reports within its
    range) and to the velocities; empty and dropped slots are zeroed (the sensing left the empty
    ones zero)."""
    if dropout > 0:
        mask *= rng.random(mask.shape) >= dropout
    if noise > 0:
        rel_pos += rng.normal(0.0, noise, rel_pos.shape)
        np.clip(rel_pos, -R, R, out=rel_pos)
        rel_vel += rng.normal(0.0, noise, rel_vel.shape)
    if dropout > 0 or noise > 0:
        rel_pos *= mask[..., None]
        rel_vel *= mask[..., None]


@njit(cache=True)
def sense_neighbors_on(q, v, R, rel_pos, rel_vel, mask, grid):
    """:func:`sense_neighbors` over the cell list ``grid`` (:func:`lagav_env.neighbors.build_grid`
    of radius ``>= R``), or over all pairs when ``grid`` is :func:`lagav_env.neighbors.empty_grid`."""
    N = q.shape[0]
    K = mask.shape[1]
    in_range = np.empty(N, dtype=np.int64)
    cand, top_d, top_j = np.empty(N, dtype=np.int64), np.empty(K), np.empty(K, dtype=np.int64)
    _sense_agents(q, v, R, grid, rel_pos, rel_vel, mask, in_range, cand, top_d, top_j)
    return in_range


@njit_leaf
def _sense_agents(q, v, R, grid, rel_pos, rel_vel, mask, in_range, cand, top_d, top_j):
    """The loop of :func:`sense_neighbors_on` over the agents, with its scratch ``cand`` (N,),
    ``top_d``, ``top_j`` (K,)."""
    N, n = q.shape
    rel_pos[:] = 0.0
    rel_vel[:] = 0.0
    mask[:] = 0.0
    for i in range(N):
        filled, in_range[i] = _nearest_within(q, i, R, grid, cand, top_d, top_j)
        for slot in range(filled):
            j = top_j[slot]
            mask[i, slot] = 1.0
            for k in range(n):
                rel_pos[i, slot, k] = q[j, k] - q[i, k]
                rel_vel[i, slot, k] = v[j, k] - v[i, k]


@njit_inline
def _nearest_within(q, i, R, grid, cand, top_d, top_j):
    """Agent i's nearest ``K`` (``top_d``'s length) other agents within ``R`` into ``top_d``,
    ``top_j``, nearest first, equal distances in index order, over the cell list ``grid`` or all
    pairs (:func:`sense_neighbors_on`); ``cand``: scratch (N,). Returns ``(filled, count)``: the
    slots filled and the number of agents within ``R``. A root is taken only where the squared
    distance can be within ``R`` (``sqrt`` is monotone and correctly rounded: the same ``d <= R``)."""
    if grid[1] >= R:
        m = gather(grid, i, 1, False, cand)
    else:
        m = 0
        for j in range(q.shape[0]):
            if j != i:
                cand[m] = j
                m += 1
    reach_sq = (R * (1.0 + 1e-9)) ** 2
    filled = 0
    count = 0
    for a in range(m):
        j = cand[a]
        d_sq = distance_sq(q, i, j)
        if d_sq <= reach_sq:
            d = math.sqrt(d_sq)
            if d <= R:
                count += 1
                filled = _keep_nearest(d, j, top_d, top_j, filled)
    return filled, count


@njit_leaf
def _observe_swarm(goal, q, v, R, grid, at, out, in_range, cand, top_d, top_j, lo, hi):
    """The base observation fields of one swarm's agents ``lo <= i < hi`` into rows ``out[i]``
    (:func:`observe_swarms`), their neighbours searched on ``grid``; scratch ``cand`` (N,),
    ``top_d``, ``top_j`` (K,). Row i depends on nothing but agent i, so any split of the agents
    gives the same bits."""
    n = q.shape[1]
    K = top_d.shape[0]
    goal_at, vel_at, pos_at, rel_vel_at, mask_at = at[0], at[1], at[2], at[3], at[4]
    for i in range(lo, hi):
        filled, in_range[i] = _nearest_within(q, i, R, grid, cand, top_d, top_j)
        row = out[i]
        for k in range(n):
            row[goal_at + k] = goal[i, k] - q[i, k]
            row[vel_at + k] = v[i, k]
        for slot in range(K):
            row[mask_at + slot] = 1.0 if slot < filled else 0.0
            for k in range(n):
                if slot < filled:
                    j = top_j[slot]
                    row[pos_at + slot * n + k] = q[j, k] - q[i, k]
                    row[rel_vel_at + slot * n + k] = v[j, k] - v[i, k]
                else:
                    row[pos_at + slot * n + k] = 0.0
                    row[rel_vel_at + slot * n + k] = 0.0


#: :func:`observe_swarms` splits a batch into this many runs of swarms: enough to share out among
#: the threads of any machine, few enough that each run's scratch costs nothing.
RUNS = 64


@njit(cache=True)
def _observe_run(goals, q, v, R, K, rows, at, out, in_range, lo, hi):
    """:func:`_observe_swarm` of the swarms ``rows[lo:hi]``, one scratch for all of them (and, for
    swarms too small for the cell list, one :func:`~lagav_env.neighbors.empty_grid`, where
    :func:`~lagav_env.neighbors.grid_for` would allocate one per swarm)."""
    N, n = q.shape[1], q.shape[2]
    cand, top_d, top_j = np.empty(N, dtype=np.int64), np.empty(K), np.empty(K, dtype=np.int64)
    blank = empty_grid()
    for k in range(lo, hi):
        b = rows[k]
        grid = grid_for(q[b], R) if use_cells(N, n) else blank
        _observe_swarm(
            goals[b], q[b], v[b], R, grid, at, out[k], in_range[b], cand, top_d, top_j, np.int64(0), N
        )


@njit(cache=True, parallel=True)
def _observe_agents_threaded(threads, goal, q, v, R, K, at, out, in_range):
    """:func:`_observe_swarm` of one swarm (``q`` (N, n), ``out`` (N, D)) in ``threads`` runs of
    consecutive agents, one per thread, each with its own scratch, on one cell list."""
    N = q.shape[0]
    grid = grid_for(q, R)
    for c in prange(threads):
        cand, top_d, top_j = np.empty(N, dtype=np.int64), np.empty(K), np.empty(K, dtype=np.int64)
        lo, hi = c * N // threads, (c + 1) * N // threads
        _observe_swarm(goal, q, v, R, grid, at, out, in_range, cand, top_d, top_j, lo, hi)


@njit(cache=True, parallel=True)
def observe_swarms(goals, q, v, R, K, rows, at, out, in_range, threads=1):
    """The perfect sensor's observations, written straight into the float32 vectors: for swarm
    ``b = rows[k]`` of ``goals``, ``q``, ``v`` (B, N, n), ``out[k]`` (N, D) gets the goal offsets
    ``q* - q``, the velocities and the ``K`` slots of :func:`sense_neighbors` (positions,
    velocities, mask), each field at its start ``at`` (5,) in the layout (``D`` may hold more
    fields after them), and ``in_range[b]`` the counts; the same values as
    :func:`sense_neighbors` and :meth:`ObservationLayout.flatten`, without the slot arrays between
    them. From :data:`~lagav_env._jit.PARALLEL_MIN_SWARMS` swarms on, the swarms are split into
    :data:`RUNS` runs of consecutive rows (one scratch each), which numba's threads share out;
    fewer are observed one after the other, each swarm's agents on ``threads`` threads
    (:func:`lagav_env.sim.agent_threads`)."""
    m = rows.shape[0]
    if m >= PARALLEL_MIN_SWARMS:
        runs = min(m, RUNS)
        for c in prange(runs):
            _observe_run(goals, q, v, R, K, rows, at, out, in_range, c * m // runs, (c + 1) * m // runs)
    elif threads > 1:
        for k in range(m):
            b = rows[k]
            _observe_agents_threaded(threads, goals[b], q[b], v[b], R, K, at, out[k], in_range[b])
    else:
        _observe_run(goals, q, v, R, K, rows, at, out, in_range, 0, m)


@njit_inline
def _keep_nearest(d, j, top_d, top_j, filled):
    """Insert ``(d, j)`` into the ``filled`` smallest pairs kept in ``top_d, top_j`` (ordered by
    distance, then index; at most their length); returns the new count."""
    K = top_d.shape[0]
    t = filled
    while t > 0 and (top_d[t - 1] > d or (top_d[t - 1] == d and top_j[t - 1] > j)):
        if t < K:
            top_d[t] = top_d[t - 1]
            top_j[t] = top_j[t - 1]
        t -= 1
    if t < K:
        top_d[t] = d
        top_j[t] = j
    return min(filled + 1, K)


@dataclass(frozen=True)
class ObservationLayout:
    """Names the fields of one agent's flat observation vector.

    ``fields`` maps a field name to its shape; the vector is their concatenation in order.
    Read observations through :meth:`slices` or :meth:`unflatten`, never by raw index.
    """

    fields: tuple[tuple[str, tuple[int, ...]], ...]

    @cached_property
    def _spans(self) -> tuple[tuple[str, tuple[int, ...], slice], ...]:
        spans, start = [], 0
        for name, shape in self.fields:
            stop = start + math.prod(shape)
            spans.append((name, shape, slice(start, stop)))
            start = stop
        return tuple(spans)

    @property
    def size(self) -> int:
        return self._spans[-1][2].stop if self.fields else 0

    def slices(self) -> dict[str, slice]:
        """Field name -> slice of the flat vector."""
        return {name: s for name, _, s in self._spans}

    def bounds(self, limits: Mapping[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
        """Entry-wise ``(low, high)`` float32 arrays of the flat vector: ``limits[name] = (lo, hi)``
        bounds every entry of field ``name``; fields not named are unbounded (``-inf, inf``)."""
        unknown = sorted(set(limits) - {name for name, _ in self.fields})
        if unknown:
            raise ValueError(f"no observation fields {unknown}; the layout has {[n for n, _ in self.fields]}")
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        for name, _, s in self._spans:
            if name in limits:
                low[s], high[s] = limits[name]
        return low, high

    def starts(self, names: tuple[str, ...]) -> np.ndarray:
        """Where the fields ``names`` start in the flat vector, (len(names),) int64."""
        slices = self.slices()
        return np.array([slices[name].start for name in names], dtype=np.int64)

    def unflatten(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Field name -> array of the field's shape (views of ``obs``; batched ``(..., size)`` works too)."""
        obs = np.asarray(obs)
        if obs.shape[-1] != self.size:
            raise ValueError(f"observation has {obs.shape[-1]} entries, the layout has {self.size}")
        lead = obs.shape[:-1]
        return {name: obs[..., s].reshape(*lead, *shape) for name, shape, s in self._spans}

    def flatten(self, parts: Mapping[str, np.ndarray], out: np.ndarray | None = None) -> np.ndarray:
        """Concatenate ``parts`` (field name -> array of shape ``(..., *field shape)``) in layout order."""
        missing = [name for name, _ in self.fields if name not in parts]
        if missing:
            raise ValueError(f"missing observation fields {missing}")
        first = np.asarray(parts[self.fields[0][0]])
        lead = first.shape[: first.ndim - len(self.fields[0][1])]
        if out is None:
            out = np.empty((*lead, self.size), dtype=np.float32)
        for name, _, s in self._spans:
            out[..., s] = np.asarray(parts[name]).reshape(*lead, s.stop - s.start)
        return out


#: The fields every mode observes, in layout order (the order of :func:`observe_swarms`'s starts).
BASE_FIELDS = ("goal", "velocity", "neighbors_pos", "neighbors_vel", "neighbors_mask")


def base_layout(n: int, K: int) -> ObservationLayout:
    """The :data:`BASE_FIELDS`: ``goal`` (q*_i - q_i), ``velocity``, and the K neighbour slots."""
    shapes = ((n,), (n,), (K, n), (K, n), (K,))
    return ObservationLayout(tuple(zip(BASE_FIELDS, shapes, strict=True)))
