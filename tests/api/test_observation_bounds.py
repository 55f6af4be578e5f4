"""Finite observation bounds where the physics gives them, and observations that keep inside.

Normalising wrappers read ``space.low``/``space.high``; a bound the observations leave would be a
silent wrong answer, so every bound is checked against episodes that push the swarm hard.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lagav_env
from lagav_env.baselines.registry import make_policy
from lagav_env.sensing import base_layout
from lagav_env.shield import CertificateWarning


def field_bounds(env, agent="agent_0"):
    space = env.observation_space(agent)
    return {name: (space.low[s], space.high[s]) for name, s in env.observation_layout().items()}


def test_plain_env_bounds_only_what_the_physics_bounds():
    env = lagav_env.parallel_env("circle", N=6)
    R = env.scenario.params.R
    bounds = field_bounds(env)
    for name in ("goal", "velocity", "neighbors_vel"):
        low, high = bounds[name]
        assert np.all(low == -np.inf) and np.all(high == np.inf), name
    assert np.all(bounds["neighbors_pos"][0] == np.float32(-R)) and np.all(
        bounds["neighbors_pos"][1] == np.float32(R)
    )
    assert np.all(bounds["neighbors_mask"][0] == 0) and np.all(bounds["neighbors_mask"][1] == 1)


@pytest.mark.parametrize("mode", ["setpoint", "tank"])
def test_certified_shields_bound_the_speeds_by_eta(mode):
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=6), mode)
    eta = env.unwrapped.scenario.params.agents[0].eta
    bounds = field_bounds(env)
    assert np.all(bounds["velocity"][1] == np.float32(eta)) and np.all(
        bounds["velocity"][0] == np.float32(-eta)
    )
    assert np.all(bounds["neighbors_vel"][1] == np.float32(2 * eta))
    fill = "tank" if mode == "tank" else "bank"
    assert (bounds[fill][0][0], bounds[fill][1][0]) == (0.0, 1.0)
    assert np.all(bounds["goal"][1] == np.inf)
    if mode == "setpoint":
        assert np.all(bounds["setpoint"][1] == np.inf)  # the set-point may lag far behind its target


@pytest.mark.parametrize("mode", ["additive", "cbf"])
def test_uncertified_shields_keep_the_plain_bounds(mode):
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=6), mode)
    assert np.all(field_bounds(env)["velocity"][1] == np.inf)


@pytest.mark.parametrize(
    ("mode", "policy"), [(None, "adv-nearest"), ("tank", "adv-centroid"), ("setpoint", "adv-nearest"),
                         ("cbf", "adv-random")]
)  # fmt: skip
def test_observations_stay_in_their_space_under_adversaries_and_noise(mode, policy):
    env = lagav_env.parallel_env("random", N=10, obs_noise=2.0, max_cycles=60, shield=mode)
    space = env.observation_space("agent_0")
    act = make_policy(policy, env, seed=1)
    obs, _ = env.reset(seed=1)
    act.reset(obs)
    while env.agents:
        for agent, o in obs.items():
            assert space.contains(o), (agent, o[~((o >= space.low) & (o <= space.high))])
        obs, *_ = env.step(act(obs))


def test_a_start_faster_than_eta_is_clipped_into_the_space_with_a_warning(request):
    swarm = request.getfixturevalue("swarm")
    fast = swarm([[0.0, 0.0], [20.0, 0.0]], v0=[[1e3, 0.0], [0.0, 0.0]])
    env = lagav_env.shield(lagav_env.parallel_env(fast), "tank")
    eta = fast.params.agents[0].eta
    assert eta < 1e3
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obs, infos = env.reset(seed=0)
    assert infos["agent_0"]["certified"] is False
    assert obs["agent_0"][env.observation_layout()["velocity"]][0] == np.float32(eta)
    assert any("left its bounds" in str(w.message) and w.category is CertificateWarning for w in caught)
    assert env.observation_space("agent_0").contains(obs["agent_0"])


def test_bounds_of_an_unknown_field_are_refused():
    with pytest.raises(ValueError, match=r"no observation fields \['speed'\]"):
        base_layout(2, 3).bounds({"speed": (0.0, 1.0)})
