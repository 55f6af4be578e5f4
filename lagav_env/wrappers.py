"""Wrappers around :class:`lagav_env.env.LagavParallelEnv`."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from lagav_env.env import LagavParallelEnv
from lagav_env.make import parallel_env


class CentralizedEnv(gymnasium.Env):
    """The whole swarm as one Gymnasium agent: joint observation and joint action.

    * observation: the agents' observations concatenated in agent order,
      ``Box(-inf, inf, (N * size,), float32)``; each block has the parallel env's named layout;
    * action: ``Box(-1, 1, (N * n,), float32)`` (or the newton bounds), block i is agent i's action;
    * reward: the sum of the agents' rewards; ``info["cost"]`` the sum of their costs,
      ``info["agents"]`` the per-agent infos (both at reset too);
    * terminated when the swarm terminates, truncated when it truncates.

    Keyword arguments go to :func:`lagav_env.parallel_env` (scenario name, overrides, options, and
    ``shield``/``strict``/``shield_options`` for a shielded swarm).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": LagavParallelEnv.metadata["render_modes"],
        "render_fps": LagavParallelEnv.metadata["render_fps"],
    }

    def __init__(self, scenario: str = "circle", render_mode: str | None = None, **kwargs: Any):
        self.par = parallel_env(scenario, render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        agents = self.par.possible_agents
        obs_size = self.par.observation_space(agents[0]).shape[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(agents) * obs_size,), np.float32)
        lows = np.concatenate([self.par.action_space(a).low for a in agents])
        highs = np.concatenate([self.par.action_space(a).high for a in agents])
        self.action_space = spaces.Box(lows, highs, dtype=np.float32)
        self._n = self.par.unwrapped.n

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self.par.reset(seed=seed, options=options)
        return self._join(obs), self._info(infos)

    def step(self, action):
        action = np.asarray(action)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        agents = list(self.par.agents)
        split = {a: action[i * self._n : (i + 1) * self._n] for i, a in enumerate(agents)}
        obs, rewards, terms, truncs, infos = self.par.step(split)
        info = self._info(infos)
        terminated = any(terms.values())
        truncated = any(truncs.values()) and not terminated
        return self._join(obs), float(sum(rewards.values())), terminated, truncated, info

    def render(self):
        return self.par.render()

    def close(self):
        self.par.close()

    @staticmethod
    def _info(infos: dict[str, dict]) -> dict[str, Any]:
        return {"agents": infos, "cost": sum(i["cost"] for i in infos.values())}

    def _join(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([obs[a] for a in self.par.possible_agents]).astype(np.float32)
