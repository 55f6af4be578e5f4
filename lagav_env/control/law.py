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
from numba import njit

from lagav_env.control.avoidance import avoidance_gradient, avoidance_value
from lagav_env.control.objective import objective_gradient, objective_value
from lagav_env.vehicles import kinetic_energy


@njit(cache=True)
def avoidance_sum(q, R, h, grad_sum):
    """``grad_sum[i] = sum_j dV^a_ij/dq_i`` (eq. 9 without ``-mubar``) over all pairs within R.

    Returns ``(sum over pairs of V^a, smallest pair distance)``.
    """
    N, n = q.shape
    diff = np.empty(n)
    grad = np.empty(n)
    grad_sum[:] = 0.0
    pair_sum = 0.0
    d_min = math.inf
    for i in range(N):
        for j in range(i + 1, N):
            for k in range(n):
                diff[k] = q[i, k] - q[j, k]
            d = avoidance_gradient(diff, R, h, grad)
            if d < d_min:
                d_min = d
            if d < R:
                pair_sum += avoidance_value(d, R, h)
                for k in range(n):
                    grad_sum[i, k] += grad[k]
                    grad_sum[j, k] -= grad[k]
    return pair_sum, d_min


@njit(cache=True)
def control_law(q, v, qo, ag, R, h, uo, ua, u):
    """Eqs. (3), (4), (9) at one state; fills ``uo``, ``ua``, ``u`` (N, n).

    ``ag`` is a :class:`lagav_env.params.KernelAgents`. Returns ``(V of eq. 18, min pair distance)``.
    """
    N, n = q.shape
    pair_sum, d_min = avoidance_sum(q, R, h, ua)
    grad = np.empty(n)
    c = np.empty(n)
    V = pair_sum
    for i in range(N):
        for k in range(n):
            c[k] = q[i, k] - qo[i, k]
        d = objective_gradient(c, ag.alpha[i], ag.beta[i], grad)
        V += objective_value(d, ag.alpha[i], ag.beta[i])
        V += kinetic_energy(ag.kind[i], ag.vp[i], q[i], v[i]) / ag.mubar[i]
        for k in range(n):
            uo[i, k] = -ag.mubar[i] * grad[k]
            ua[i, k] = -ag.mubar[i] * ua[i, k]
            u[i, k] = uo[i, k] + ua[i, k] - ag.kappa[i] * v[i, k]
    return V, d_min
