"""The centralized view of many swarms as one Gymnasium ``VectorEnv``, over the batched core."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from lagav_env.batch import INFO_KEYS, Seed, SwarmBatch
from lagav_env.scenario import Scenario

try:  # Gymnasium >= 1.1 lets a vector env declare when it resets; 1.0 has no such notion
    from gymnasium.vector import AutoresetMode

    _METADATA: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}
except ImportError:
    _METADATA = {}


class CentralizedVectorEnv(VectorEnv):
    """B swarms, each the centralized view of :class:`lagav_env.wrappers.CentralizedEnv`, stepped
    together by a :class:`~lagav_env.batch.SwarmBatch`.

    Per swarm: the joint observation (the agents' observations in agent order, ``N * size``
    float32), the joint action (block i is agent i's), the sum of the agents' rewards, terminated
    and truncated as the swarm. ``infos``: ``"cost"`` (B,), the sum of the agents' costs, and
    ``"agents"``, a dict of (B, N) arrays of the per-agent infos, each with Gymnasium's ``_key``
    mask. Finished swarms restart within the same step (``autoreset_mode`` ``SAME_STEP``, declared
    from Gymnasium 1.1 on; 1.0's own vector envs restart on the next step instead): their
    last observations are in ``infos["final_obs"]``, an object array of B entries (None for the
    others), with the mask ``infos["_final_obs"]``. Seeds as :meth:`SwarmBatch.reset` (swarm b
    gets ``seed + b``). Keyword arguments go to :class:`SwarmBatch` (no shield).
    """

    metadata: ClassVar[dict[str, Any]] = _METADATA

    def __init__(
        self,
        scenario: str | Scenario = "circle",
        num_envs: int = 1,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        if render_mode is not None or "shield" in kwargs:
            raise ValueError(
                "the batched vector env neither renders nor shields; for either, vectorize copies of the "
                "single env: gymnasium.make_vec(id, num_envs, vectorization_mode='sync', ...)"
            )
        self.core = core = SwarmBatch(scenario, num_envs, **kwargs)
        self.num_envs = core.num_envs
        size = core.layout.size
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (core.N * size,), np.float32)
        agent_spaces = [core.action_space(a) for a in core.possible_agents]
        low = np.concatenate([s.low for s in agent_spaces])
        high = np.concatenate([s.high for s in agent_spaces])
        self.single_action_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    def reset(self, *, seed: Seed = None, options: dict | None = None):
        obs, infos = self.core.reset(seed=seed)
        return self._joint(obs), self._infos(infos)

    def step(self, actions):
        core = self.core
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        obs, rewards, terms, truncs, infos = core.step(actions.reshape(core.num_envs, core.N, core.n))
        out = self._infos(infos)
        ended = infos["_final_obs"]
        final = np.full(self.num_envs, None, dtype=object)
        for b in np.flatnonzero(ended):
            final[b] = infos["final_obs"][b].reshape(-1).copy()
        out["final_obs"], out["_final_obs"] = final, ended.copy()
        return self._joint(obs), rewards.sum(axis=1), terms[:, 0].copy(), truncs[:, 0].copy(), out

    def _joint(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, -1)

    def _infos(self, infos: dict[str, np.ndarray]) -> dict[str, Any]:
        every = np.ones(self.num_envs, dtype=bool)
        agents = {key: infos[key] for key in INFO_KEYS}
        agents.update({f"_{key}": every for key in INFO_KEYS})
        return {"cost": infos["cost"].sum(axis=1), "_cost": every, "agents": agents, "_agents": every}
