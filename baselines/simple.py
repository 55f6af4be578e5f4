"""Two reference points without avoidance: a goal seeker, and uniformly random actions."""

from __future__ import annotations

from typing import Any

import numpy as np

from lagav_env import checks
from lagav_env.baselines.common import ActionDict, Baseline, ObsDict, read_observations, to_action


class NaiveGoalSeeker(Baseline):
    """Every agent drives to its goal as if alone: a saturated PD law, no avoidance.

    Force modes: ``u_i = sat_F(lam_i (omega^2 g_i - 2 omega v_i))`` with ``g_i = q*_i - q_i`` and
    ``v_i = q_i'`` read from the observation, ``lam_i`` the vehicle's largest inertia (its mass for
    a double integrator) and ``sat_F`` the norm saturation at the mode's force budget
    (``env.force_limit``). Within its linear range this is
    critically damped at the natural frequency ``omega``; beyond it the agent pushes with the
    full budget toward a point that leads the goal by ``2 v / omega``. With the default
    ``omega = 1 rad/s`` a double integrator with ``mu / m >= 2 m/s^2`` starting at rest 24 m away
    (the ``circle`` presets) reaches its goal in 6 to 7 s without overshoot, sampled at 10 Hz.

    Set-point mode: the waypoint is the goal (offset ``g_i``, moved to the shield's range if
    farther), and the shield's law does the rest. ``seed`` is unused: the policy is deterministic.
    """

    def __init__(self, env: Any, seed: int | np.random.Generator | None = None, omega: float = 1.0):
        super().__init__(env, seed)
        self.omega = checks.positive("omega", omega, note="(a natural frequency, rad/s)")
        self.inertia = np.array([a.vehicle.lam_hi for a in env.scenario.params.agents])

    def __call__(self, observations: ObsDict) -> ActionDict:
        obs = read_observations(self.env, observations)
        goal, vel = obs["goal"], obs["velocity"]
        if self.env.action_kind == "waypoint":
            return to_action(self.env, waypoint=goal)
        w = self.omega
        return to_action(self.env, force=self.inertia[:, None] * (w * w * goal - 2.0 * w * vel))


class RandomPolicy(Baseline):
    """Actions drawn uniformly from each agent's action space (its Box), from ``seed`` only."""

    def __call__(self, observations: ObsDict) -> ActionDict:
        read_observations(self.env, observations)  # checks that every agent is present
        actions = {}
        for agent in self.env.possible_agents:
            space = self.env.action_space(agent)
            actions[agent] = self.rng.uniform(space.low, space.high).astype(space.dtype)
        return actions
