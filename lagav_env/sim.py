"""Closed-loop simulation: the one kernel that every shell calls.

State per agent: position ``q``, velocity ``v = q'`` and set-point ``q^o``, arrays of shape
``(N, n)``; a batch of swarms is ``(B, N, n)``. One step of length ``dt``:

1. evaluate the law (3) at the state (the control is state feedback, so it is evaluated at the
   integration stage itself), and ``V`` of eq. (18);
   ``V^o`` is a cone at ``q = q^o`` (its gradient keeps norm ``beta`` up to the apex). Evaluated
   explicitly, ``u^o`` keeps pulling an agent that crosses the apex within the step, and an agent
   at its set-point orbits it at ~1 m/s in a 1 cm circle: both pump ``V`` up. The objective term
   is therefore taken implicitly, as time-stepping schemes for non-smooth mechanics treat Coulomb
   friction (:func:`implicit_objective`): its direction and size come from the end point of the
   step, and when that end point is within the cone's reach the step lands on ``q^o``;
2. apply the actuator limit ``||u_i|| <= mu_i`` (eq. 2) by scaling ``u_i`` into the ball;
   whenever it binds, that step is counted;
3. advance eq. (1) by semi-implicit (symplectic) Euler:
   ``v+ = v + dt M(q)^{-1} (u - C(q, v) v)``, ``q+ = q + dt v+``;
4. advance the set-point by the exact rotation of eq. (22) when the deadlock test holds at the
   state of step 1, and otherwise by the swarm's set-point rule (``cfg.banked``):

   * ``"paper"``: the discrete eq. (6) (budgeted, see :mod:`lagav_env.control.setpoint`) toward the
     goal at ``t + dt``;
   * ``"banked"``: agent i's bank ``B_i`` (the ``store``) is credited with what the agent itself
     dissipated in the step, measured: the decrease of its own energy ``V^o_i + KE_i / mubar_i``
     (at the old set-point) plus the work its avoidance force did, ``dt u^a_i.(v + v+) / 2 / mubar_i``
     (that energy came from the pair terms of eq. (18)), a positive credit taken at the share
     ``cfg.refill``. The set-point then moves toward the point ``lead_i`` ahead of the agent on
     the way to its goal (:func:`~lagav_env.control.setpoint.lead_target`) as far as the bank
     pays for the exact rise of ``V^o_i`` (:func:`~lagav_env.control.setpoint.bank_step`), and the
     bank is capped at its capacity (the agent's own share of ``W(0)``, see
     :meth:`lagav_env.scenario.Scenario.initial_state`). So ``W = V + sum_i B_i`` changes over a
     step only by the discrete error of the pair terms, what the cap discards and the unrefunded
     share: docs/design.md#bank-discrete.

Diagnostics accumulate over every step: the smallest pair distance and its time (every step's
below ``max(R, r)``, where the pair terms act; farther ones at the state each call ends in), the largest
``||u_i|| / mu_i`` per agent (before the limit), the number of saturated steps, the steps in
deadlock escape, and the largest one-step increase of the energy (``V`` of eq. (18), plus the banks
under the banked rule: the discretisation error indicator, since in continuous time it never rises).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import get_num_threads, njit, prange

from lagav_env._jit import PARALLEL_MIN_AGENTS, PARALLEL_MIN_SWARMS, njit_inline, njit_leaf
from lagav_env.control.cbf import INFEASIBLE, cbf_forces_sensed, qp_scratch
from lagav_env.control.faults import PERFECT, Sensor, is_perfect, perceived_avoidance, record
from lagav_env.control.law import (
    avoidance_sum,
    avoidance_sum_listed,
    avoidance_sum_pairs,
    avoidance_sum_sparse,
    control_law,
    law_from_pairs,
)
from lagav_env.control.objective import objective_scale, objective_value
from lagav_env.control.setpoint import (
    bank_step,
    deadlock_rotate,
    dissipation_budget,
    lead_target,
    near_deadlock,
    setpoint_step,
)
from lagav_env.neighbors import (
    LIST_MIN_STEPS,
    SLACK,
    moved_sq,
    no_pair_list,
    outgrown,
    pair_list,
    pair_list_pays,
    use_cells,
)
from lagav_env.params import SwarmParams
from lagav_env.state import (
    CBF_INFEASIBLE,
    MAX_CLOSE,
    MAX_DV,
    MAX_DV_T,
    MAX_EXCESS,
    MAX_RATIO,
    MIN_DIST,
    MIN_DIST_T,
    MODE_ADDITIVE,
    MODE_CBF,
    MODE_FORCE,
    MODE_LAW,
    MODE_TANK,
    NEAREST,
    SHIELD_ACTIVE,
    SHIELD_DELTA,
    V_LAST,
    W_START,
    Diagnostics,
    KernelConfig,
    SwarmState,
)
from lagav_env.vehicles import acceleration, kinetic_energy, mass_times


@njit_inline
def _norm(x):
    s = 0.0
    for k in range(x.shape[0]):
        s += x[k] * x[k]
    return math.sqrt(s)


@njit_inline
def implicit_objective(kind, vp, q, v, qo, i, u, uo, mubar, alpha, beta, dt, acc, z):
    """Backward-Euler objective force of eq. (4) for agent ``i``; updates ``u``, ``uo`` (n,) in place.

    Let ``z = q + dt (v + dt M^{-1}(u - u^o - C v)) - q^o`` be where the step would end, relative
    to ``q^o``, without ``u^o``. If ``||M z|| <= dt^2 mubar beta`` (the radius of the
    subdifferential of ``mubar V^o`` at its apex), ``u^o = -M z / dt^2`` and the step ends on
    ``q^o``. Otherwise ``u^o = -mubar dV^o/dq`` evaluated at ``q^o + z``, which cannot carry the agent
    across the apex. As ``dt -> 0`` both tend to eq. (4) at the state. ``acc``, ``z``: scratch (n,).
    Returns whether the step lands.
    """
    n = q.shape[1]
    for k in range(n):
        z[k] = u[k] - uo[k]
    acceleration(kind, vp, q, v, i, z, acc)
    for k in range(n):
        z[k] = q[i, k] + dt * (v[i, k] + dt * acc[k]) - qo[i, k]
    mass_times(kind, vp, q, i, z, acc)
    lands = _norm(acc) <= dt * dt * mubar * beta
    if lands:
        for k in range(n):
            acc[k] = -acc[k] / (dt * dt)
    else:
        d = _norm(z)
        scale = -mubar * objective_scale(d, alpha, beta)
        for k in range(n):
            acc[k] = scale * z[k]
    for k in range(n):
        u[k] += acc[k] - uo[k]
        uo[k] = acc[k]
    return lands


@njit_inline
def tank_scale(v, v_free, dv, uL, kappa, mubar, refill, level, dt):
    """Largest ``s`` in [0, 1] for which the tank can pay for the objective force ``s u^L`` this step.

    Semi-implicit Euler gives ``v+ = v_free + s dv`` (``v_free``: the step without ``u^L``,
    ``dv = dt M^{-1} u^L``). The tank pays the work of ``s u^L`` and is refilled by the share
    ``refill`` of the damping's dissipation, both over the integrator's own step:
    ``spend(s) = dt / mubar [s u^L - refill kappa v] . (v + v+(s)) / 2``, a quadratic
    ``a s^2 + b s + c`` with ``a >= 0``. Returns 1 if ``spend(1) <= level``, else the largest root
    of ``spend(s) = level`` in [0, 1): the affordable scales form an interval, which may start
    above 0 when ``s = 0`` overdraws (the damping's discrete work is positive when the velocity
    reverses within the step) and a braking ``u^L`` pays that back; 0 when no scale is affordable.
    """
    a = 0.0
    b = 0.0
    c = 0.0
    for k in range(v.shape[0]):
        mean = 0.5 * (v[k] + v_free[k])
        a += 0.5 * uL[k] * dv[k]
        b += uL[k] * mean - 0.5 * refill * kappa * v[k] * dv[k]
        c -= refill * kappa * v[k] * mean
    a *= dt / mubar
    b *= dt / mubar
    c = c * dt / mubar - level
    if a + b + c <= 0.0:
        return 1.0
    if a > 0.0:
        disc = b * b - 4.0 * a * c  # >= 0 when f(0) = c <= 0
        root = (-b + math.sqrt(max(disc, 0.0))) / (2.0 * a)  # the larger root
        if c > 0.0 and (b >= 0.0 or disc < 0.0 or root >= 1.0):  # f > 0 on all of [0, 1]
            return 0.0
        return root  # below 1, since f(1) > 0
    if c > 0.0:  # f linear and f(0) > 0, f(1) > 0
        return 0.0
    return -c / b  # f(0) <= 0 < f(1) and f linear: b > 0


@njit_leaf
def _swarm_energy(q, v, store, ag, pair_sum):
    """``W = V^a + sum_i (T_i + q_i'^T M_i q_i' / (2 mubar_i))`` of the tank shield, given ``V^a``."""
    W = pair_sum
    for i in range(q.shape[0]):
        W += store[i] + kinetic_energy(ag.kind[i], ag.vp, q, v, i) / ag.mubar[i]
    return W


@njit(cache=True)
def tank_energy(q, v, store, ag, cfg):
    """``W`` of the tank shield at one state: :func:`_swarm_energy` with ``V^a`` summed over pairs."""
    N, n = q.shape
    pair_sum = avoidance_sum(
        q, cfg.R, cfg.h, cfg.r, np.empty((N, n)), np.empty(N), np.empty(N, dtype=np.int64)
    )
    return _swarm_energy(q, v, store, ag, pair_sum)


@njit_leaf
def _own_objective(q, qo, i, ag):
    """Agent i's ``V^o_i`` (eq. 5) at its position and set-point."""
    d = 0.0
    for k in range(q.shape[1]):
        d += (q[i, k] - qo[i, k]) ** 2
    return objective_value(math.sqrt(d), ag.alpha[i], ag.beta[i])


