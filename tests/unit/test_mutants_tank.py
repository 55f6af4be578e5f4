"""Known answers for the tank shield's energy ``W`` (:func:`lagav_env.sim.tank_energy`), written
to kill mutants of it directly (``bench/mutation.py``; see docs/mutation.md).

``W = V^a + sum_i (T_i + q_i'^T M_i q_i' / (2 mubar_i))``: eq. (18) with each agent's ``V^o_i``
replaced by its tank ``T_i``, ``V^a`` the eq. (10) sum over unordered pairs. Without this test only
closed-loop runs (which compile the whole kernel) notice a term of W dropped or its sign flipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, SwarmParams
from lagav_env.certificate import tank_energy


def three_agents() -> SwarmParams:
    """Three double integrators of masses 1, 2, 4 and three different actuator limits (so three
    different mubar, eq. 16); ``N = 3`` differs from ``n = 2``, so a loop over the wrong axis is seen."""
    agents = tuple(
        AgentParams(vehicle=DoubleIntegrator(m), mu=mu, kappa=1.0, alpha=1.0)
        for m, mu in ((1.0, 11.0), (2.0, 21.0), (4.0, 41.0))
    )
    return SwarmParams(agents=agents, R=6.0, r=1.0, h=4.0)


def test_W_is_avoidance_plus_tanks_plus_kinetic_over_mubar():
    params = three_agents()
    mubar = params.mubar
    assert len(set(mubar)) == 3
    # agents 0 and 1 are 5 apart (h <= d < R: V^a = (5 - 6)^2 / (2 (6 - 4)) = 1/4); agent 2 is out of range
    q = np.array([[0.0, 0.0], [3.0, 4.0], [100.0, 0.0]])
    v = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 4.0]])
    tank = np.array([0.5, 1.5, 2.0])
    kinetic = [0.5 * 1.0 * 1.0 / mubar[0], 0.5 * 2.0 * 4.0 / mubar[1], 0.5 * 4.0 * 25.0 / mubar[2]]
    assert tank_energy(params, q, v, tank) == pytest.approx(0.25 + 4.0 + sum(kinetic), rel=1e-14)


def test_W_of_a_swarm_at_rest_with_empty_tanks_is_its_avoidance_sum():
    params = three_agents()
    # every pair closer than h = 4: V^a = (R + h)/2 - d = 5 - d for d = 1, 2 (agents 0-1, 1-2) and 3 (0-2)
    q = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    W = tank_energy(params, q, np.zeros((3, 2)), np.zeros(3))
    assert W == pytest.approx((5.0 - 1.0) + (5.0 - 2.0) + (5.0 - 3.0), rel=1e-14)


def test_W_adds_each_agents_own_tank_once():
    params = three_agents()
    q = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])  # no pair within R
    v = np.zeros((3, 2))
    assert tank_energy(params, q, v, np.array([0.0, 0.0, 7.0])) == 7.0  # the last agent's too
    assert tank_energy(params, q, v, np.array([1.0, 2.0, 3.0])) == 6.0
