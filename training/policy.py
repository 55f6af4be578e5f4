"""A trained model as a policy on PettingZoo observation dicts, checked against the env it is run on.

A model folder (``training.train``'s ``--out``, or one of its ``checkpoints/step_*``) holds
``model.zip`` and, if observations were normalised, ``vecnormalize.pkl``; the zip carries the
*policy spec* (:func:`lagav_env.training.envs.describe` of the training env plus the resolved configuration)
as the model attribute ``lagav_spec``.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from stable_baselines3 import PPO

from .envs import describe

MODEL_FILE = "model.zip"
NORMALIZER_FILE = "vecnormalize.pkl"


def model_file(path: str | Path) -> Path:
    """``path/model.zip`` for a folder, ``path`` for a zip; must exist."""
    path = Path(path)
    file = path / MODEL_FILE if path.is_dir() else path
    if not file.is_file():
        raise FileNotFoundError(f"no trained model at {file} (give a run folder or its model .zip)")
    return file


def saved_spec(path: str | Path) -> dict[str, Any]:
    """The policy spec stored in a model zip, read without loading the network."""
    file = model_file(path)
    with zipfile.ZipFile(file) as archive:
        data = json.loads(archive.read("data"))
    if "lagav_spec" not in data:
        raise ValueError(f"{file} has no lagav_env policy spec: it was not written by training.train")
    return data["lagav_spec"]


def _layout_text(spec: Mapping[str, Any]) -> str:
    fields = " ".join(f"{name}({'x'.join(map(str, shape))})" for name, shape in spec["layout"])
    return f"layout [{fields}] (shield {spec['shield']}, obs size {spec['obs_size']})"


def check_compatible(trained: Mapping[str, Any], env: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` naming both sides if a policy trained on ``trained`` cannot act in ``env``."""
    differ = [
        what
        for what, key in (("layout", "layout"), ("shield mode", "shield"), ("obs size", "obs_size"))
        if trained[key] != env[key]
    ]
    if trained["action_shape"] != env["action_shape"]:
        differ.append(f"action shape {trained['action_shape']} vs {env['action_shape']}")
    if trained["view"] == "centralized":
        if len(trained["agents"]) != len(env["agents"]):
            differ.append(f"agents ({len(trained['agents'])} vs {len(env['agents'])}: a centralized policy)")
        elif [trained["action_low"], trained["action_high"]] != [env["action_low"], env["action_high"]]:
            differ.append("action bounds")
    else:
        bounds = (trained["action_low"][0], trained["action_high"][0])
        for agent, low, high in zip(env["agents"], env["action_low"], env["action_high"], strict=True):
            if (low, high) != bounds:
                differ.append(
                    f"action bounds (trained on {bounds[0]} .. {bounds[1]}, {agent} has {low} .. {high})"
                )
                break
    if differ:
        raise ValueError(
            f"model trained on {_layout_text(trained)}, env has {_layout_text(env)}; "
            f"they differ in {', '.join(differ)}"
        )


class TrainedPolicy:
    """``policy(observations) -> actions`` on PettingZoo dicts, from an SB3 model.

    Parallel view: each agent's action from its own observation, all through the one shared
    network. Centralized view: the observations of all agents joined in agent order, the joint
    action split back. Deterministic (the distribution's mean) unless ``deterministic=False``.
    """

    def __init__(
        self,
        model: PPO,
        spec: Mapping[str, Any],
        agents: list[str],
        normalize: Callable[[np.ndarray], np.ndarray] | None = None,
        deterministic: bool = True,
    ):
        self.model = model
        self.spec = spec
        self.agents = agents
        self.normalize = normalize
        self.deterministic = deterministic

    def reset(self, observations: Mapping[str, np.ndarray] | None = None) -> None:
        """Nothing to reset: the policy has no memory (the baselines' interface)."""

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        central = self.spec["view"] == "centralized"
        names = self.agents if central else list(observations)
        obs = np.stack([np.asarray(observations[a], dtype=np.float32) for a in names])
        if central:
            obs = obs.reshape(1, -1)
        if self.normalize is not None:
            obs = self.normalize(obs)
        actions, _ = self.model.predict(obs, deterministic=self.deterministic)
        actions = actions.reshape(len(names), -1)
        return {a: actions[i] for i, a in enumerate(names)}


def load_policy(path: str | Path, env: ParallelEnv, deterministic: bool = True) -> TrainedPolicy:
    """Load a model saved by ``training.train`` (run folder or zip) as a policy for ``env``.

    ``env`` is a PettingZoo parallel env, shielded or not. Its view of the agents (named layout,
    shield mode, observation size, action space; for a centralized model also the number of
    agents) must be the one the model was trained on, else ``ValueError`` names both.
    """
    file = model_file(path)
    spec = saved_spec(file)
    check_compatible(spec, describe(env, spec["view"]))
    normalize = None
    if spec["normalize_obs"]:
        stats = file.with_name(NORMALIZER_FILE)
        if not stats.is_file():
            raise FileNotFoundError(
                f"{file} was trained on normalised observations; their statistics {stats} are missing "
                "(keep vecnormalize.pkl beside the model zip)"
            )
        with stats.open("rb") as f:
            normalize = pickle.load(f).normalize_obs
    model = PPO.load(file, device="cpu")
    return TrainedPolicy(model, spec, list(env.possible_agents), normalize, deterministic)