@njit_leaf
def _note_energy(W, t, dt, diag):
    """Fold the energy ``W`` (V of eq. (18) for the law) of the state at time ``t``, a step of
    ``dt`` after the last one noted, into ``diag``."""
    if math.isnan(diag[W_START]):
        diag[W_START] = W
    if W - diag[V_LAST] > diag[MAX_DV]:  # False while V_LAST is NaN
        diag[MAX_DV] = W - diag[V_LAST]
        diag[MAX_DV_T] = t - dt
    diag[MAX_EXCESS] = max(diag[MAX_EXCESS], W - diag[W_START])
    diag[V_LAST] = W


@njit(cache=True)
def advance(
    q, v, qo, store, goal, goal_vel, u_ext, t0, dt, n_steps, ag, cfg, store_cap, diag, counts, window,
    sensor, qh, vh, clock, threads,
):  # fmt: skip
    """Advance one swarm ``n_steps`` steps in place (see module docstring).

    ``cfg.mode`` (:data:`MODES`) picks where agent i's force comes from; ``u^a_i`` is eq. (9) and
    everything is evaluated at every step, the pair terms from what each agent reads of its
    neighbours through ``sensor`` (:mod:`lagav_env.control.faults`; with ``PERFECT``, the true
    states) and everything else from the true states:

    * ``MODE_LAW``: the law (3), set-point ``qo`` progressing toward ``goal`` (the goal at ``t0``,
      moving at ``goal_vel`` over the call) by eq. (6) or, with ``cfg.banked``, by the banked rule
      with the banks in ``store`` (capped at ``store_cap``); the set-point shield sets ``goal`` to the
      policy's waypoints. The energy is ``V`` of eq. (18) plus the banks.
    * ``MODE_FORCE``: the external force ``u_ext`` (N, n) held over the call; no energy is tracked.
    * ``MODE_TANK``: ``u = s u^L + u^a - kappa q'`` with ``u^L = u_ext`` projected into
      ``||u^L|| <= mubar beta`` and ``s`` from :func:`tank_scale`; the tanks ``store`` (N,) are
      debited with the work of ``s u^L`` and credited with ``cfg.refill`` of the damping's
      dissipation, capped at ``store_cap``. The energy is the tank shield's ``W``
      (:func:`_swarm_energy`).
    * ``MODE_ADDITIVE``: ``u = u_ext + u^a - kappa q'`` (then the actuator limit): no guarantee;
      ``W`` is tracked with empty tanks, for comparison.
    * ``MODE_CBF``: ``u`` is the CBF-QP's force (:func:`lagav_env.control.cbf.cbf_forces`, double
      integrators only): the nearest force to ``u^L = u_ext`` with ``||u|| <= mu`` that keeps
      ``h_ij' >= -gamma h_ij^3`` for every neighbour within R, or maximum braking when no force
      does; no avoidance term, no damping, no energy tracked. Every agent's QP is solved from the
      step's starting state before any agent moves.

    Sensing: ``clock`` (1,) counts the run's kernel steps (the generator's step coordinate) and
    ``qh``, ``vh`` (delay + 1, N, n) are the history rings of a delayed sensor (unused without delay).

    On the cell list the steps of a slow enough swarm read their pairs from a Verlet list built at
    the call's start and rebuilt when an agent has moved half its skin, and the cell list again
    once the list lasts fewer than ``LIST_MIN_STEPS`` steps (:mod:`lagav_env.neighbors`); a swarm
    too fast for the list takes its first step's nearest distances at any range and skips, at the
    later steps, the agents that cannot have come within reach since (:func:`_mark_lonely`). The
    state the call ends in is evaluated on a fresh grid (its nearest distances at any range).
    ``threads > 1`` spreads the pair terms and the agents' steps over that many threads (never from
    inside a parallel region: :func:`agent_threads`); the results are the same bits.

    Accumulators, updated in place: ``diag`` (7,) for the whole run, slots ``MIN_DIST, MIN_DIST_T``
    (smallest pair distance and its time), ``V_LAST`` (the energy at the start of the last step,
    NaN before the first), ``MAX_DV, MAX_DV_T`` (largest one-step increase of the energy and the
    time it started), ``W_START`` (the first energy evaluated) and ``MAX_EXCESS`` (the largest
    energy above it: what a certificate's margin must cover); ``counts`` (N, 2) adds saturated
    steps and deadlock-escape steps; ``window`` (N, 6) keeps, per agent, over the states the call
    moves through (every step's end, ``t0 < t <= t0 + n dt``), its smallest distance to another
    agent (``NEAREST``; distances of ``max(R, r)`` and more only at the state the call ends in, as
    in ``MIN_DIST``: :func:`lagav_env.control.law.avoidance_sum` without ``far``) and the most
    agents inside its avoidance region at once (``MAX_CLOSE``),
    and over its steps its largest ``||u_i|| / mu_i`` before the actuator limit (``MAX_RATIO``),
    whether the shield overrode the policy (``SHIELD_ACTIVE``: the tank scaled a non-zero ``u^L``
    back, the additive filter's avoidance term acted or its clip bound, the CBF-QP moved ``u^L``
    or was infeasible, or eq. (6) held the set-point back) and by how much at most
    (``SHIELD_DELTA``: ``(1 - s) ||u^L|| / mu``; ``||u - u_ext|| / mu`` (additive, cbf); metres held
    back), and the number of its steps whose CBF-QP was infeasible (``CBF_INFEASIBLE``); the caller
    resets it. The distances of the state the call starts from are not counted (see
    :meth:`Diagnostics.note_state` for a run's initial state).
    """
    N, n = q.shape
    uo = np.empty((N, n))
    ua = np.empty((N, n))
    u = np.empty((N, n))
    nearest = np.empty(N)
    close = np.empty(N, dtype=np.int64)
    w = scratch_for(n)
    mode = cfg.mode
    law = mode == MODE_LAW
    banked = law and cfg.banked
    shielded_force = mode == MODE_TANK or mode == MODE_ADDITIVE
    cbf = mode == MODE_CBF
    rows = N if cbf else 0  # the CBF-QP's scratch: rows, statuses and forces of the whole swarm
    qp_keep, qp_sub, qp_work = qp_scratch(rows)
    qp_G = np.empty((rows, n))
    qp_c = np.empty(rows)
    qp_status = np.empty(rows, dtype=np.int64)
    u_cbf = np.empty((rows, n))
    own = np.empty(N)  # banked: agent i's own part of V (eq. 18), V^o_i + q_i'^T M_i q_i' / (2 mubar_i)
    if banked:
        for i in range(N):
            own[i] = _own_objective(q, qo, i, ag) + kinetic_energy(ag.kind[i], ag.vp, q, v, i) / ag.mubar[i]
    faulty = not is_perfect(sensor)
    reach = max(cfg.R, cfg.r)
    pairs = pair_list(q, reach) if pair_list_pays(v, dt, reach) else no_pair_list()
    listed = pairs[0].shape[0] > 0  # the inner steps' neighbours (none: the cell list or all pairs)
    built = 0
    # a swarm too fast for the list: the first step finds every agent's nearest at any range, and a
    # later step skips the agents that cannot have come within reach since (_mark_lonely)
    lonely = np.zeros(N if not listed and use_cells(N, n) else 0, dtype=np.bool_)
    q_start = q.copy()
    nearest_start = np.empty(N)
    t = t0
    for step in range(n_steps):
        tick = clock[0]
        if sensor.delay > 0:
            record(q, v, qh, vh, tick)
        if listed and step > 0 and outgrown(q, pairs, reach):
            listed = step - built >= LIST_MIN_STEPS  # else the swarm sped up: the cell list from here
            pairs = pair_list(q, reach) if listed else no_pair_list()
            built = step
        if lonely.shape[0] and step > 0:
            _mark_lonely(q, q_start, nearest_start, reach, lonely)
        if law:
            pair_sum = _pair_terms(q, cfg, ua, nearest, close, pairs, lonely, step, threads)
            V = law_from_pairs(q, v, qo, ag, uo, ua, u, pair_sum)
            _note_energy(V + store.sum(), t, dt, diag)
            if faulty:  # the avoidance term from the readings: u = u^o + u^a~ - kappa q'
                perceived_avoidance(q, v, qh, vh, tick, sensor, cfg.R, cfg.h, ua)
                for i in range(N):
                    for k in range(n):
                        ua[i, k] *= -ag.mubar[i]
                        u[i, k] = uo[i, k] + ua[i, k] - ag.kappa[i] * v[i, k]
        else:
            # MODE_FORCE reads the pair terms for the distances alone, and the call's first state was
            # noted by the call before it: skipped there, unless the lonely-agent skip needs its nearest
            pair_sum = 0.0
            if step > 0 or mode != MODE_FORCE or lonely.shape[0]:
                pair_sum = _pair_terms(q, cfg, ua, nearest, close, pairs, lonely, step, threads)
            if shielded_force:
                _note_energy(_swarm_energy(q, v, store, ag, pair_sum), t, dt, diag)
                if faulty:
                    perceived_avoidance(q, v, qh, vh, tick, sensor, cfg.R, cfg.h, ua)
            elif cbf:  # every agent's QP from the step's starting state
                cbf_forces_sensed(
                    q, v, u_ext, ag.mu, ag.vp[:, 0], cfg.R, cfg.r, cfg.cbf_gamma, dt, u_cbf, qp_status,
                    qp_G, qp_c, qp_keep, qp_sub, qp_work, w.acc, w.dv, sensor, qh, vh, tick,
                )  # fmt: skip
        clock[0] = tick + 1
        if step > 0:  # the call's first state closed the previous call (or is the run's start)
            _note_distances(nearest, close, t, diag, window)
        elif lonely.shape[0]:
            nearest_start[:] = nearest
        tau = t + dt - t0
        if threads > 1:
            _step_agents_threaded(
                threads, q, v, qo, uo, ua, u, u_ext, store, store_cap, own, goal, goal_vel, tau, u_cbf,
                qp_status, ag, cfg, dt, counts, window,
            )  # fmt: skip
        elif mode == MODE_FORCE:  # _step_agents' own arrays would cost more to pass than this mode's step
            _force_agents(
                np.int64(0), N, q, v, u_ext, ag.mu, ag.kind, ag.vp, dt, counts, window, w.force, w.acc
            )
        else:  # bounds typed int64, as the threaded call's: a literal 0 would compile the loop again
            _step_agents(
                np.int64(0), N, q, v, qo, uo, ua, u, u_ext, store, store_cap, own, goal, goal_vel, tau,
                u_cbf, qp_status, ag, cfg, dt, counts, window, w,
            )  # fmt: skip
        t = t0 + (step + 1) * dt
    # the state the call ends in: its distances, and its energy for the excess (V_LAST is left to
    # the next call's first step, which evaluates the same state)
    if law:
        W = control_law(q, v, qo, ag, cfg, uo, ua, u, nearest, close, True, threads) + store.sum()
    else:
        pair_sum = avoidance_sum(q, cfg.R, cfg.h, cfg.r, ua, nearest, close, True, threads)
        W = _swarm_energy(q, v, store, ag, pair_sum)
    if law or shielded_force:
        diag[MAX_EXCESS] = max(diag[MAX_EXCESS], W - diag[W_START])
        if W - diag[V_LAST] > diag[MAX_DV]:  # the call's last step (the next call sees it again)
            diag[MAX_DV] = W - diag[V_LAST]
            diag[MAX_DV_T] = t - dt
    _note_distances(nearest, close, t, diag, window)


