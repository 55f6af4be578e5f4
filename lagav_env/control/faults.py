"""Imperfect sensing inside the kernel: what the law and the shields see of their neighbours.

Every mode of :func:`lagav_env.sim.advance` evaluates its pair terms (the avoidance term eq. (9),
the CBF-QP's barrier rows) from agent i's *reading* of each neighbour j, taken at every kernel
step ``t_c = c dt``:

* ``delay`` ``k`` (kernel steps): j's position and velocity as they were at ``t_{c-k}`` (before the
  run's start, as at the start);
* ``noise`` ``sigma`` (m): a position error ``e_ij``, drawn uniformly in the ball of radius ``sigma``,
  independently for every ordered pair and step, so ``p~_ij = q_i - q_j(t_{c-k}) - e_ij``;
* ``vel_noise`` (m/s): the same for j's velocity (only the CBF-QP reads neighbour velocities);
* ``dropout`` ``p``: agent i misses neighbour j at a step with probability ``p`` (independently per
  ordered pair and step): the pair term is left out.

An agent's own state is exact. The energies (``V`` of eq. (18), the tank shield's ``W``), the
distances and the costs the kernel reports are those of the true states: they are the audit, not
what the agents know. How each fault raises ``W``, and the margin that restores a guarantee, are in
:mod:`lagav_env.robust`.

The draws come from a counter-based generator: ``splitmix64`` of (seed, step, i, j, stream), so a
reading depends on nothing but its coordinates. numba's ``np.random`` is one process-wide stream,
which would couple two environments stepped in turn (a vector env) and make a run depend on its
neighbours; numpy's counter-based ``Philox`` cannot be called per pair inside compiled code.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from lagav_env import checks
from lagav_env.control.avoidance import avoidance_scale

#: Sensing faults of one swarm (:func:`sensor_faults` builds and checks one); ``seed`` (int >= 0)
#: keys the generator, and the environment draws it per episode from its own seeded generator.
Sensor = namedtuple("Sensor", "noise vel_noise delay dropout seed")
#: Perfect sensing: readings are the true current states.
PERFECT = Sensor(0.0, 0.0, 0, 0.0, 0)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_STREAM_DROP, _STREAM_POS, _STREAM_VEL = 0, 1, 8


def sensor_faults(noise: float = 0.0, vel_noise: float = 0.0, delay: int = 0, dropout: float = 0.0,
                  seed: int = 0) -> Sensor:  # fmt: skip
    """A checked :data:`Sensor`: ``noise``, ``vel_noise`` finite and >= 0, ``delay`` an integer >= 0,
    ``dropout`` in [0, 1), ``seed`` an integer in [0, 2**63)."""
    bound = "(a bound in m or m/s)"
    return Sensor(
        checks.nonnegative("sensor noise", noise, note=bound),
        checks.nonnegative("sensor vel_noise", vel_noise, note=bound),
        checks.integer("sensor delay", delay, 0, note="(kernel steps)"),
        checks.in_range("sensor dropout", dropout, 0, 1, high_open=True, note="(a probability)"),
        checks.integer("sensor seed", seed, 0, 2**63 - 1),
    )


@njit(cache=True)
def is_perfect(sensor):
    """Whether ``sensor`` reads the true current states."""
    return sensor.noise == 0.0 and sensor.vel_noise == 0.0 and sensor.delay == 0 and sensor.dropout == 0.0


@njit(cache=True)
def _mix(z):
    """The splitmix64 finaliser of the uint64 ``z``."""
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(cache=True)
def uniform(seed, tick, i, j, stream):
    """A uniform number in [0, 1) that depends only on its five integer coordinates."""
    z = _mix(np.uint64(seed) + _GOLDEN)
    for key in (tick, i, j, stream):  # each coordinate enters a mixed state: no sums collide
        z = _mix((z ^ np.uint64(key)) + _GOLDEN)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)  # the top 53 bits


@njit(cache=True)
def ball_sample(seed, tick, i, j, stream, radius, out):
    """Write into ``out`` (n,) a point drawn uniformly in the ball of ``radius`` (Box-Muller
    directions, radius ``radius U^(1/n)``)."""
    n = out.shape[0]
    norm = 0.0
    for k in range(n):
        u1 = 1.0 - uniform(seed, tick, i, j, stream + 2 * k)  # in (0, 1]
        u2 = uniform(seed, tick, i, j, stream + 2 * k + 1)
        out[k] = math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
        norm += out[k] * out[k]
    norm = math.sqrt(norm)
    scale = radius * uniform(seed, tick, i, j, stream + 2 * n) ** (1.0 / n) / norm if norm > 0.0 else 0.0
    for k in range(n):
        out[k] *= scale


@njit(cache=True)
def record(q, v, qh, vh, tick):
    """Store the state of kernel step ``tick`` in the history rings ``qh``, ``vh`` (k + 1, N, n)."""
    slot = tick % qh.shape[0]
    qh[slot] = q
    vh[slot] = v


@njit(cache=True)
def read_pair(q, v, qh, vh, tick, sensor, i, j, dp, dv, e):
    """Agent i's reading of neighbour j at kernel step ``tick`` (module docstring): ``dp = p~_ij``,
    and ``dv`` the relative velocity read the same way. Returns False (``dp``, ``dv`` untouched)
    when the reading is dropped. ``qh``, ``vh``: the history rings, :func:`record` ed up to ``tick``
    (read only when ``sensor.delay > 0``); ``e``: scratch (n,)."""
    if sensor.dropout > 0.0 and uniform(sensor.seed, tick, i, j, _STREAM_DROP) < sensor.dropout:
        return False
    n = q.shape[1]
    old = (tick + 1) % qh.shape[0]  # the ring's oldest entry: step tick - delay
    for k in range(n):
        if sensor.delay > 0:
            dp[k] = q[i, k] - qh[old, j, k]
            dv[k] = v[i, k] - vh[old, j, k]
        else:
            dp[k] = q[i, k] - q[j, k]
            dv[k] = v[i, k] - v[j, k]
    if sensor.noise > 0.0:
        ball_sample(sensor.seed, tick, i, j, _STREAM_POS, sensor.noise, e)
        for k in range(n):
            dp[k] -= e[k]
    if sensor.vel_noise > 0.0:
        ball_sample(sensor.seed, tick, i, j, _STREAM_VEL, sensor.vel_noise, e)
        for k in range(n):
            dv[k] -= e[k]
    return True


@njit(cache=True)
def perceived_avoidance(q, v, qh, vh, tick, sensor, R, h, grad_sum):
    """``grad_sum[i] = sum_j dV^a/dp (p~_ij)``: eq. (9) without ``-mubar``, over the neighbours that
    agent i reads within R (all pairs: a reading may lie anywhere, so no cell list)."""
    N, n = q.shape
    dp = np.empty(n)
    dv = np.empty(n)
    e = np.empty(n)
    grad_sum[:] = 0.0
    for i in range(N):
        for j in range(N):
            if j == i or not read_pair(q, v, qh, vh, tick, sensor, i, j, dp, dv, e):
                continue
            d = 0.0
            for k in range(n):
                d += dp[k] * dp[k]
            d = math.sqrt(d)
            if d < R:
                scale = avoidance_scale(d, R, h)  # eq. (11) at the reading
                for k in range(n):
                    grad_sum[i, k] += scale * dp[k]
