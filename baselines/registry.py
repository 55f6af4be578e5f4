"""Policies by name: the baselines, and learned models as ``"model:PATH"``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lagav_env._cli_checks import install, require
from lagav_env.baselines.adversarial import CentroidAdversary, NearestNeighbourAdversary, RandomAdversary
from lagav_env.baselines.analytic import AnalyticPolicy
from lagav_env.baselines.common import ActionDict, Baseline, ObsDict
from lagav_env.baselines.orca import ORCAPolicy
from lagav_env.baselines.simple import NaiveGoalSeeker, RandomPolicy

#: Name -> baseline class; each is built as ``cls(env, seed=seed)``.
POLICIES: dict[str, type[Baseline]] = {
    "analytic": AnalyticPolicy,
    "naive": NaiveGoalSeeker,
    "random": RandomPolicy,
    "orca": ORCAPolicy,
    "adv-nearest": NearestNeighbourAdversary,
    "adv-centroid": CentroidAdversary,
    "adv-random": RandomAdversary,
}
MODEL_PREFIX = "model:"
#: Policy (``MODEL_PREFIX``: every model) -> the optional extra of pyproject.toml and the modules it needs.
POLICY_EXTRAS = {"orca": ("baselines", ("pyrvo",)), MODEL_PREFIX: ("train", ("stable_baselines3", "torch"))}


class LearnedPolicy(Baseline):
    """A learned model's callable (``training.load_policy(path, env)``) behind the baseline contract."""

    def __init__(self, env: Any, act: Callable[[ObsDict], ActionDict], path: str):
        super().__init__(env)
        self.act = act
        self.path = path

    def __call__(self, observations: ObsDict) -> ActionDict:
        return self.act(observations)


def check_policy_name(name: str) -> None:
    """Raise ``ValueError`` naming the allowed policies unless ``name`` is one or ``model:PATH``."""
    if name in POLICIES or (name.startswith(MODEL_PREFIX) and len(name) > len(MODEL_PREFIX)):
        return
    raise ValueError(f"unknown policy {name!r}; known: {sorted(POLICIES)} or {MODEL_PREFIX}PATH")


def require_policy(name: str, hint: str = "") -> None:
    """Raise :class:`~lagav_env._cli_checks.MissingExtra` (a ``ValueError`` and an ``ImportError``)
    naming the missing module and its install line if policy ``name`` needs an extra that is not
    installed (:data:`POLICY_EXTRAS`); ``hint`` is appended to the message."""
    key = MODEL_PREFIX if name.startswith(MODEL_PREFIX) else name
    if key in POLICY_EXTRAS:
        extra, modules = POLICY_EXTRAS[key]
        require(extra, *modules, needs=f"policy {name!r} needs", hint=hint)


def make_policy(name: str, env: Any, seed: int | np.random.Generator | None = None) -> Baseline:
    """The policy ``name`` for ``env``: a key of :data:`POLICIES`, or ``"model:PATH"`` for a model
    saved by ``training`` (loaded by ``training.load_policy(PATH, env)``; ``seed`` unused).

    Raises
    ------
    ValueError
        Unknown name (lists the known ones); an extra the policy needs is missing
        (:func:`require_policy`); no model at ``PATH``; whatever ``load_policy`` raises for a model
        that does not fit ``env``.
    lagav_env.baselines.common.Unsupported
        The policy cannot run on ``env`` (e.g. ORCA in 3-D).
    """
    check_policy_name(name)
    require_policy(name)
    if name in POLICIES:
        return POLICIES[name](env, seed=seed)
    path = name[len(MODEL_PREFIX) :]
    try:
        from lagav_env.training import load_policy
    except ImportError as err:
        raise ValueError(
            f"policy {name!r} needs lagav_env.training, which cannot be imported ({err}): {install('train')}"
        ) from err
    try:
        act = load_policy(path, env)
    except FileNotFoundError as err:
        raise ValueError(f"policy {name!r}: {err}") from err
    return LearnedPolicy(env, act, path)