@njit(cache=True, inline="always")
def _pair_terms(q, cfg, grad_sum, nearest, close, pairs, lonely, step, threads):
    """:func:`lagav_env.control.law.avoidance_sum` without ``far`` at one of :func:`advance`'s steps,
    the same bits on every path: a swarm too small for the cell list by the all-pairs loop; over the
    pair list ``pairs`` when it has rows; else, with a ``lonely`` mask (the cell list), at the first
    step with ``far`` (its exact nearest distances let the later steps skip agents:
    :func:`_mark_lonely`), at later steps skipping the marked agents; else plainly. Inlined into
    :func:`advance`, so that a small swarm's step calls the leaf with no compiled call that counts
    references in between (at N = 12 that call cost a sixth as much as the loop)."""
    R, h, r = cfg.R, cfg.h, cfg.r
    if not use_cells(q.shape[0], q.shape[1]):
        return avoidance_sum_pairs(q, R, h, r, grad_sum, nearest, close, np.bool_(False))
    if pairs[0].shape[0] > 0:
        return avoidance_sum_listed(q, R, h, r, grad_sum, nearest, close, pairs, threads)
    if lonely.shape[0] == 0:
        return avoidance_sum(q, R, h, r, grad_sum, nearest, close, False, threads)
    if step == 0:
        return avoidance_sum(q, R, h, r, grad_sum, nearest, close, True, threads)
    return avoidance_sum_sparse(q, R, h, r, grad_sum, nearest, close, lonely, threads)


