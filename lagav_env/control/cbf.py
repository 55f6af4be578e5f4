"""The decentralized CBF-QP safety filter: pairwise barrier certificates and the small QP.

The standard safety filter of the field, beside the package's shields, after Wang, Ames and
Egerstedt, "Safety barrier certificates for collisions-free multirobot systems" (IEEE T-RO 33(3),
2017), for double integrators ``m_i q_i'' = u_i`` with ``||u_i|| <= mu_i``.

Barrier
-------
Agent i brakes at most at ``alpha_i = mu_i / m_i``. For a pair at ``Delta p = p_i - p_j``,
``Delta v = v_i - v_j``, ``d = ||Delta p||``, the radial speed ``nu = Delta p . Delta v / d`` (``d' = nu``)
and the pair's total braking ``A_ij = alpha_i + alpha_j`` (the paper's heterogeneous form; for
equal agents ``A = 2 alpha_max``), with ``D_s`` the safety distance (the env's avoidance radius r)::

    h_ij = sqrt(2 A_ij (d - D_s)) + nu                                    (d > D_s)

``h_ij >= 0`` says that braking the approach at ``A_ij`` stops it before ``d = D_s``
(``nu^2 <= 2 A (d - D_s)`` when ``nu < 0``). Differentiating, with ``Delta a = a_i - a_j``::

    h' = Delta p . Delta a / d + (||Delta v||^2 - nu^2) / d + A nu / sqrt(2 A (d - D_s))

and the condition ``h' >= -gamma h^3`` (the reference's extended class-K function; ``gamma`` is the
option ``cbf_gamma``, default :data:`DEFAULT_GAMMA`) is the linear constraint on the relative acceleration::

    -Delta p . Delta a <= b_ij = gamma h^3 d + ||Delta v||^2 - nu^2 + A nu d / sqrt(2 A (d - D_s))

(the paper's eq. with ``A = 2 alpha``: ``2 alpha Delta v.Delta p / sqrt(4 alpha (d - D_s))``).
Responsibility is shared in proportion to braking capacity: agent i takes
``-Delta p . a_i <= alpha_i b_ij / A_ij`` and j the rest (``1/2`` each for equal agents), so the
two together imply the pair's condition. With ``a_i = u_i / m_i = alpha_i x_i``, ``x_i = u_i / mu_i``,
agent i's share reads ``g_ij . x_i <= c_ij`` with the unit row ``g_ij = -Delta p / d`` and
``c_ij = b_ij / (A_ij d)``: both agents of a pair see the same ``c``. Agent i needs ``alpha_j`` of
its neighbours (the paper assumes it known) and their relative state, all within ``R``.

QP
--
Per agent and kernel step, with ``y = u^L_i / mu_i``::

    min ||x - y||^2   s.t.  g_ij . x <= c_ij  for every j within R,   ||x|| <= 1

the Euclidean projection of ``y`` onto the intersection of half-spaces with the unit ball, in
``n <= 3`` variables (:func:`project_ball_halfspaces`). Exact by enumeration of active sets: a row
with ``c >= 1`` is implied by the ball and dropped, one with ``c < -1`` empties the set; for every
linearly independent subset ``S`` of the rest with ``|S| <= n`` the candidates are the projection
``x0`` of ``y`` onto the affine set ``{g_S x = c_S}`` and, for ``|S| < n``, the nearest point of
its section of the sphere, ``p0 + rho w / ||w||`` (``p0`` the affine set's least-norm point,
``rho^2 = 1 - ||p0||^2``, ``w = x0 - p0``). Every KKT point of the problem is one of these (by
Caratheodory the normal cone at the optimum is spanned by an independent active subset, with or
without the ball; where Slater's condition fails the feasible set is one point of the sphere,
the least-norm point of an independent subset with ``rho = 0``). The routine returns the first
candidate that is feasible and has non-negative multipliers (KKT, sufficient for this convex
problem), and otherwise the feasible candidate of least cost; with no feasible candidate the QP
is infeasible. Feasibility is tested with the tolerance ``tol`` (1e-9 in units of ``mu``). The
work is ``O(K^(n+1))`` for K kept rows at worst, which an infeasible QP always pays (every subset
is tried before the verdict); K is small in practice, since the rows of distant or separating
neighbours have ``c >= 1`` and are dropped.

Why not a QP library: the filter runs inside the numba kernel at every kernel step (10 per env
step; N up to 50 agents: 500 QPs per env step). The fastest library measured, ``quadprog``
(which needs the ball replaced by a polygon), takes about 90 us per call from Python, so 45 ms
per env step at N = 50, against 1.7 ms for the whole env step of the tank shield; a library with
the exact cone (``clarabel``) about 0.8 ms per call. The enumeration is exact, allocation-free,
runs inside the kernel and takes 1-5 us per QP (measurements: :func:`project_ball_halfspaces`,
``bench/cbf_cost.py``); the ``cbf`` kernel step costs about what the ``tank`` one does.

Infeasible QP: the fallback is maximum braking, ``u_i = -mu_i v_i / ||v_i||`` (0 at rest), the
braking the barrier itself assumes, capped at ``m_i ||v_i|| / dt`` so that the held force stops
the agent within the kernel step instead of reversing it. It is also used when a neighbour is
already within ``D_s``, where ``h`` is undefined; such a pair stays where braking leaves it, and
every kernel step in that state counts as infeasible. The caller counts every fallback. The
guarantee (every ``h_ij`` stays >= 0, so no pair comes within ``D_s``) holds in continuous time
only while every QP is feasible and ``h_ij >= 0`` whenever a neighbour enters the sensing
radius; neither is guaranteed under ``||u|| <= mu``: with several neighbours the pairwise rows
can exclude every force in the ball (a ring being squeezed: each agent is asked to back away from
both sides), and an agent that accelerates freely outside R can enter it faster than the pair
can brake, ``nu^2 > 2 A (R - D_s)``.

Discrete time: the kernel solves the QP at each step's state and holds its force over ``dt``.
``h' >= -gamma h^3`` lets ``h`` fall by ``gamma h^3 dt`` in one step, past zero when
``gamma h^2 dt > 1``; the paper's ``gamma = 1`` (in s/m^2) suits its slow robots, while here a
pair at rest at the sensing radius already has ``h = sqrt(2 A (R - D_s)) ~ 90 m/s``
(``mu/m = 500 m/s^2``, R = 6 m, ``D_s`` = 2 m), so with ``dt = 0.01 s`` the sampled filter
overshoots: a pair pushed together from rest then reaches ``D_s`` through infeasible QPs. A gain
of about 1e-3 keeps ``gamma h^2 dt`` below 1 and is the default (``bench/shield_comparison.py``
runs both).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lagav_env.control.faults import PERFECT, is_perfect, read_pair
from lagav_env.neighbors import empty_grid, grid_for, within

#: Feasibility tolerance of the QP, in units of mu (the variables are ``x = u / mu``).
QP_TOL = 1e-9
#: Smallest pivot accepted when solving a Gram system (unit rows): below it the subset is dependent.
_PIVOT = 1e-12
#: Default gain of the class-K function ``gamma h^3`` (s/m^2). The reference's ``gamma = 1`` suits
#: its slow robots; here a pair at rest at the sensing radius already has ``h = sqrt(2 A (R - r))``
#: of about 90 m/s (mu/m = 500 m/s^2, R - r = 4 m), so ``gamma h^2 dt`` is far above 1 at dt = 0.01 s
#: and the sampled filter overshoots ``h = 0`` in one step (measured: a pushed pair at rest collides).
#: 1e-3 keeps ``gamma h^2 dt`` near 0.08; ``cbf_gamma=1`` restores the reference's value.
DEFAULT_GAMMA = 1e-3


@njit(cache=True)
def pair_barrier(dp, dv, A, Ds):
    """``h = sqrt(2 A (d - D_s)) + dp.dv / d`` with ``d = ||dp||``; ``-inf`` when ``d <= D_s``.

    ``dp = p_i - p_j``, ``dv = v_i - v_j`` (n,), ``A`` the pair's total braking acceleration.
    """
    d = 0.0
    pv = 0.0
    for k in range(dp.shape[0]):
        d += dp[k] * dp[k]
        pv += dp[k] * dv[k]
    d = math.sqrt(d)
    if d <= Ds:
        return -math.inf
    return math.sqrt(2.0 * A * (d - Ds)) + pv / d


@njit(cache=True)
def barrier_rate(dp, dv, da, A, Ds):
    """``h'`` along the motion with relative acceleration ``da = a_i - a_j`` (``d > D_s``):
    ``dp.da / d + (||dv||^2 - nu^2) / d + A nu / sqrt(2 A (d - D_s))``, ``nu = dp.dv / d``."""
    d = 0.0
    pv = 0.0
    pa = 0.0
    vv = 0.0
    for k in range(dp.shape[0]):
        d += dp[k] * dp[k]
        pv += dp[k] * dv[k]
        pa += dp[k] * da[k]
        vv += dv[k] * dv[k]
    d = math.sqrt(d)
    nu = pv / d
    return pa / d + (vv - nu * nu) / d + A * nu / math.sqrt(2.0 * A * (d - Ds))


@njit(cache=True)
def pair_bound(dp, dv, A, Ds, gamma):
    """``(h, b)``: the barrier and the bound of ``-dp . (a_i - a_j) <= b``, which is ``h' >= -gamma h^3``.

    ``b = gamma h^3 d + ||dv||^2 - nu^2 + A nu d / sqrt(2 A (d - D_s))``; ``(-inf, -inf)`` when
    ``d <= D_s`` (no acceleration can restore the barrier there).
    """
    d = 0.0
    pv = 0.0
    vv = 0.0
    for k in range(dp.shape[0]):
        d += dp[k] * dp[k]
        pv += dp[k] * dv[k]
        vv += dv[k] * dv[k]
    d = math.sqrt(d)
    if d <= Ds:
        return -math.inf, -math.inf
    nu = pv / d
    root = math.sqrt(2.0 * A * (d - Ds))
    h = root + nu
    return h, gamma * h * h * h * d + vv - nu * nu + A * nu * d / root


@njit(cache=True)
def _solve(M, B, s, nrhs):
    """Solve ``M X = B`` in place (``M`` s x s, ``B`` s x nrhs; X left in ``B``) by Gaussian
    elimination with partial pivoting; False when a pivot falls below ``_PIVOT``."""
    for col in range(s):
        p = col
        for r in range(col + 1, s):
            if abs(M[r, col]) > abs(M[p, col]):
                p = r
        if abs(M[p, col]) < _PIVOT:
            return False
        if p != col:
            for k in range(s):
                M[col, k], M[p, k] = M[p, k], M[col, k]
            for k in range(nrhs):
                B[col, k], B[p, k] = B[p, k], B[col, k]
        for r in range(col + 1, s):
            f = M[r, col] / M[col, col]
            for k in range(col, s):
                M[r, k] -= f * M[col, k]
            for k in range(nrhs):
                B[r, k] -= f * B[col, k]
    for col in range(s - 1, -1, -1):
        for k in range(nrhs):
            acc = B[col, k]
            for j in range(col + 1, s):
                acc -= M[col, j] * B[j, k]
            B[col, k] = acc / M[col, col]
    return True


@njit(cache=True)
def _feasible(x, G, c, keep, m, tol):
    """``||x|| <= 1 + tol`` and ``G[k] . x <= c[k] + tol`` for the rows ``keep[:m]``."""
    n = x.shape[0]
    s = 0.0
    for k in range(n):
        s += x[k] * x[k]
    if s > (1.0 + tol) ** 2:
        return False
    for r in range(m):
        row = keep[r]
        g = 0.0
        for k in range(n):
            g += G[row, k] * x[k]
        if g > c[row] + tol:
            return False
    return True


@njit(cache=True)
def _subset_candidates(y, G, c, idx, s, keep, m, tol, work, M, B, best, best_cost):
    """The candidates of the active subset ``idx[:s]`` (indices into ``keep``): the projection onto
    its affine set and the nearest point of that set's section of the unit sphere.

    Returns ``(status, best_cost)``: status 2 when a candidate satisfies the KKT conditions (it is
    then in ``best``: the optimum), else 0, with ``best``/``best_cost`` updated by any feasible
    candidate of lower cost. ``work`` (4, n): rows x0, p0, w, x.
    """
    n = y.shape[0]
    for a in range(s):
        ra = keep[idx[a]]
        gy = 0.0
        for k in range(n):
            gy += G[ra, k] * y[k]
        B[a, 0] = gy  # -> mu1 = Gram^-1 G_S y
        B[a, 1] = c[ra]  # -> mu2 = Gram^-1 c_S
        for b in range(s):
            rb = keep[idx[b]]
            gg = 0.0
            for k in range(n):
                gg += G[ra, k] * G[rb, k]
            M[a, b] = gg
    if not _solve(M, B, s, 2):
        return 0, best_cost  # dependent rows: the optimum lies on an independent subset
    x0 = work[0, :n]
    p0 = work[1, :n]
    w = work[2, :n]
    for k in range(n):
        x0[k] = y[k]
        p0[k] = 0.0
    for a in range(s):
        ra = keep[idx[a]]
        for k in range(n):
            x0[k] -= G[ra, k] * (B[a, 0] - B[a, 1])
            p0[k] += G[ra, k] * B[a, 1]
    # candidate 1: the affine projection x0, multipliers mu1 - mu2
    cost = 0.0
    for k in range(n):
        cost += (x0[k] - y[k]) ** 2
    if _feasible(x0, G, c, keep, m, tol):
        kkt = True
        for a in range(s):
            if B[a, 0] - B[a, 1] < -tol:
                kkt = False
        if kkt or cost < best_cost:
            for k in range(n):
                best[k] = x0[k]
            best_cost = cost
            if kkt:
                return 2, best_cost
    if s >= n:
        return 0, best_cost
    # candidate 2: p0 + rho w/||w||, multipliers nu = ||w||/rho - 1 (ball), mu1 - (1 + nu) mu2
    pp = 0.0
    ww = 0.0
    for k in range(n):
        w[k] = x0[k] - p0[k]
        pp += p0[k] * p0[k]
        ww += w[k] * w[k]
    rho_sq = 1.0 - pp
    if rho_sq < -tol or ww == 0.0:  # the affine set misses the ball, or x0 = p0 (candidate 1)
        return 0, best_cost
    rho = math.sqrt(max(rho_sq, 0.0))
    wn = math.sqrt(ww)
    x = work[3, :n]
    cost = 0.0
    for k in range(n):
        x[k] = p0[k] + rho * w[k] / wn
        cost += (x[k] - y[k]) ** 2
    if not _feasible(x, G, c, keep, m, tol):
        return 0, best_cost
    kkt = rho > 0.0 and wn >= rho * (1.0 - tol)  # nu >= 0
    if kkt:
        nu = wn / rho - 1.0
        for a in range(s):
            if B[a, 0] - (1.0 + nu) * B[a, 1] < -tol:
                kkt = False
    if kkt or cost < best_cost:
        for k in range(n):
            best[k] = x[k]
        best_cost = cost
    return (2 if kkt else 0), best_cost


@njit(cache=True)
def project_ball_halfspaces(y, G, c, m, x, keep, sub, work, tol):
    """The projection of ``y`` (n,) onto ``{x : G[k] . x <= c[k], k < m} ∩ {||x|| <= 1}``, n <= 3.

    ``G`` (>= m, n) must have unit rows. Writes the minimizer of ``||x - y||^2`` into ``x`` and
    returns 0 if ``y`` itself is feasible (then ``x = y``), 1 if it was projected, 2 if the set is
    empty (``x`` then undefined). Exact enumeration of active sets (module docstring): the
    constraints with ``c >= 1`` are implied by the ball and dropped first; a constraint with
    ``c < -1`` empties the set. Scratch: ``keep`` int (>= m,), ``sub`` int (3,), ``work`` float
    (11, 3) (:func:`qp_scratch`).

    Measured (``bench/cbf_cost.py --qp``, 2-D, 300 random instances with ``y`` outside the ball,
    median per call, this 2-core machine): 1.3 us with K = 2 rows and 4.4 us with K = 6, against
    90 us for ``quadprog`` (ball as a 32-gon, so not even exact), 0.8 ms for ``clarabel`` (exact
    cone), 0.7-2 ms for scipy's SLSQP and 2-3 ms for ``osqp`` (32-gon), each called from Python.
    """
    n = y.shape[0]
    kept = 0
    for r in range(m):
        if c[r] < -1.0 - tol:
            return 2  # g . x <= c < -1 has no point in the unit ball (g a unit row)
        if c[r] < 1.0:
            keep[kept] = r
            kept += 1
    # the empty active set: y, or its radial projection onto the ball
    yy = 0.0
    for k in range(n):
        yy += y[k] * y[k]
    scale = 1.0 if yy <= 1.0 else 1.0 / math.sqrt(yy)
    for k in range(n):
        x[k] = y[k] * scale
    if _feasible(x, G, c, keep, kept, tol):
        return 0 if scale == 1.0 else 1
    best = work[4, :n]
    M = work[5:8]
    B = work[8:11, :2]
    best_cost = math.inf
    status = 0
    # active subsets of 1, 2, then 3 rows (n = 3); stop at the first KKT point
    for a in range(kept):
        sub[0] = a
        status, best_cost = _subset_candidates(y, G, c, sub, 1, keep, kept, tol, work, M, B, best, best_cost)
        if status == 2:
            break
    if status != 2 and n >= 2:
        for a in range(kept):
            for b in range(a + 1, kept):
                sub[0] = a
                sub[1] = b
                status, best_cost = _subset_candidates(
                    y, G, c, sub, 2, keep, kept, tol, work, M, B, best, best_cost
                )
                if status == 2:
                    break
            if status == 2:
                break
    if status != 2 and n >= 3:
        for a in range(kept):
            for b in range(a + 1, kept):
                for e in range(b + 1, kept):
                    sub[0] = a
                    sub[1] = b
                    sub[2] = e
                    status, best_cost = _subset_candidates(
                        y, G, c, sub, 3, keep, kept, tol, work, M, B, best, best_cost
                    )
                    if status == 2:
                        break
                if status == 2:
                    break
            if status == 2:
                break
    if best_cost == math.inf:
        return 2
    for k in range(n):
        x[k] = best[k]
    return 1


@njit(cache=True)
def qp_scratch(rows):
    """Scratch of :func:`project_ball_halfspaces` for up to ``rows`` constraints: ``(keep, sub, work)``."""
    return np.empty(max(rows, 1), dtype=np.int64), np.empty(3, dtype=np.int64), np.empty((11, 3))


#: :func:`cbf_forces` statuses, per agent: ``u^L`` kept, projected, or the QP infeasible (braking).
KEPT, PROJECTED, INFEASIBLE = range(3)


@njit(cache=True)
def cbf_forces(q, v, u_ext, mu, mass, R, Ds, gamma, dt, u_out, status, G, c, keep, sub, work, y, x):
    """The CBF-QP filter for a whole swarm of double integrators at one state (module docstring).

    For every agent i: the rows ``g_ij . x <= c_ij`` of the neighbours j with ``||p_i - p_j|| < R``
    (:func:`pair_bound` with ``A_ij = mu_i/m_i + mu_j/m_j``, ``D_s = Ds``, ``gamma``), the projection
    of ``y = u_ext[i] / mu_i`` (:func:`project_ball_halfspaces`) and ``u_out[i] = mu_i x``; status
    ``KEPT`` copies ``u_ext[i]`` exactly. ``INFEASIBLE`` (no feasible point, or a neighbour within
    ``D_s`` already) brakes at the full force, ``u_out[i] = -mu_i v_i / ||v_i||``, but never past rest
    within the step ``dt`` (held over it): at most ``m_i ||v_i|| / dt`` (0 at rest).
    Every agent's QP is built from the same state (``q``, ``v`` are not modified). Scratch:
    ``G`` (N, n), ``c`` (N,), ``keep, sub, work`` (:func:`qp_scratch` of N), ``y, x`` (n,).
    Returns the smallest ``h_ij`` over the sensed pairs (``inf`` with none; ``-inf`` inside ``D_s``).
    """
    no_history = np.empty((1, 1, 1))
    return cbf_forces_sensed(
        q, v, u_ext, mu, mass, R, Ds, gamma, dt, u_out, status, G, c, keep, sub, work, y, x, PERFECT,
        no_history, no_history, np.int64(0),
    )  # fmt: skip


@njit(cache=True)
def cbf_forces_sensed(
    q, v, u_ext, mu, mass, R, Ds, gamma, dt, u_out, status, G, c, keep, sub, work, y, x, sensor, qh, vh, tick
):
    """:func:`cbf_forces` with every row built from agent i's reading of neighbour j
    (:func:`lagav_env.control.faults.read_pair` at kernel step ``tick``, history rings ``qh``, ``vh``);
    an imperfect ``sensor`` takes the all-pairs loop, since a reading may lie anywhere. The
    fallback brakes against the agent's own, exact, velocity."""
    N, n = q.shape
    dp = work[0, :n]  # rows 0..3 are free between the QPs
    dv = work[1, :n]
    e = work[2, :n]
    h_min = math.inf
    perfect = is_perfect(sensor)
    grid = grid_for(q, R) if perfect else empty_grid()
    nbrs = np.empty(N, dtype=np.int64)
    for i in range(N):
        m = 0
        inside = False
        alpha_i = mu[i] / mass[i]
        count = within(q, i, R, grid, nbrs) if perfect else N
        for a in range(count):  # ascending j, as the all-pairs loop
            j = nbrs[a] if perfect else a
            if perfect:
                for k in range(n):
                    dp[k] = q[i, k] - q[j, k]
                    dv[k] = v[i, k] - v[j, k]
            elif j == i or not read_pair(q, v, qh, vh, tick, sensor, i, j, dp, dv, e):
                continue
            d = 0.0
            for k in range(n):
                d += dp[k] * dp[k]
            d = math.sqrt(d)
            if not perfect and d >= R:
                continue
            A = alpha_i + mu[j] / mass[j]
            h, b = pair_bound(dp, dv, A, Ds, gamma)
            h_min = min(h_min, h)
            if d <= Ds:
                inside = True
                break
            for k in range(n):
                G[m, k] = -dp[k] / d
            c[m] = b / (A * d)
            m += 1
        result = INFEASIBLE
        if not inside:
            for k in range(n):
                y[k] = u_ext[i, k] / mu[i]
            result = project_ball_halfspaces(y, G, c, m, x, keep, sub, work, QP_TOL)
        status[i] = result
        if result == KEPT:
            for k in range(n):
                u_out[i, k] = u_ext[i, k]
        elif result == PROJECTED:
            for k in range(n):
                u_out[i, k] = mu[i] * x[k]
        else:
            speed = 0.0
            for k in range(n):
                speed += v[i, k] * v[i, k]
            speed = math.sqrt(speed)
            brake = min(mu[i], mass[i] * speed / dt)  # a full stop within the step at most
            for k in range(n):
                u_out[i, k] = -brake * v[i, k] / speed if speed > 0.0 else 0.0
    return h_min
