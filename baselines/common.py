"""What every baseline shares: the policy contract, reading observations by name, and the adapter
from a policy's intent (a force, or a waypoint) to the action of the environment's mode.

What an action ``a_i`` (norm-saturated to ``||a_i|| <= 1``) means in each ``env.shield_mode``:

* ``None`` (plain environment): the whole force, ``env.force_scale[i] * a_i`` newtons
  (``force_scale = mu``). With ``action_mode="newton"`` the action is the force itself, at most
  ``mu_i`` in norm.
* ``"tank"``, ``"additive"``: the objective force only, ``env.force_scale[i] * a_i`` newtons
  (the objective's budget ``mubar_i beta_i`` for the tank, ``mu_i`` for the additive filter); the
  shield adds the avoidance and the damping.
* ``"cbf"``: the whole desired force ``u^L_i = env.force_scale[i] * a_i`` newtons (``mu_i``), as
  on the plain environment; the shield applies the nearest force its CBF-QP allows and adds
  nothing (no avoidance term, no damping), so a policy gives here what it would give unshielded.
* ``"setpoint"``: a waypoint ``q_i + env.waypoint_range * a_i``; the paper's law drives the
  agent toward it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from lagav_env.saturation import saturate
from lagav_env.shield import SHIELD_MODES

#: Observations and actions as PettingZoo dicts: agent name -> array.
ObsDict = Mapping[str, np.ndarray]
ActionDict = dict[str, np.ndarray]


class Unsupported(ValueError):
    """The policy cannot run on this environment (ORCA in 3-D, a set-point kept against moving goals).

    The evaluation records the reason and skips the combination instead of failing.
    """


class Baseline:
    """The contract of every baseline: ``policy(observations) -> actions`` and ``reset(observations)``.

    Parameters
    ----------
    env
        The environment, plain or shielded, whose observations the policy reads (every agent's:
        the baselines act for the whole swarm, each agent from its own observation unless a class
        says otherwise).
    seed : int, numpy.random.Generator or None
        Seeds ``self.rng``, the only source of randomness of a randomized baseline; deterministic
        baselines ignore it.
    """

    def __init__(self, env: Any, seed: int | np.random.Generator | None = None):
        if env.shield_mode is not None and env.shield_mode not in SHIELD_MODES:
            raise ValueError(f"unknown shield mode {env.shield_mode!r}; known: None, {list(SHIELD_MODES)}")
        self.env = env
        self.rng = np.random.default_rng(seed)

    def reset(self, observations: ObsDict) -> None:
        """Start an episode from the observations ``env.reset`` returned (default: nothing to do)."""

    def __call__(self, observations: ObsDict) -> ActionDict:
        raise NotImplementedError


def read_observations(env: Any, observations: ObsDict) -> dict[str, np.ndarray]:
    """Every agent's observation as named float64 arrays of shape ``(N, *field shape)``.

    Rows follow ``env.possible_agents``; the fields are those of ``env.layout`` (including a
    shield's ``setpoint`` or ``tank``). Every agent must be present (agents stay until the end).
    """
    agents = env.possible_agents
    if set(observations) != set(agents):
        missing = [a for a in agents if a not in observations]
        raise ValueError(
            f"the baselines need every agent's observation (agents stay until the episode ends); "
            f"missing {missing}, unknown {sorted(set(observations) - set(agents))}"
        )
    flat = np.stack([np.asarray(observations[a], dtype=float) for a in agents])
    return env.layout.unflatten(flat)


def unit(x: np.ndarray) -> np.ndarray:
    """Each row divided by its norm; zero rows stay zero."""
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.divide(x, norm, out=np.zeros_like(x, dtype=float), where=norm > 0)


def to_action(env: Any, force: np.ndarray | None = None, waypoint: np.ndarray | None = None) -> ActionDict:
    """The environment's actions for a policy's intent, given as exactly one of:

    Parameters
    ----------
    env
        Plain or shielded environment; its ``shield_mode`` says what an action means.
    force : (N, n) array, optional
        Desired force in newtons (in ``"tank"`` / ``"additive"`` mode: the objective force; in
        ``"cbf"`` mode the whole force, before the QP), for
        the force modes: ``a = sat(force, force_limit) / force_scale``, so a force beyond the
        budget ``env.force_limit`` keeps its direction at the full budget.
    waypoint : (N, n) array, optional
        Desired waypoint offset ``q^w_i - q_i`` in metres, for ``"setpoint"`` mode:
        ``a = sat(waypoint / waypoint_range)``, so a farther waypoint is moved to full range along
        the same direction.

    Raises
    ------
    ValueError
        If not exactly one intent is given, or it does not fit the mode (a force in set-point
        mode, a waypoint in a force mode): the two are not interchangeable without a model of the
        law behind the shield, so no conversion is made.
    """
    if (force is None) == (waypoint is None):
        raise ValueError("give exactly one intent: force=(N, n) newtons or waypoint=(N, n) metres")
    mode = env.shield_mode
    if env.action_kind == "waypoint":
        if waypoint is None:
            raise ValueError(
                "set-point mode takes waypoints (the shield's law makes the force); this policy gives a "
                "force. Use it on the plain env or the 'tank'/'additive' shields."
            )
        action = saturate(np.asarray(waypoint, dtype=float) / env.waypoint_range)
    else:
        if force is None:
            raise ValueError(
                f"shield mode {mode!r} takes forces; this policy gives waypoints. Use it with the "
                "'setpoint' shield."
            )
        action = saturate(np.asarray(force, dtype=float), env.force_limit) / env.force_scale[:, None]
    action = action.astype(np.float32)
    return {a: action[i] for i, a in enumerate(env.possible_agents)}


def full_toward(env: Any, direction: np.ndarray) -> ActionDict:
    """The largest intent along ``direction`` (N, n): the full ``env.force_limit`` in the force
    modes, a waypoint at full range (``waypoint_range``) in set-point mode; zero rows give zero
    actions."""
    direction = unit(np.asarray(direction, dtype=float))
    if env.action_kind == "waypoint":
        return to_action(env, waypoint=direction * env.waypoint_range)
    return to_action(env, force=direction * env.force_limit[:, None])