@njit_leaf
def _mark_lonely(q, q_start, nearest_start, reach, lonely):
    """Mark the agents that can have nobody within ``reach``: a pair's distance has changed since
    ``q_start`` by at most the two agents' displacements, so agent i, nearest ``nearest_start[i]``
    to another at the start, is alone within reach while that exceeds ``reach + |dq_i| + max_j
    |dq_j|`` (with ``SLACK`` for rounding)."""
    N = q.shape[0]
    farthest = 0.0
    for i in range(N):
        farthest = max(farthest, moved_sq(q, q_start, i))
    farthest = math.sqrt(farthest)
    for i in range(N):
        lonely[i] = nearest_start[i] > (reach + math.sqrt(moved_sq(q, q_start, i)) + farthest) * (1.0 + SLACK)


#: Agent i's work vectors in one step of :func:`advance`, each (n,), named by what they hold:
#: ``force`` (the force u_i being built), ``objective`` (the law's u^o_i), ``policy`` (the policy's
#: u^L_i), ``total`` (the tank's u_i + u^L_i), ``acc`` (an acceleration), ``dv`` (a velocity change,
#: or a second acceleration), ``free`` (the tank's v+ without u^L), ``old`` (v_i at the step's
#: start), ``target`` (where the set-point heads), ``lead``, ``lead_work`` (the lead point and its
#: scratch) and ``rotation`` (2, n), eq. (22)'s scratch.
Scratch = namedtuple("Scratch", "force objective policy total acc dv free old target lead lead_work rotation")


