"""Adversarial policies for safety tests: every agent pushes as hard as its mode allows, the wrong way.

Each action is the largest intent the mode permits along a direction
(:func:`~lagav_env.baselines.common.full_toward`): the full force budget in the force modes (in
``"tank"`` / ``"additive"`` the objective force the shield is meant to tame), a waypoint at
``env.waypoint_range`` in set-point mode. A shield with a guarantee must keep every
pair more than ``r`` apart against all of them; the additive filter need not.
"""

from __future__ import annotations

import numpy as np

from lagav_env.baselines.common import ActionDict, Baseline, ObsDict, full_toward, read_observations


class NearestNeighbourAdversary(Baseline):
    """Each agent rams its nearest sensed neighbour (slot 0, the nearest); with none sensed, it
    heads for its goal at full force. Decentralized: it reads only its observation."""

    def __call__(self, observations: ObsDict) -> ActionDict:
        obs = read_observations(self.env, observations)
        direction = obs["goal"]
        if obs["neighbors_mask"].shape[1]:  # K = 0 for a lone agent
            sensed = obs["neighbors_mask"][:, 0] > 0
            direction = np.where(sensed[:, None], obs["neighbors_pos"][:, 0], direction)
        return full_toward(self.env, direction)


class CentroidAdversary(Baseline):
    """Every agent piles into the swarm's centroid at full force. Centralized: it reads the
    positions from ``env.state()`` (``[q, q', q*]`` flattened), which no agent could sense."""

    def __call__(self, observations: ObsDict) -> ActionDict:
        read_observations(self.env, observations)  # checks that every agent is present
        env = self.env
        q = env.state()[: env.N * env.n].reshape(env.N, env.n).astype(float)
        return full_toward(env, q.mean(axis=0) - q)


class RandomAdversary(Baseline):
    """Each agent pushes at full force in a direction drawn uniformly on the unit sphere every step
    (from ``seed`` only)."""

    def __call__(self, observations: ObsDict) -> ActionDict:
        read_observations(self.env, observations)  # checks that every agent is present
        return full_toward(self.env, self.rng.normal(size=(self.env.N, self.env.n)))
