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
4. advance the set-point by the discrete eq. (6) (budgeted, see
   :mod:`lagav_env.control.setpoint`) toward the goal at ``t + dt``, or by the exact rotation of
   eq. (22) when the deadlock test holds at the state of step 1.

Diagnostics accumulate over every step: the smallest pair distance and its time, the largest
``||u_i|| / mu_i`` per agent (before the limit), the number of saturated steps, the steps in
deadlock escape, and the largest one-step increase of ``V`` (the discretisation error indicator:
in continuous time ``dV/dt <= 0``).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from lagav_env.control.law import avoidance_sum, control_law
from lagav_env.control.objective import objective_scale
from lagav_env.control.setpoint import deadlock_rotate, near_deadlock, setpoint_step
from lagav_env.params import SwarmParams
from lagav_env.vehicles import acceleration, mass_times

#: Default step (s); see README "Step-size study" for the convergence figures behind it.
DEFAULT_DT = 0.01
#: Integration methods. Both step eq. (1) by semi-implicit Euler and the set-point by the
#: budgeted eq. (6); ``"imex"`` takes the objective term implicitly (:func:`implicit_objective`),
#: ``"explicit"`` evaluates it at the state and lets ``V`` grow where the cone of ``V^o`` is crossed.
METHODS = {
    "imex": "semi-implicit Euler, implicit objective term",
    "explicit": "semi-implicit Euler, explicit objective term",
}
DEFAULT_METHOD = "imex"

#: Swarm-wide settings the kernel reads; ``mode`` is ``MODE_LAW`` or ``MODE_FORCE``.
KernelConfig = namedtuple("KernelConfig", "R h r deadlock_escape implicit_objective mode")
MODE_LAW = 0
MODE_FORCE = 1


@njit(cache=True)
def _norm(x):
    s = 0.0
    for k in range(x.shape[0]):
        s += x[k] * x[k]
    return math.sqrt(s)


@njit(cache=True)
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


# Slots of the run-level accumulator ``diag`` that :func:`advance` carries across calls.
MIN_DIST, MIN_DIST_T, V_LAST, MAX_DV, MAX_DV_T = range(5)
# Columns of the per-call, per-agent ``window``.
NEAREST, MAX_RATIO, MAX_CLOSE = range(3)