@njit(cache=True)
def scratch_for(n):
    """A :data:`Scratch` for vehicles in ``n`` dimensions: rows of one allocation."""
    rows = np.empty((13, n))
    return Scratch(
        rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6], rows[7], rows[8], rows[9], rows[10],
        rows[11:13],
    )  # fmt: skip


@njit_leaf
def _step_agents(
    lo, hi, q, v, qo, uo, ua, u, u_ext, store, store_cap, own, goal, goal_vel, tau, u_cbf, qp_status, ag,
    cfg, dt, counts, window, w,
):  # fmt: skip
    """One step of agents ``lo <= i < hi`` (:func:`advance`, after the pair terms): each agent's
    force by ``cfg.mode``, the actuator limit and eq. (1), then its tank or its set-point. Agent i
    reads and writes only row i of the arrays (the pair terms ``ua`` and the CBF-QP's forces were
    computed before any agent moved), so any split of the agents gives the same bits."""
    n = q.shape[1]
    mode = cfg.mode
    if mode == MODE_FORCE:
        _force_agents(lo, hi, q, v, u_ext, ag.mu, ag.kind, ag.vp, dt, counts, window, w.force, w.acc)
        return
    law = mode == MODE_LAW
    for i in range(lo, hi):
        speed_sq = 0.0
        for k in range(n):
            speed_sq += v[i, k] ** 2
            w.old[k] = v[i, k]
        escape = False
        s = 1.0
        if law:
            escape = _law_force(q, v, qo, uo, ua, u, i, speed_sq, ag, cfg, dt, w)
        elif mode == MODE_TANK or mode == MODE_ADDITIVE:
            s = _shielded_force(q, v, ua, u_ext, store, i, ag, cfg, dt, window, w)
        else:
            _cbf_force(u_ext, u_cbf, qp_status, i, ag, window, w)
        ratio = _actuate(
            q, v, ua, i, mode, ag.mu[i], ag.kind[i], ag.vp, dt, counts, window, w.force, w.acc, w.dv, w.policy
        )
        if mode == MODE_TANK:
            _pay_from_tank(v, store, store_cap, i, s, ratio, ag, cfg, dt, w)
        elif law:
            _progress_setpoint(
                q, v, qo, ua, store, store_cap, own, goal, goal_vel, tau, i, escape, speed_sq, ratio, ag,
                cfg, dt, counts, window, w,
            )  # fmt: skip


