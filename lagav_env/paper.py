"""The paper's Section VI example: twelve double integrators with the parameters of Table I.

Table I, odd agents i in {1, 3, ..., 11} / even agents i in {2, 4, ..., 12}:
``lam = 3 / 2 kg``, ``gamma = 0``, ``kappa = 10 / 8 kg/s``, ``mu = 1000 / 800 N`` (Section VI),
``h = 5.5 m``, ``a = 1``, ``b = 2``, ``alpha = 0.688``, ``beta = 1``, ``kappa^o = 8``,
``delta = 0.2 m/s``, ``upsilon = 0.5 N``, ``epsilon = 0.5``; ``R = 6 m``, ``r = 4 m``.
Table I's derived rows (``eta = 50 m/s``, ``mubar = 71.43 / 57.14 N``) are not typed in here:
they follow from these through Props. 4.3-4.4 and eq. (16) with eq. (15) as printed
(``Nbar = 6``), which is why :func:`table_i` uses ``packing="paper"`` by default.

The printed parameters do not satisfy the paper's own condition (17) (see
:func:`lagav_env.certificate.certify`): the example is collision-free by experiment, not by
Prop. 4.3.
"""

from __future__ import annotations

import numpy as np

from lagav_env.params import AgentParams, Packing, SetpointRule, SwarmParams
from lagav_env.scenario import Scenario
from lagav_env.vehicles import DoubleIntegrator

#: alpha as printed in Table I.
ALPHA_TABLE_I = 0.688
#: Length of the Section VI run (Fig. 3), seconds.
DURATION = 20_000.0
#: Ends of the time windows of Fig. 3 (a)-(h), seconds.
FIG3_WINDOWS = (0.0, 300.0, 350.0, 405.0, 440.0, 2200.0, 8800.0, 20_000.0)

#: Initial positions q_i(0) of Section VI (m), agents 1..12.
Q0 = np.array(
    [
        [-20, 14],
        [-22, 0],
        [-20, -14],
        [-16, 6],
        [-16, -6],
        [-11, 0],
        [20, 18],
        [20, 6],
        [20, -6],
        [15, 12],
        [15, 0],
        [10, 6],
    ],
    dtype=float,
)
#: Goals q*_i of Section VI (m), agents 1..12.
GOALS = np.array(
    [
        [20, 12],
        [10, 0],
        [20, -12],
        [15, 6],
        [15, -6],
        [20, 0],
        [-20, 18],
        [-10, 6],
        [-20, -6],
        [-15, 12],
        [-15, 0],
        [-20, 6],
    ],
    dtype=float,
)
#: Initial speed (m/s) toward the goal.
INITIAL_SPEED = 2.0
#: Section VI's account of its run (Fig. 3): the agents (numbered 1..12) near their goals within
#: :data:`NARRATIVE_TIME` seconds, and the agents it names the slowest.
NARRATIVE_TIME = 400.0
NARRATIVE_NEAR_GOAL = (8, 10, 11, 12)
NARRATIVE_SLOWEST = (2, 4, 7)


def table_i(
    alpha: float = ALPHA_TABLE_I, packing: Packing = "paper", setpoint: SetpointRule = "paper", **overrides
) -> SwarmParams:
    """The swarm of Table I, with eq. (6) as printed unless ``setpoint="banked"``. ``overrides``
    replace agent fields (e.g. ``beta``) for every agent."""
    agents = []
    for i in range(12):
        odd = i % 2 == 0  # agent i + 1 is odd
        agents.append(
            AgentParams(
                vehicle=DoubleIntegrator(mass=3.0 if odd else 2.0),
                mu=1000.0 if odd else 800.0,
                kappa=10.0 if odd else 8.0,
                alpha=alpha,
                beta=1.0,
                a=1.0,
                b=2.0,
                kappa_o=8.0,
                eps_setpoint=0.5,
                delta=0.2,
                upsilon=0.5,
            )
        )
    params = SwarmParams(agents=tuple(agents), R=6.0, r=4.0, h=5.5, n=2, packing=packing, setpoint=setpoint)
    return params.with_agents(**overrides) if overrides else params


def section_vi(
    alpha: float = ALPHA_TABLE_I, packing: Packing = "paper", setpoint: SetpointRule = "paper", **overrides
) -> Scenario:
    """The twelve-vehicle example: two teams of six swap sides of the workspace."""
    offset = GOALS - Q0
    v0 = INITIAL_SPEED * offset / np.linalg.norm(offset, axis=1, keepdims=True)
    return Scenario(
        name="paper12",
        params=table_i(alpha, packing, setpoint, **overrides),
        q0=Q0.copy(),
        v0=v0,
        goals=GOALS.copy(),
    )