@njit(cache=True)
def advance(q, v, qo, goal, goal_vel, u_ext, t0, dt, n_steps, ag, cfg, diag, counts, window):
    """Advance one swarm ``n_steps`` steps in place (see module docstring).

    ``cfg`` (:class:`KernelConfig`) picks where the force comes from: ``MODE_LAW``, the paper's
    law (3) with set-point ``qo`` progressing toward ``goal`` (the goal at ``t0``, moving at
    ``goal_vel`` over the call); ``MODE_FORCE``, the external force ``u_ext`` (N, n) held over the
    call (``qo`` and the goals are then unused). ``ag`` is a :class:`lagav_env.params.KernelAgents`.

    Accumulators, updated in place: ``diag`` (5,) for the whole run, slots ``MIN_DIST, MIN_DIST_T``
    (smallest pair distance and its time), ``V_LAST`` (V at the start of the last step, NaN before
    the first), ``MAX_DV, MAX_DV_T`` (largest one-step increase of V and the time it started);
    ``counts`` (N, 2) adds saturated steps and deadlock-escape steps; ``window`` (N, 3) keeps, per
    agent, over the states the call moves through (every step's end, ``t0 < t <= t0 + n dt``), its
    smallest distance to another agent (``NEAREST``) and the most agents inside its avoidance
    region at once (``MAX_CLOSE``), and over its steps, its largest ``||u_i|| / mu_i`` before the
    actuator limit (``MAX_RATIO``); the caller resets it. The distances of the state the call starts
    from are not counted (see :meth:`Diagnostics.note_state` for a run's initial state).
    """
    N, n = q.shape
    uo = np.empty((N, n))
    ua = np.empty((N, n))
    u = np.empty((N, n))
    nearest = np.empty(N)
    close = np.empty(N, dtype=np.int64)
    acc = np.empty(n)
    g = np.empty(n)
    ui = np.empty(n)
    uoi = np.empty(n)
    scratch = np.empty((2, n))
    law = cfg.mode == MODE_LAW
    t = t0
    for step in range(n_steps):
        if law:
            V = control_law(q, v, qo, ag, cfg, uo, ua, u, nearest, close)
            if V - diag[V_LAST] > diag[MAX_DV]:  # False while V_LAST is NaN
                diag[MAX_DV] = V - diag[V_LAST]
                diag[MAX_DV_T] = t - dt
            diag[V_LAST] = V
        else:  # only the distances: V of eq. (18) says nothing about an external force
            avoidance_sum(q, cfg.R, cfg.h, cfg.r, ua, nearest, close)
        if step > 0:  # the call's first state closed the previous call (or is the run's start)
            _note_distances(nearest, close, t, diag, window)
        tau = t + dt - t0
        for i in range(N):
            speed_sq = 0.0
            for k in range(n):
                speed_sq += v[i, k] ** 2
            escape = False
            if law:
                uo_sq = 0.0
                ua_sq = 0.0
                uoa_sq = 0.0
                for k in range(n):
                    uo_sq += uo[i, k] ** 2
                    ua_sq += ua[i, k] ** 2
                    uoa_sq += (uo[i, k] + ua[i, k]) ** 2
                    ui[k] = u[i, k]
                    uoi[k] = uo[i, k]
                escape = cfg.deadlock_escape and near_deadlock(
                    math.sqrt(speed_sq), math.sqrt(uo_sq), math.sqrt(ua_sq), math.sqrt(uoa_sq),
                    ag.delta[i], ag.upsilon[i],
                )  # fmt: skip
                if cfg.implicit_objective:
                    implicit_objective(
                        ag.kind[i], ag.vp, q, v, qo, i, ui, uoi, ag.mubar[i], ag.alpha[i], ag.beta[i],
                        dt, acc, g,
                    )  # fmt: skip
            else:
                for k in range(n):
                    ui[k] = u_ext[i, k]
            ratio = _norm(ui) / ag.mu[i]
            window[i, MAX_RATIO] = max(window[i, MAX_RATIO], ratio)
            if ratio > 1.0:
                for k in range(n):
                    ui[k] /= ratio
                counts[i, 0] += 1
            acceleration(ag.kind[i], ag.vp, q, v, i, ui, acc)
            for k in range(n):
                v[i, k] += dt * acc[k]
                q[i, k] += dt * v[i, k]
            if not law:
                continue
            if escape:
                if deadlock_rotate(q, qo, i, ag.kappa_o[i], dt, scratch) > 0.0:
                    counts[i, 1] += 1
            else:
                for k in range(n):
                    g[k] = goal[i, k] + tau * goal_vel[i, k]
                setpoint_step(
                    q, qo, i, g, speed_sq, ag.mubar[i], ag.kappa[i], ag.eps_setpoint[i], ag.kappa_o[i],
                    ag.alpha[i], ag.beta[i], dt,
                )  # fmt: skip
        t = t0 + (step + 1) * dt
    avoidance_sum(q, cfg.R, cfg.h, cfg.r, ua, nearest, close)  # the state the call ends in
    _note_distances(nearest, close, t, diag, window)


@njit(cache=True)
def _note_distances(nearest, close, t, diag, window):
    """Fold one state's per-agent nearest distances and close counts (at time t) into the accumulators."""
    for i in range(nearest.shape[0]):
        if nearest[i] < diag[MIN_DIST]:
            diag[MIN_DIST] = nearest[i]
            diag[MIN_DIST_T] = t
        window[i, NEAREST] = min(window[i, NEAREST], nearest[i])
        window[i, MAX_CLOSE] = max(window[i, MAX_CLOSE], close[i])