@njit_leaf
def _force_agents(lo, hi, q, v, u_ext, mu, kind, vp, dt, counts, window, force, acc):
    """``MODE_FORCE``'s step of agents ``lo <= i < hi``: the external force ``u_ext[i]`` through
    :func:`_actuate` (``force``, ``acc``: scratch (n,); the mode reads no ``ua``, ``dv``, ``policy``)."""
    for i in range(lo, hi):
        for k in range(q.shape[1]):
            force[k] = u_ext[i, k]
        _actuate(q, v, u_ext, i, MODE_FORCE, mu[i], kind[i], vp, dt, counts, window, force, acc, acc, force)


@njit(cache=True, parallel=True)
def _step_agents_threaded(
    threads, q, v, qo, uo, ua, u, u_ext, store, store_cap, own, goal, goal_vel, tau, u_cbf, qp_status, ag,
    cfg, dt, counts, window,
):  # fmt: skip
    """:func:`_step_agents` of the whole swarm in ``threads`` runs of consecutive agents, one per
    thread, each with its own :data:`Scratch`."""
    N, n = q.shape
    for c in prange(threads):
        _step_agents(
            c * N // threads, (c + 1) * N // threads, q, v, qo, uo, ua, u, u_ext, store, store_cap, own, goal,
            goal_vel, tau, u_cbf, qp_status, ag, cfg, dt, counts, window, scratch_for(n),
        )  # fmt: skip


@njit_inline
def _law_force(q, v, qo, uo, ua, u, i, speed_sq, ag, cfg, dt, w):
    """``MODE_LAW``: agent i's force of eq. (3) into ``w.force`` (its objective term taken implicitly
    with ``cfg.implicit_objective``, :func:`implicit_objective`); returns whether the deadlock test
    of eq. (22) holds."""
    n = q.shape[1]
    uo_sq = 0.0
    ua_sq = 0.0
    uoa_sq = 0.0
    for k in range(n):
        uo_sq += uo[i, k] ** 2
        ua_sq += ua[i, k] ** 2
        uoa_sq += (uo[i, k] + ua[i, k]) ** 2
        w.force[k] = u[i, k]
        w.objective[k] = uo[i, k]
    escape = cfg.deadlock_escape and near_deadlock(
        math.sqrt(speed_sq), math.sqrt(uo_sq), math.sqrt(ua_sq), math.sqrt(uoa_sq), ag.delta[i], ag.upsilon[i]
    )
    if cfg.implicit_objective:
        implicit_objective(
            ag.kind[i], ag.vp, q, v, qo, i, w.force, w.objective, ag.mubar[i], ag.alpha[i], ag.beta[i], dt,
            w.acc, w.dv,
        )  # fmt: skip
    return escape


@njit_inline
def _shielded_force(q, v, ua, u_ext, store, i, ag, cfg, dt, window, w):
    """``MODE_TANK`` / ``MODE_ADDITIVE``: ``w.force = s u^L + u^a - kappa q'`` with ``w.policy = u^L``
    (the tank's ``u^L`` projected into ``||u^L|| <= mubar beta``, ``s`` from :func:`tank_scale`; the
    additive filter's ``s = 1``); returns ``s``."""
    n = q.shape[1]
    for k in range(n):
        w.policy[k] = u_ext[i, k]
        w.force[k] = -ag.mubar[i] * ua[i, k] - ag.kappa[i] * v[i, k]  # eq. (9) and damping
    if cfg.mode != MODE_TANK:
        for k in range(n):
            w.force[k] += w.policy[k]
        return 1.0
    cap = ag.mubar[i] * ag.beta[i] / max(_norm(w.policy), ag.mubar[i] * ag.beta[i])
    for k in range(n):
        w.policy[k] *= cap
        w.total[k] = w.force[k] + w.policy[k]
    # the step is affine in the force: v+ = v_free + dt M^{-1} u^L
    acceleration(ag.kind[i], ag.vp, q, v, i, w.force, w.acc)
    acceleration(ag.kind[i], ag.vp, q, v, i, w.total, w.dv)
    for k in range(n):
        w.free[k] = v[i, k] + dt * w.acc[k]
        w.dv[k] = dt * (w.dv[k] - w.acc[k])
    s = tank_scale(w.old, w.free, w.dv, w.policy, ag.kappa[i], ag.mubar[i], cfg.refill, store[i], dt)
    delta = (1.0 - s) * _norm(w.policy) / ag.mu[i]
    if delta > 0.0:
        window[i, SHIELD_ACTIVE] = 1.0
    window[i, SHIELD_DELTA] = max(window[i, SHIELD_DELTA], delta)
    for k in range(n):
        w.force[k] += s * w.policy[k]
    return s


@njit_inline
def _cbf_force(u_ext, u_cbf, qp_status, i, ag, window, w):
    """``MODE_CBF``: agent i's force is its CBF-QP's; the window notes the override and infeasibility."""
    n = u_ext.shape[1]
    for k in range(n):
        w.force[k] = u_cbf[i, k]
        w.dv[k] = w.force[k] - u_ext[i, k]
    delta = _norm(w.dv) / ag.mu[i]
    if qp_status[i] == INFEASIBLE:
        window[i, CBF_INFEASIBLE] += 1.0
    if delta > 0.0 or qp_status[i] == INFEASIBLE:
        window[i, SHIELD_ACTIVE] = 1.0
    window[i, SHIELD_DELTA] = max(window[i, SHIELD_DELTA], delta)


