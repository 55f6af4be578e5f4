"""Neighbour search: the agents within a radius of each agent, by a cell list or all pairs.

The all-pairs loops cost ``O(N^2)`` and are the faster path for small swarms. The cell list sorts
the agents (a counting sort, ``O(N + cells)``) into a uniform grid over their bounding box whose
cells are cubes of side ``s >= (1 + SLACK) R``; every agent within ``R`` of agent i then lies in the
``3^n`` block of cells around i's cell, so a round of radius queries costs ``O(N)`` at bounded
density. The box of cells has at most ``CELLS_PER_AGENT N + 8`` cells, so its memory and build stay
``O(N)``; a swarm spread wider gets wider cells, or, for queries within the radius, keeps cells of
side ``s`` in a hash table of ``HASH_SLOTS_PER_AGENT N`` or more slots (:func:`build_grid`). Cells
keep their agents in ascending index order.

Exactness. A query returns the same agents, and the same distance bits (``sqrt`` of the summed
squared coordinate differences), as the all-pairs loop; callers that sum over neighbours sort them
by index first and so add in the all-pairs order. The cell index ``floor((q - lo) / s)`` is
monotone in ``q``; a difference ``|dq| <= k R`` spans at most ``k`` cells, with the ``SLACK`` of the
cell side covering the rounding of the index (of order ``1e-16`` cells per cell of the grid). So the
block of cells within Chebyshev distance ``k`` of i's cell holds every agent within ``k R_c``
(``R_c = s / (1 + SLACK)``, the grid's *reach*), and :func:`ring_nearest` finds the exact nearest
agent at any distance by widening the block one ring of cells at a time until the best distance
found is within the block's reach (or the block covers the grid).

Within one kernel call of a slow enough swarm the pair terms run on a Verlet list
(:func:`pair_list`), built on the cell list with a skin and kept until some agent has moved half
the skin: each later step then reads only the listed pairs, already in ascending order, instead
of ``3^n`` cells and a sort per agent. A swarm too fast for the list to last a few steps
(:func:`pair_list_pays`) searches the cell list at every step.

The cell list needs finite coordinates, a radius ``0 < R < inf`` and ``n <= 3``; otherwise the
callers take the all-pairs path (:func:`build_grid` reports it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lagav_env._jit import njit_inline, njit_leaf

#: Swarms of fewer agents than ``CELL_LIST_MIN_N[n - 1]`` (n = 1, 2, 3 dimensions) use the all-pairs
#: loops, which are faster there (measured crossover of the avoidance sum at the random preset's
#: density: about 40 agents in 2-D, 100 in 3-D; the sensing query crosses over earlier).
CELL_LIST_MIN_N = (40, 40, 96)
#: Relative widening of the cells beyond the query radius (module docstring, exactness).
SLACK = 1e-6
#: The grid has at most ``CELLS_PER_AGENT * N + 8`` cells.
CELLS_PER_AGENT = 4
#: A hashed grid has at least this many slots per agent: fewer agents of other cells share a slot.
HASH_SLOTS_PER_AGENT = 8
#: A hashed grid (:func:`build_grid`) needs fewer than this many cells along each axis, so that a
#: cell's coordinates are exact in a float and its hash cannot overflow.
_HASH_MAX_CELLS = 2.0**40
#: Neighbour lists up to this long are sorted by insertion, longer ones by heapsort.
_INSERTION_MAX = 32


@njit_leaf
def use_cells(N, n):
    """Whether a swarm of ``N`` agents in ``n`` dimensions takes the cell list (else all pairs)."""
    return 1 <= n <= 3 and N >= CELL_LIST_MIN_N[n - 1]


@njit_inline
def distance_sq(q, i, j):
    """``||q_i - q_j||^2`` summed in coordinate order."""
    d = 0.0
    for k in range(q.shape[1]):
        d += (q[i, k] - q[j, k]) ** 2
    return d


@njit_inline
def distance(q, i, j):
    """``||q_i - q_j||``, the square root of :func:`distance_sq`, as every pair loop of the kernel
    computes it."""
    return math.sqrt(distance_sq(q, i, j))


@njit(cache=True)
def empty_grid():
    """A grid that no query may use (reach 0): the all-pairs path's placeholder."""
    return (
        0.0,
        0.0,
        np.ones(3, dtype=np.int64),
        np.zeros((0, 3), dtype=np.int64),
        np.zeros(1, dtype=np.int64),
        np.zeros(0, dtype=np.int64),
        np.zeros(3),
        0,
    )