@njit(cache=True)
def advance_batch(q, v, qo, goal, goal_vel, u_ext, t0, dt, n_steps, ag, cfg, diag, counts, window):
    """:func:`advance` over a batch: every array gains a leading axis B (``ag``, ``cfg`` shared)."""
    for b in range(q.shape[0]):
        advance(
            q[b], v[b], qo[b], goal[b], goal_vel[b], u_ext[b], t0, dt, n_steps, ag, cfg, diag[b], counts[b],
            window[b],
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


@dataclass
class SwarmState:
    """Positions ``q``, velocities ``v`` and set-points ``qo`` of a swarm, each ``(N, n)``."""

    q: np.ndarray
    v: np.ndarray
    qo: np.ndarray
    t: float = 0.0

    def copy(self) -> SwarmState:
        return SwarmState(self.q.copy(), self.v.copy(), self.qo.copy(), self.t)


@dataclass
class Diagnostics:
    """Run-level extremes that :func:`advance` accumulates over every step, for one swarm."""

    N: int
    diag: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)
    ratio_max: np.ndarray = field(init=False)
    window: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.diag = np.array([np.inf, 0.0, np.nan, 0.0, 0.0])
        self.counts = np.zeros((self.N, 2), dtype=np.int64)
        self.ratio_max = np.zeros(self.N)
        self.window = np.empty((self.N, 3))
        self.reset_window()

    def note_state(self, nearest: np.ndarray, t: float) -> None:
        """Count a state that no call of :func:`advance` moves into, such as a run's start."""
        k = int(np.argmin(nearest))
        if nearest[k] < self.diag[MIN_DIST]:
            self.diag[MIN_DIST], self.diag[MIN_DIST_T] = nearest[k], t

    def reset_window(self) -> None:
        self.window[:, NEAREST] = np.inf
        self.window[:, MAX_RATIO] = 0.0
        self.window[:, MAX_CLOSE] = 0.0

    def close_window(self) -> tuple[float, np.ndarray]:
        """Fold the last call's window into the run and return ``(min pair distance, max ratios)``."""
        d, ratios = float(self.window[:, NEAREST].min()), self.window[:, MAX_RATIO].copy()
        np.maximum(self.ratio_max, ratios, out=self.ratio_max)
        self.reset_window()
        return d, ratios

    def note_final(self, V_final: float, t_final: float, dt: float) -> None:
        """Account the last step's increase of V, into the state no later step evaluates."""
        if V_final - self.diag[V_LAST] > self.diag[MAX_DV]:
            self.diag[MAX_DV] = V_final - self.diag[V_LAST]
            self.diag[MAX_DV_T] = t_final - dt

    @property
    def min_pair_distance(self) -> float:
        return float(self.diag[MIN_DIST])

    @property
    def min_pair_distance_time(self) -> float:
        return float(self.diag[MIN_DIST_T])

    @property
    def max_lyapunov_increase(self) -> float:
        return float(self.diag[MAX_DV])

    @property
    def max_lyapunov_increase_time(self) -> float:
        return float(self.diag[MAX_DV_T])

    @property
    def saturated_steps(self) -> np.ndarray:
        return self.counts[:, 0].copy()

    @property
    def deadlock_steps(self) -> np.ndarray:
        return self.counts[:, 1].copy()


def kernel_config(params: SwarmParams, method: str = DEFAULT_METHOD, mode: int = MODE_LAW) -> KernelConfig:
    """The kernel's swarm-wide settings for ``params``, integration ``method`` (:data:`METHODS`), ``mode``."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    if mode not in (MODE_LAW, MODE_FORCE):
        raise ValueError(f"mode must be MODE_LAW ({MODE_LAW}) or MODE_FORCE ({MODE_FORCE}), got {mode!r}")
    R, h, r = float(params.R), float(params.h), float(params.r)
    return KernelConfig(R, h, r, bool(params.deadlock_escape), method == "imex", mode)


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
) -> None:
    """Advance ``state`` (in place, ``state.t`` too) by ``n_steps`` kernel steps of ``dt``.

    ``goal``/``goal_vel`` drive the set-points in ``MODE_LAW``; ``u_ext`` is the held force in
    ``MODE_FORCE``. Missing ones are zero.
    """
    zeros = np.zeros_like(state.q)
    advance(
        state.q, state.v, state.qo,
        zeros if goal is None else goal, zeros if goal_vel is None else goal_vel,
        zeros if u_ext is None else u_ext,
        state.t, dt, n_steps, params.kernel, cfg, diagnostics.diag, diagnostics.counts, diagnostics.window,
    )  # fmt: skip
    state.t += n_steps * dt