@njit_inline
def _actuate(q, v, ua, i, mode, mu, kind, vp, dt, counts, window, force, acc, dv, policy):
    """The path every mode shares: the actuator limit of eq. (2) on ``force`` (noted in the window
    and counted), then eq. (1) by semi-implicit Euler. Returns ``||u_i|| / mu_i`` before the limit."""
    n = q.shape[1]
    ratio = _norm(force) / mu
    if mode == MODE_CBF:
        ratio = min(ratio, 1.0)  # the QP keeps ||u|| <= mu: above only by rounding
    window[i, MAX_RATIO] = max(window[i, MAX_RATIO], ratio)
    if ratio > 1.0:
        for k in range(n):
            force[k] /= ratio
        counts[i, 0] += 1
    if mode == MODE_ADDITIVE:
        avoid = 0.0
        for k in range(n):
            dv[k] = force[k] - policy[k]
            avoid += ua[i, k] ** 2
        if avoid > 0.0 or ratio > 1.0:  # the avoidance term acted or the clip bound
            window[i, SHIELD_ACTIVE] = 1.0
        window[i, SHIELD_DELTA] = max(window[i, SHIELD_DELTA], _norm(dv) / mu)
    acceleration(kind, vp, q, v, i, force, acc)
    for k in range(n):
        v[i, k] += dt * acc[k]
        q[i, k] += dt * v[i, k]
    return ratio


@njit_inline
def _pay_from_tank(v, store, store_cap, i, s, ratio, ag, cfg, dt, w):
    """``MODE_TANK``: debit agent i's tank with the work of the applied ``s u^L`` over the step and
    credit it with the share ``cfg.refill`` of the damping's, floored at 0 and capped."""
    work = 0.0
    damping = 0.0
    scale = 1.0 / max(ratio, 1.0)
    for k in range(v.shape[1]):
        mean = 0.5 * (w.old[k] + v[i, k])
        work += s * w.policy[k] * scale * mean
        damping += ag.kappa[i] * w.old[k] * scale * mean
    level = store[i] - dt * (work - cfg.refill * damping) / ag.mubar[i]
    store[i] = min(max(level, 0.0), store_cap[i])


@njit_leaf
def _progress_setpoint(
    q, v, qo, ua, store, store_cap, own, goal, goal_vel, tau, i, escape, speed_sq, ratio, ag, cfg, dt,
    counts, window, w,
):  # fmt: skip
    """``MODE_LAW``: move agent i's set-point after its step: the rotation of eq. (22) when
    ``escape``, else toward the goal at ``t0 + tau`` by eq. (6), or with ``cfg.banked`` toward its
    lead point as far as its bank pays, after crediting the bank with what the agent dissipated
    (module docstring); the window notes how far the rule held the set-point back."""
    n = q.shape[1]
    banked = cfg.banked
    level = 0.0
    vo = 0.0
    kinetic = 0.0
    if banked:  # credit what agent i dissipated: its own energy's fall plus its avoidance work
        work = 0.0
        for k in range(n):
            work += ua[i, k] * 0.5 * (w.old[k] + v[i, k])
        vo = _own_objective(q, qo, i, ag)  # at the old set-point
        kinetic = kinetic_energy(ag.kind[i], ag.vp, q, v, i) / ag.mubar[i]
        credit = own[i] - vo - kinetic + dt * work / (ag.mubar[i] * max(ratio, 1.0))
        level = max(store[i] + (cfg.refill * credit if credit > 0.0 else credit), 0.0)
    if escape:
        if deadlock_rotate(q, qo, i, ag.kappa_o[i], dt, w.rotation) > 0.0:
            counts[i, 1] += 1
        if banked:  # the rotation keeps ||q_i - q^o_i|| up to rounding: evaluate it anyway
            vo = _own_objective(q, qo, i, ag)
    else:
        for k in range(n):
            w.target[k] = goal[i, k] + tau * goal_vel[i, k]
        if banked:
            for k in range(n):
                w.force[k] = ua[i, k]  # the avoidance direction lead_target reads
            scale = ag.mubar[i] * ag.beta[i]  # the objective's largest force
            lead_target(
                q, w.target, i, w.force, ag.lead[i], ag.crowd_lead[i], ag.turn[i], ag.keep_right[i], scale,
                w.lead, w.lead_work,
            )  # fmt: skip
            for k in range(n):
                w.target[k] = w.lead[k]
        gap = 0.0
        for k in range(n):
            gap += (w.target[k] - qo[i, k]) ** 2
        if banked:
            level, moved, vo = bank_step(
                q, qo, i, w.target, level, vo, ag.kappa_o[i], ag.alpha[i], ag.beta[i], dt
            )  # fmt: skip
        else:
            budget = dissipation_budget(speed_sq, ag.mubar[i], ag.kappa[i], ag.eps_setpoint[i], dt)
            moved = setpoint_step(q, qo, i, w.target, budget, ag.kappa_o[i], ag.alpha[i], ag.beta[i], dt)
        held = math.sqrt(gap) * -math.expm1(-ag.kappa_o[i] * dt) - moved  # the budget held it back
        if held > 1e-12 * (1.0 + math.sqrt(gap)):
            window[i, SHIELD_ACTIVE] = 1.0
            window[i, SHIELD_DELTA] = max(window[i, SHIELD_DELTA], held)
    if banked:
        store[i] = min(level, store_cap[i])
        own[i] = vo + kinetic


