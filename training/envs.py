"""The environments a configuration's ``[env]`` section describes, and what a policy needs to know of them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

import lagav_env
from lagav_env.batch import SwarmBatch

from .config import ConfigError
from .vec_env import BatchVecEnv, ParallelVecEnv


def make_parallel_env(env_cfg: Mapping[str, Any], render_mode: str | None = None) -> ParallelEnv:
    """The (possibly shielded) PettingZoo env of ``[env]``; bad overrides raise :class:`ConfigError`."""
    try:
        env = lagav_env.parallel_env(env_cfg["scenario"], render_mode=render_mode, **env_cfg["overrides"])
    except ValueError as err:
        raise ConfigError(f"env.scenario / env.overrides: {err}") from None
    mode = env_cfg["shield"]
    if mode == "none":
        return env
    try:
        return lagav_env.shield(env, mode, strict=env_cfg["shield_strict"], **env_cfg["shield_options"])
    except (TypeError, ValueError) as err:
        raise ConfigError(f"env.shield_options: {err}") from None


def make_central_env(env_cfg: Mapping[str, Any]) -> gymnasium.Env:
    """The Gymnasium centralized view ``lagav/<Name>-v0`` of ``[env]`` (no shield: it wraps the bare env)."""
    if env_cfg["shield"] != "none":
        raise ConfigError(
            f"env.shield = {env_cfg['shield']!r} needs env.view = 'parallel': the centralized view "
            "wraps the unshielded environment"
        )
    try:
        return gymnasium.make(
            lagav_env.env_id(env_cfg["scenario"]), disable_env_checker=True, **env_cfg["overrides"]
        )
    except gymnasium.error.Error as err:
        raise ConfigError(f"env.scenario: {err}") from None
    except ValueError as err:
        raise ConfigError(f"env.scenario / env.overrides: {err}") from None


def make_batch(env_cfg: Mapping[str, Any], n_envs: int) -> SwarmBatch:
    """The batched core of ``n_envs`` swarms of ``[env]``, shielded as it says; bad overrides or
    shield options raise :class:`ConfigError`."""
    shielded = env_cfg["shield"] != "none"
    shield = (
        {
            "shield": env_cfg["shield"],
            "strict": env_cfg["shield_strict"],
            "shield_options": env_cfg["shield_options"],
        }
        if shielded
        else {}
    )
    try:
        return SwarmBatch(env_cfg["scenario"], n_envs, **shield, **env_cfg["overrides"])
    except ValueError as err:
        where = "env.scenario / env.overrides" + (" / env.shield_options" if shielded else "")
        raise ConfigError(f"{where}: {err}") from None


def make_vec_env(env_cfg: Mapping[str, Any], n_envs: int) -> VecEnv:
    """``n_envs`` swarms as one SB3 VecEnv: one slot per agent (parallel view) or per swarm (centralized).

    The parallel view runs on the batched core (:class:`BatchVecEnv`), shielded or not, and on
    copies of the shielded PettingZoo env (:class:`ParallelVecEnv`) when the shield's pair terms
    read through sensing faults, which only the PettingZoo shield simulates. Both give the same
    slots, seeds and episodes."""
    if env_cfg["view"] == "parallel" and not env_cfg["shield_options"].get("sensing"):
        return BatchVecEnv(make_batch(env_cfg, n_envs))
    if env_cfg["view"] == "parallel":
        return ParallelVecEnv([lambda: make_parallel_env(env_cfg)] * n_envs)
    return DummyVecEnv([lambda: make_central_env(env_cfg)] * n_envs)


def described_env(vec_env: VecEnv) -> Any:
    """What :func:`describe` reads of a VecEnv made by :func:`make_vec_env`: its batch or its first copy."""
    if isinstance(vec_env, BatchVecEnv):
        return vec_env.core
    return parallel_of(vec_env.envs[0])


def slots_per_env(vec_env: VecEnv) -> int:
    """SB3 slots of one copy: its agents under the parallel view, 1 under the centralized view."""
    return getattr(vec_env, "slots_per_env", 1)


def parallel_of(env: Any) -> ParallelEnv:
    """The PettingZoo env behind a parallel env (itself) or a Gymnasium centralized view."""
    if isinstance(env, gymnasium.Env):
        return env.unwrapped.par
    return env


def describe(env: ParallelEnv | SwarmBatch, view: str) -> dict[str, Any]:
    """What a trained policy depends on: view, shield mode, named layout, spaces, agents (JSON-able)."""
    agents = list(env.possible_agents)
    layout = env.layout
    obs_space = env.observation_space(agents[0])
    act_spaces = [env.action_space(a) for a in agents]
    return {
        "view": view,
        "shield": getattr(env, "shield_mode", None) or "none",
        "layout": [[name, list(shape)] for name, shape in layout.fields],
        "obs_size": int(obs_space.shape[0]),
        "action_shape": list(act_spaces[0].shape),
        "action_low": [space.low.tolist() for space in act_spaces],
        "action_high": [space.high.tolist() for space in act_spaces],
        "agents": agents,
    }
