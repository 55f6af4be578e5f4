"""Stable-Baselines3 ``VecEnv`` s with one slot per agent (parameter sharing): :class:`BatchVecEnv` over
the batched core (:class:`lagav_env.batch.SwarmBatch`, the default for training, shielded or not),
and :class:`ParallelVecEnv` over copies of a PettingZoo ``ParallelEnv`` (shields with sensing faults).

Why our own adapter and not SuperSuit's ``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1(..., base_class="stable_baselines3")``: with the versions this project
pins (SuperSuit 3.11, SB3 2.9, Gymnasium 1.4, PettingZoo 1.28), that stack

* crashes at ``PPO(..., seed=...)``: SB3 seeds its VecEnv with ``env.seed(seed)``, which SuperSuit's
  ``SB3VecEnvWrapper`` forwards to a ``ConcatVecEnv`` that has no ``seed`` (AttributeError), and
  its ``reset()`` never passes a seed on, so runs cannot be seeded at all;
* never sets ``info["TimeLimit.truncated"]``, so SB3 treats the time limit like a terminal state
  and does not bootstrap the value there (Farama-Foundation/PettingZoo#1126). Every episode of
  this environment that does not end in arrival ends by truncation at ``max_cycles``.

The adapters below do both (the seeds of SB3's ``VecEnv.seed`` reach ``reset(seed=...)``;
``terminal_observation`` and ``TimeLimit.truncated`` per slot, as SB3's ``DummyVecEnv`` does),
each in one small class. They rely on what the environment guarantees: a fixed agent set, one shared
observation and action space, and episodes that end for all agents at once (then the copy is
reset at once, like SB3's own vectorised envs).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from lagav_env.batch import SwarmBatch

#: The keys of the core's infos that describe the automatic reset, not an agent.
AUTORESET_KEYS = ("final_obs", "_final_obs")


class ParallelVecEnv(VecEnv):
    """Copies of a PettingZoo parallel env side by side; slot ``k`` is agent ``k % A`` of copy ``k // A``.

    Copy ``i`` is reset with the seed of its first slot (SB3's ``seed(s)`` gives slot ``k`` the
    seed ``s + k``, so copy ``i`` gets ``s + i A``); later resets continue its own RNG.
    """

    def __init__(self, env_fns: Sequence[Callable[[], ParallelEnv]]):
        self.envs = [fn() for fn in env_fns]
        first = self.envs[0]
        self.agents = list(first.possible_agents)
        obs_space = first.observation_space(self.agents[0])
        act_space = first.action_space(self.agents[0])
        for env in self.envs:
            if list(env.possible_agents) != self.agents:
                raise ValueError("every copy must have the same agents")
            for agent in self.agents:
                if env.observation_space(agent) != obs_space or env.action_space(agent) != act_space:
                    raise ValueError(
                        f"parameter sharing needs one observation and one action space for all agents; "
                        f"{agent} has {env.observation_space(agent)} / {env.action_space(agent)}, "
                        f"{self.agents[0]} has {obs_space} / {act_space}"
                    )
        self.slots_per_env = len(self.agents)
        super().__init__(len(self.envs) * self.slots_per_env, obs_space, act_space)
        self._obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)
        self._rewards = np.zeros(self.num_envs, dtype=np.float32)
        self._dones = np.zeros(self.num_envs, dtype=bool)
        self._actions: np.ndarray | None = None

    def _slots(self, i: int) -> range:
        return range(i * self.slots_per_env, (i + 1) * self.slots_per_env)

    def _reset_copy(self, i: int) -> None:
        first = i * self.slots_per_env
        options = self._options[first] or None
        obs, infos = self.envs[i].reset(seed=self._seeds[first], options=options)
        for k, agent in zip(self._slots(i), self.agents, strict=True):
            self._obs[k] = obs[agent]
            self.reset_infos[k] = infos.get(agent, {})

    def reset(self) -> VecEnvObs:
        for i in range(len(self.envs)):
            self._reset_copy(i)
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i, env in enumerate(self.envs):
            slots = self._slots(i)
            actions = {agent: self._actions[k] for k, agent in zip(slots, self.agents, strict=True)}
            obs, rewards, terms, truncs, step_infos = env.step(actions)
            ended = not env.agents
            if not ended and list(env.agents) != self.agents:
                raise RuntimeError(
                    f"ParallelVecEnv needs a fixed agent set, but copy {i} now has agents {env.agents}"
                )
            for k, agent in zip(slots, self.agents, strict=True):
                self._obs[k] = obs[agent]
                self._rewards[k] = rewards[agent]
                self._dones[k] = terms[agent] or truncs[agent]
                infos[k] = dict(step_infos[agent])
                if ended:
                    infos[k]["terminal_observation"] = obs[agent]
                    infos[k]["TimeLimit.truncated"] = bool(truncs[agent] and not terms[agent])
            if ended:
                self._reset_copy(i)
        return self._obs.copy(), self._rewards.copy(), self._dones.copy(), infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _copies(self, indices: VecEnvIndices) -> list[ParallelEnv]:
        return [self.envs[k // self.slots_per_env] for k in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._copies(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *args, indices: VecEnvIndices = None, **kwargs) -> list[Any]:
        return [getattr(env, method_name)(*args, **kwargs) for env in self._copies(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class BatchVecEnv(VecEnv):
    """A :class:`~lagav_env.batch.SwarmBatch`'s swarms; slot ``k`` is agent ``k % N`` of swarm ``k // N``.

    Observations, rewards and dones are views of the core's (B, N) arrays, reshaped; no env copies.
    Swarm b is reset with the seed of its first slot (SB3's ``seed(s)`` gives slot ``k`` the seed
    ``s + k``, so swarm b gets ``s + b N``: the seeds :class:`ParallelVecEnv` gives its copies);
    later resets continue its own generator. Each slot's info holds its agent's values of the core's
    info arrays, and at an episode's end ``terminal_observation`` and ``TimeLimit.truncated``.
    """

    def __init__(self, core: SwarmBatch):
        if core.single_action_space is None:
            raise ValueError(
                "parameter sharing needs one action space for all agents (newton actions need one mu)"
            )
        self.core = core
        self.slots_per_env = core.N
        super().__init__(core.num_envs * core.N, core.single_observation_space, core.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        obs, infos = self.core.reset(seed=self._seeds[:: self.slots_per_env])
        self.reset_infos = self._slot_infos(infos)
        self._reset_seeds()
        self._reset_options()
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        core = self.core
        actions = np.asarray(self._actions).reshape(core.num_envs, core.N, core.n)
        obs, rewards, terms, truncs, infos = core.step(actions)
        slot_infos = self._slot_infos(infos)
        final = infos["final_obs"]
        for b in np.flatnonzero(infos["_final_obs"]):
            truncated = bool(truncs[b, 0])
            for i, k in enumerate(range(b * core.N, (b + 1) * core.N)):
                slot_infos[k]["terminal_observation"] = final[b, i].copy()
                slot_infos[k]["TimeLimit.truncated"] = truncated
        dones = (terms | truncs).reshape(-1)
        return obs.reshape(self.num_envs, -1), rewards.reshape(-1).astype(np.float32), dones, slot_infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.core, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("the swarms of a batch share their attributes; build a new SwarmBatch instead")

    def env_method(self, method_name: str, *args, indices: VecEnvIndices = None, **kwargs) -> list[Any]:
        raise AttributeError(f"the swarms of a batch have no per-swarm method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _slot_infos(self, infos: dict[str, np.ndarray]) -> list[dict[str, Any]]:
        keys = [key for key in infos if key not in AUTORESET_KEYS]  # the core's and its shield's
        columns = [infos[key].reshape(-1).tolist() for key in keys]
        return [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]