@njit_leaf
def _note_distances(nearest, close, t, diag, window):
    """Fold one state's per-agent nearest distances and close counts (at time t) into the accumulators."""
    for i in range(nearest.shape[0]):
        if nearest[i] < diag[MIN_DIST]:
            diag[MIN_DIST] = nearest[i]
            diag[MIN_DIST_T] = t
        window[i, NEAREST] = min(window[i, NEAREST], nearest[i])
        window[i, MAX_CLOSE] = max(window[i, MAX_CLOSE], close[i])


def agent_threads(N: int, n: int) -> int:
    """Threads for the agents of one swarm of ``N`` agents in ``n`` dimensions (the ``threads`` of
    :func:`advance`): numba's from :data:`~lagav_env._jit.PARALLEL_MIN_AGENTS` agents on the cell
    list, else 1."""
    if N >= PARALLEL_MIN_AGENTS and use_cells(N, n):
        return get_num_threads()
    return 1


@njit(cache=True, parallel=True)
def advance_batch(
    q, v, qo, store, goal, goal_vel, u_ext, t0, dt, n_steps, ag, cfg, store_cap, diag, counts, window,
    sensor, qh, vh, clock, threads,
):  # fmt: skip
    """:func:`advance` over a batch of B swarms of the same agents: every array gains a leading axis
    B, ``t0`` too (B,); ``ag``, ``cfg``, ``sensor`` are shared. The swarms are independent, so the
    result is :func:`advance` of each, bit for bit. From :data:`PARALLEL_MIN_SWARMS` swarms on they
    are spread over numba's threads; fewer are stepped one after the other, each swarm's agents on
    ``threads`` threads (:func:`agent_threads`)."""
    if q.shape[0] < PARALLEL_MIN_SWARMS:
        for b in range(q.shape[0]):
            advance(
                q[b], v[b], qo[b], store[b], goal[b], goal_vel[b], u_ext[b], t0[b], dt, n_steps, ag, cfg,
                store_cap[b], diag[b], counts[b], window[b], sensor, qh[b], vh[b], clock[b], threads,
            )  # fmt: skip
        return
    for b in prange(q.shape[0]):  # one thread a swarm, typed int64 (a literal 1 compiles advance again)
        advance(
            q[b], v[b], qo[b], store[b], goal[b], goal_vel[b], u_ext[b], t0[b], dt, n_steps, ag, cfg,
            store_cap[b], diag[b], counts[b], window[b], sensor, qh[b], vh[b], clock[b], np.int64(1),
        )  # fmt: skip


@njit(cache=True)
def evaluate(q, v, qo, ag, cfg):
    """The law (3) and ``V`` (18) at one state: ``(u, uo, ua, V, nearest, close)`` (:func:`control_law`)."""
    N, n = q.shape
    uo = np.empty((N, n))
    ua = np.empty((N, n))
    u = np.empty((N, n))
    nearest = np.empty(N)
    close = np.empty(N, dtype=np.int64)
    V = control_law(q, v, qo, ag, cfg, uo, ua, u, nearest, close)
    return u, uo, ua, V, nearest, close


def run_steps(
    params: SwarmParams,
    state: SwarmState,
    dt: float,
    n_steps: int,
    diagnostics: Diagnostics,
    cfg: KernelConfig,
    goal: np.ndarray | None = None,
    goal_vel: np.ndarray | None = None,
    u_ext: np.ndarray | None = None,
    sensor: Sensor = PERFECT,
) -> None:
    """Advance ``state`` (in place, ``state.t``, ``state.store`` and the sensor's history too) by
    ``n_steps`` steps of ``dt``.

    ``goal``/``goal_vel`` drive the set-points in ``MODE_LAW``; ``u_ext`` is the held force of the
    other modes. Missing ones are zero. ``sensor`` (:func:`lagav_env.control.faults.sensor_faults`)
    is what the pair terms read; a delayed one needs ``state.start_sensing(sensor.delay)`` first.
    """
    if state.qh.shape[0] != sensor.delay + 1:
        raise ValueError(
            f"the state keeps {state.qh.shape[0] - 1} past kernel steps but the sensor is {sensor.delay} "
            "steps late: call state.start_sensing(sensor.delay) when the run starts"
        )
    goal, goal_vel, u_ext = (
        _held_input(name, x, state.q.shape)
        for name, x in (("goal", goal), ("goal_vel", goal_vel), ("u_ext", u_ext))
    )
    advance(
        state.q, state.v, state.qo, state.store, goal, goal_vel, u_ext,
        state.t, dt, n_steps, params.kernel, cfg, state.store_cap,
        diagnostics.diag, diagnostics.counts, diagnostics.window, sensor, state.qh, state.vh, state.clock,
        agent_threads(*state.q.shape),
    )  # fmt: skip
    state.t += n_steps * dt


def _held_input(name: str, value: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    """One of :func:`run_steps`' held inputs as the kernel takes it: zeros for None, else a writable
    C-ordered float64 (N, n) array (copied if it is not one: the kernel is compiled once for each
    array type it is given, and a read-only goal would compile it again)."""
    if value is None:
        return np.zeros(shape)
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (agents, dimensions), got {arr.shape}")
    if not (arr.flags.c_contiguous and arr.flags.writeable):
        arr = np.array(arr, order="C")
    return arr
