"""The environment factories: :func:`parallel_env` and :func:`env`, shielded or not, and
:func:`batched_env`, the array core of many swarms.

They sit above both the environment (:mod:`lagav_env.env`) and its shields (:mod:`lagav_env.shield`),
so the environment never imports the shields that wrap it; the registry ids point here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from lagav_env.batch import SwarmBatch
from lagav_env.env import LagavParallelEnv
from lagav_env.scenario import Scenario
from lagav_env.shield import shield as wrap


def parallel_env(
    scenario: str | Scenario = "circle",
    *,
    shield: str | None = None,
    strict: bool = False,
    shield_options: Mapping[str, Any] | None = None,
    **kwargs: Any,
):
    """The swarm as a PettingZoo ``ParallelEnv`` (see :class:`LagavParallelEnv`).

    ``shield`` (a mode of :func:`lagav_env.shield`), ``strict`` and ``shield_options`` (that
    function's options, e.g. ``{"waypoint_range": 2.0}``) wrap it in a shield, so that the registry
    ids build shielded envs too: ``pettingzoo.make("parallel", "lagav/Circle-v0", shield="tank")``.
    """
    env_ = LagavParallelEnv(scenario, **kwargs)
    if shield is None:
        if strict or shield_options:
            raise ValueError("strict and shield_options need a shield mode (shield='setpoint', 'tank', ...)")
        return env_
    if shield_options is not None and not isinstance(shield_options, Mapping):
        raise ValueError(f"shield_options must be a mapping of shield options, got {shield_options!r}")
    return wrap(env_, shield, strict, **(shield_options or {}))


def batched_env(scenario: str | Scenario = "circle", num_envs: int = 1, **kwargs: Any) -> SwarmBatch:
    """``num_envs`` swarms of :func:`parallel_env`'s environment stepped together, arrays in and out
    (:class:`lagav_env.batch.SwarmBatch`; the keywords of :func:`parallel_env`, the shield's too,
    but sensing faults in ``shield_options``)."""
    return SwarmBatch(scenario, num_envs, **kwargs)


def env(scenario: str | Scenario = "circle", **kwargs: Any):
    """The swarm as a PettingZoo ``AECEnv`` (agents act in turn; the keywords of :func:`parallel_env`)."""
    return _OrderEnforcing(_AECView(parallel_env(scenario, **kwargs)))


class _AECView(parallel_to_aec_wrapper):
    """PettingZoo's conversion, with a clear error (and no lost action) for a done agent's action."""

    def step(self, action):
        agent = self.agent_selection
        if action is not None and (self.terminations[agent] or self.truncations[agent]):
            raise ValueError(f"{agent} is done (terminated or truncated): step it with None, got {action!r}")
        super().step(action)


class _OrderEnforcing(OrderEnforcingWrapper):
    """PettingZoo's order checks, except that a reset which raised does not count as a reset."""

    def reset(self, seed=None, options=None):
        has_reset = self._has_reset
        try:
            super().reset(seed=seed, options=options)
        except Exception:
            self._has_reset = has_reset
            raise
