"""Closed-loop simulation: the one kernel that every shell calls.

State per agent: position ``q``, velocity ``v = q'`` and set-point ``q^o``, arrays of shape
``(N, n)``; a batch of swarms is ``(B, N, n)``. One step of length ``dt``:

1. evaluate the law (3) at the state (the control is state feedback, so it is evaluated at the
   integration stage itself), and ``V`` of eq. (18);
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
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from lagav_env.control.law import control_law
from lagav_env.control.setpoint import deadlock_rotate, near_deadlock, setpoint_step
from lagav_env.vehicles import acceleration

#: Default step (s); see README "Step-size study" for the convergence figures behind it.
DEFAULT_DT = 0.01


@njit(cache=True)
def _norm(x):
    s = 0.0
    for k in range(x.shape[0]):
        s += x[k] * x[k]
    return math.sqrt(s)


@njit(cache=True)
def advance(q, v, qo, goal, goal_vel, t0, dt, n_steps, ag, R, h, deadlock, diag, ratio_max, counts):
    """Advance one swarm ``n_steps`` steps in place (see module docstring).

    ``goal`` is the goal at ``t0`` and moves at ``goal_vel`` over the call. ``diag`` (float, 5) holds
    ``[min pair distance, its time, V at the current state (NaN if unknown), largest increase of V,
    V at the start of the call]`` and is updated; ``ratio_max`` (N,) keeps the largest
    ``||u_i|| / mu_i``; ``counts`` (N, 2) adds the saturated steps and the deadlock-escape steps.
    """
    N, n = q.shape
    uo = np.empty((N, n))
    ua = np.empty((N, n))
    u = np.empty((N, n))
    acc = np.empty(n)
    g = np.empty(n)
    uoa = np.empty(n)
    t = t0
    for step in range(n_steps):
        V, d_min = control_law(q, v, qo, ag, R, h, uo, ua, u)
        if step == 0:
            diag[4] = V
        if not math.isnan(diag[2]) and V - diag[2] > diag[3]:
            diag[3] = V - diag[2]
        diag[2] = V
        if d_min < diag[0]:
            diag[0] = d_min
            diag[1] = t
        tau = t + dt - t0
        for i in range(N):
            speed = _norm(v[i])
            u_norm = _norm(u[i])
            ratio = u_norm / ag.mu[i]
            if ratio > ratio_max[i]:
                ratio_max[i] = ratio
            if ratio > 1.0:
                for k in range(n):
                    u[i, k] /= ratio
                counts[i, 0] += 1
            for k in range(n):
                uoa[k] = uo[i, k] + ua[i, k]
            escape = deadlock and near_deadlock(
                speed, _norm(uo[i]), _norm(ua[i]), _norm(uoa), ag.delta[i], ag.upsilon[i]
            )
            acceleration(ag.kind[i], ag.vp[i], q[i], v[i], u[i], acc)
            for k in range(n):
                v[i, k] += dt * acc[k]
                q[i, k] += dt * v[i, k]
            if escape:
                deadlock_rotate(q[i], qo[i], ag.kappa_o[i], dt)
                counts[i, 1] += 1
            else:
                for k in range(n):
                    g[k] = goal[i, k] + tau * goal_vel[i, k]
                setpoint_step(
                    q[i],
                    qo[i],
                    g,
                    speed * speed,
                    ag.mubar[i],
                    ag.kappa[i],
                    ag.eps_setpoint[i],
                    ag.kappa_o[i],
                    ag.alpha[i],
                    ag.beta[i],
                    dt,
                )
        t = t0 + (step + 1) * dt


@njit(cache=True)
def advance_batch(q, v, qo, goal, goal_vel, t0, dt, n_steps, ag, R, h, deadlock, diag, ratio_max, counts):
    """:func:`advance` over a batch: every array gains a leading axis B (``ag`` is shared)."""
    for b in range(q.shape[0]):
        advance(
            q[b],
            v[b],
            qo[b],
            goal[b],
            goal_vel[b],
            t0,
            dt,
            n_steps,
            ag,
            R,
            h,
            deadlock,
            diag[b],
            ratio_max[b],
            counts[b],
        )


@njit(cache=True)
def evaluate(q, v, qo, ag, R, h):
    """The law (3) and ``V`` (18) at one state: ``(u, uo, ua, V, min pair distance)``."""
    N, n = q.shape
    uo = np.empty((N, n))
    ua = np.empty((N, n))
    u = np.empty((N, n))
    V, d_min = control_law(q, v, qo, ag, R, h, uo, ua, u)
    return u, uo, ua, V, d_min


def new_diagnostics(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fresh ``(diag, ratio_max, counts)`` accumulators for :func:`advance`."""
    diag = np.array([np.inf, 0.0, np.nan, 0.0, np.nan])
    return diag, np.zeros(N), np.zeros((N, 2), dtype=np.int64)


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
    """What :func:`advance` accumulates over every step of a run."""

    N: int
    diag: np.ndarray = field(init=False)
    ratio_max: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.diag, self.ratio_max, self.counts = new_diagnostics(self.N)

    def merge(self, later: Diagnostics) -> None:
        """Fold in the diagnostics of the run's next stretch (``later`` started where this ended)."""
        if later.diag[0] < self.diag[0]:
            self.diag[:2] = later.diag[:2]
        self.note_lyapunov(later.diag[4])
        self.diag[3] = max(self.diag[3], later.diag[3])
        self.diag[2] = later.diag[2]
        np.maximum(self.ratio_max, later.ratio_max, out=self.ratio_max)
        self.counts += later.counts

    def note_lyapunov(self, V_next: float) -> None:
        """Account the increase of V from the last evaluated step start to ``V_next``."""
        if not np.isnan(self.diag[2]):
            self.diag[3] = max(self.diag[3], V_next - self.diag[2])

    @property
    def min_pair_distance(self) -> float:
        return float(self.diag[0])

    @property
    def min_pair_distance_time(self) -> float:
        return float(self.diag[1])

    @property
    def max_lyapunov_increase(self) -> float:
        return float(self.diag[3])

    @property
    def saturated_steps(self) -> np.ndarray:
        return self.counts[:, 0].copy()

    @property
    def deadlock_steps(self) -> np.ndarray:
        return self.counts[:, 1].copy()