@njit_leaf
def _bucket(x, y, z, mask):
    """The hash table slot of cell ``(x, y, z)`` (a spatial hash, ``mask + 1`` a power of two)."""
    return ((x * 73856093) ^ (y * 19349663) ^ (z * 83492791)) & mask


@njit_leaf
def cell_slot(grid, x, y, z):
    """Where cell ``(x, y, z)`` of ``grid`` keeps its agents: its index in the box, or its hash slot
    (which other cells may share: :func:`gather` keeps only the cell's own agents)."""
    dims, mask = grid[2], grid[7]
    if mask:
        return _bucket(x, y, z, mask)
    return x + dims[0] * (y + dims[1] * z)


@njit(cache=True)
def build_grid(q, R, hashed=False):
    """Counting-sort the agents ``q`` (N, n) into cells of side ``s >= (1 + SLACK) R``.

    Returns ``(s, reach, dims, coord, start, members, lo, mask)``: ``dims`` (3,) cells per axis (1
    beyond n), ``coord`` (N, 3) each agent's cell, and the slot ``c = cell_slot(grid, x, y, z)``
    holds the agents ``members[start[c]:start[c + 1]]`` in ascending order; ``lo`` (3,) is the
    grid's corner and ``reach = s / (1 + SLACK)``. The box of cells is capped at
    ``CELLS_PER_AGENT N + 8`` cells; a swarm spread wider (a few agents far out, or a swarm that
    disperses) gets wider cells, or with ``hashed`` keeps cells of side ``(1 + SLACK) R`` in a hash
    table of ``mask + 1 >= HASH_SLOTS_PER_AGENT N`` slots (``mask`` 0: the box itself). A hashed
    grid serves queries within its reach (:func:`gather` at ``k = 1``); the ring search of
    :func:`ring_nearest` takes the box, whose rings stay few however far apart the agents are.
    Returns :func:`empty_grid` (reach 0) when a coordinate or the extent is not finite, ``R`` is
    not in ``(0, inf)`` or ``n > 3``.
    """
    N, n = q.shape
    if not (0.0 < R < math.inf) or n > 3 or N == 0:
        return empty_grid()
    lo = np.zeros(3)
    ext = np.zeros(3)
    for k in range(n):
        a = math.inf
        b = -math.inf
        for i in range(N):
            a = min(a, q[i, k])
            b = max(b, q[i, k])
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(b - a)):
            return empty_grid()
        lo[k] = a
        ext[k] = b - a
    for i in range(N):
        for k in range(n):
            if not math.isfinite(q[i, k]):  # min/max may skip a NaN
                return empty_grid()
    cap = CELLS_PER_AGENT * N + 8
    s = R * (1.0 + SLACK)
    mask = 0
    while True:
        cells = 1.0
        widest = 0.0
        for k in range(n):
            cells *= math.floor(ext[k] / s) + 1.0
            widest = max(widest, ext[k] / s)
        if cells <= cap:
            break
        if hashed and widest < _HASH_MAX_CELLS:
            mask = 1
            while mask < HASH_SLOTS_PER_AGENT * N:
                mask *= 2
            mask -= 1
            break
        s *= max((cells / cap) ** (1.0 / n), 1.01)
    dims = np.ones(3, dtype=np.int64)
    for k in range(n):
        dims[k] = int(ext[k] / s) + 1  # truncation is floor: ext >= 0
    ncells = mask + 1 if mask else dims[0] * dims[1] * dims[2]
    coord = np.zeros((N, 3), dtype=np.int64)
    start = np.zeros(ncells + 1, dtype=np.int64)
    cell_of = np.empty(N, dtype=np.int64)
    for i in range(N):
        for k in range(n):
            coord[i, k] = min(int((q[i, k] - lo[k]) / s), dims[k] - 1)
        if mask:
            c = _bucket(coord[i, 0], coord[i, 1], coord[i, 2], mask)
        else:
            c = coord[i, 0] + dims[0] * (coord[i, 1] + dims[1] * coord[i, 2])
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    members = np.empty(N, dtype=np.int64)
    for i in range(N):  # start[c] walks to the end of cell c, then is shifted back
        members[start[cell_of[i]]] = i
        start[cell_of[i]] += 1
    for c in range(ncells, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0
    return s, s / (1.0 + SLACK), dims, coord, start, members, lo, mask


@njit_leaf
def gather(grid, i, k, shell, out):
    """Write into ``out`` the agents other than ``i`` in the cells within Chebyshev distance ``k`` of
    i's cell (only those at distance exactly ``k`` if ``shell``), cell by cell; returns how many."""
    dims, coord, start, members, hashed = grid[2], grid[3], grid[4], grid[5], grid[7] != 0
    cx, cy, cz = coord[i, 0], coord[i, 1], coord[i, 2]
    m = 0
    for z in range(max(cz - k, 0), min(cz + k + 1, dims[2])):
        for y in range(max(cy - k, 0), min(cy + k + 1, dims[1])):
            for x in range(max(cx - k, 0), min(cx + k + 1, dims[0])):
                if shell and max(abs(x - cx), abs(y - cy), abs(z - cz)) < k:
                    continue
                c = cell_slot(grid, x, y, z)
                for p in range(start[c], start[c + 1]):
                    j = members[p]
                    if j != i and not (hashed and (coord[j, 0] != x or coord[j, 1] != y or coord[j, 2] != z)):
                        out[m] = j
                        m += 1
    return m


@njit_leaf
def covered(q, i, grid, k):
    """Radius about agent i within which every agent lies in the block of cells within Chebyshev
    distance ``k`` of i's cell: the distance from ``q_i`` to the block's nearest face, in units of
    the reach (``inf`` past a face on the grid's edge, beyond which there are no agents)."""
    s, reach, dims, coord, lo = grid[0], grid[1], grid[2], grid[3], grid[6]
    radius = math.inf
    for a in range(q.shape[1]):
        u = (q[i, a] - lo[a]) / s - coord[i, a]  # position in its cell, in [0, 1] up to rounding
        if coord[i, a] - k > 0:
            radius = min(radius, (u + k) * reach)
        if coord[i, a] + k < dims[a] - 1:
            radius = min(radius, (k + 1 - u) * reach)
    return radius


@njit_leaf
def ring_nearest(q, i, grid, best, out):
    """The exact distance from agent i to its nearest other agent, given ``best``, the least distance
    to the agents of its ``3^n`` block: rings of cells farther out are searched until ``best`` is
    within the searched block's :func:`covered` radius. ``out``: scratch (N,)."""
    k = 1
    while best > covered(q, i, grid, k):
        k += 1
        for a in range(gather(grid, i, k, True, out)):
            best = min(best, distance(q, i, out[a]))
    return best


@njit_leaf
def sort_ascending(a, m):
    """Sort ``a[:m]`` in place: by insertion for short lists, else by heapsort (no view, no
    allocation, so that the per-agent helpers that call it stay :func:`njit_leaf`)."""
    if m > _INSERTION_MAX:
        for root in range(m // 2 - 1, -1, -1):
            _sift_down(a, root, m)
        for end in range(m - 1, 0, -1):
            a[0], a[end] = a[end], a[0]
            _sift_down(a, 0, end)
        return
    for p in range(1, m):
        x = a[p]
        t = p
        while t > 0 and a[t - 1] > x:
            a[t] = a[t - 1]
            t -= 1
        a[t] = x


@njit_leaf
def _sift_down(a, root, end):
    """Restore the max-heap ``a[:end]`` below ``root``."""
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        if child + 1 < end and a[child] < a[child + 1]:
            child += 1
        if a[root] >= a[child]:
            return
        a[root], a[child] = a[child], a[root]
        root = child


@njit(cache=True)
def within(q, i, R, grid, out):
    """Write into ``out`` the agents ``j != i`` with ``||q_i - q_j|| < R``, ascending; returns how
    many. Uses the cell list when ``grid`` has reach ``>= R``, else all pairs."""
    m = 0
    if grid[1] >= R:
        for a in range(gather(grid, i, 1, False, out)):
            j = out[a]
            if distance(q, i, j) < R:
                out[m] = j
                m += 1
        sort_ascending(out, m)
        return m
    for j in range(q.shape[0]):
        if j != i and distance(q, i, j) < R:
            out[m] = j
            m += 1
    return m


@njit(cache=True)
def grid_for(q, R, hashed=True):
    """:func:`build_grid` of radius ``R`` (``hashed`` for queries within R only) when the swarm
    takes the cell list (:func:`use_cells`), else :func:`empty_grid`."""
    if use_cells(q.shape[0], q.shape[1]):
        return build_grid(q, R, hashed)
    return empty_grid()


#: The pair list's skin, in units of its radius: it lists the pairs within ``(1 + SKIN) c`` of each
#: other, so it holds every pair within ``c`` until some agent has moved ``SKIN c / 2`` from where
#: the list was built (:func:`pair_list`).
SKIN = 0.25


#: A pair list is built only where the swarm's speeds let it serve at least this many kernel steps
#: (:func:`pair_list_pays`): its build costs about two passes over the cell list.
LIST_MIN_STEPS = 3


@njit_leaf
def pair_list_pays(v, dt, c):
    """Whether at the speeds ``v`` (N, n) no agent leaves a :func:`pair_list` of radius ``c`` within
    ``LIST_MIN_STEPS`` steps of ``dt`` (else the callers search the cell list at every step)."""
    bound = (0.5 * SKIN * c / (LIST_MIN_STEPS * dt)) ** 2
    for i in range(v.shape[0]):
        s = 0.0
        for k in range(v.shape[1]):
            s += v[i, k] ** 2
        if s > bound:
            return False
    return True


@njit(cache=True)
def no_pair_list():
    """The placeholder of :func:`pair_list` for the all-pairs path (no rows)."""
    empty = np.zeros(0, dtype=np.int64)
    return empty, empty.copy(), empty.copy(), np.zeros((0, 3))


@njit(cache=True)
def pair_list(q, c):
    """A Verlet list: each agent's neighbours within ``(1 + SKIN) c``, found on the cell list.

    Returns ``(offsets, members, split, q_ref)``: agent i's neighbours are
    ``members[offsets[i]:offsets[i + 1]]`` in ascending order, those from ``split[i]`` on have
    larger indices than i, and ``q_ref`` is a copy of ``q``. While no agent is more than
    ``SKIN c / 2`` from its ``q_ref`` (:func:`outgrown`), every pair within ``c`` is listed: a pair's
    distance changes by at most the sum of its agents' displacements. :func:`no_pair_list` when
    the swarm takes the all-pairs path or the grid cannot be built (:func:`build_grid`).
    """
    N = q.shape[0]
    listed = c * (1.0 + SKIN) * (1.0 + SLACK)  # SLACK: rounding of the displacement test
    if not use_cells(N, q.shape[1]):
        return no_pair_list()
    grid = build_grid(q, listed, True)
    if grid[1] <= 0.0:
        return no_pair_list()
    cand = np.empty(N, dtype=np.int64)
    offsets = np.zeros(N + 1, dtype=np.int64)
    for i in range(N):
        m = 0
        for a in range(gather(grid, i, 1, False, cand)):
            if distance(q, i, cand[a]) < listed:
                m += 1
        offsets[i + 1] = offsets[i] + m
    members = np.empty(offsets[N], dtype=np.int64)
    split = np.empty(N, dtype=np.int64)
    for i in range(N):
        row = members[offsets[i] : offsets[i + 1]]
        m = 0
        for a in range(gather(grid, i, 1, False, cand)):
            if distance(q, i, cand[a]) < listed:
                row[m] = cand[a]
                m += 1
        sort_ascending(row, m)
        p = 0
        while p < m and row[p] < i:
            p += 1
        split[i] = offsets[i] + p
    return offsets, members, split, q.copy()


@njit_leaf
def moved_sq(q, q_ref, i):
    """``||q_i - q_ref_i||^2``: how far agent i has moved since ``q_ref``, squared."""
    d = 0.0
    for k in range(q.shape[1]):
        d += (q[i, k] - q_ref[i, k]) ** 2
    return d


@njit_leaf
def outgrown(q, pairs, c):
    """Whether some agent is more than ``SKIN c / 2`` from where :func:`pair_list` ``pairs`` was
    built (then the list may miss a pair within ``c``)."""
    bound = (0.5 * SKIN * c) ** 2
    for i in range(q.shape[0]):
        if moved_sq(q, pairs[3], i) > bound:
            return True
    return False
