"""Infos carry the same keys, with the same types, at reset and at every step (plain env, every
shield, the AEC and Gymnasium views), and the registry ids build shielded envs.

Trainers that build their info specs from ``reset()`` (TorchRL's ``PettingZooWrapper``) would
otherwise drop ``cost`` from every step, or fail on the keys a shield adds.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pettingzoo
import pytest

import lagav_env
from lagav_env.shield import SHIELD_MODES, ShieldedEnv

BASE_KEYS = {"cost", "min_distance", "arrived", "saturated", "control_ratio", "neighbors_in_range"}
SHIELD_KEYS = {
    "setpoint": {"shield_active", "shield_delta", "certified", "w_increase", "w_step_increase", "bank"},
    "tank": {"shield_active", "shield_delta", "certified", "w_increase", "w_step_increase", "tank"},
    "additive": {"shield_active", "shield_delta", "certified", "w_increase", "w_step_increase"},
    "cbf": {"shield_active", "shield_delta", "certified", "cbf_infeasible", "cbf_infeasible_total"},
}
MODES = [None, *sorted(SHIELD_MODES)]


def make(mode, **overrides):
    return lagav_env.parallel_env("circle", N=6, shield=mode, **overrides)


def signature(info: dict) -> dict[str, type]:
    return {key: type(value) for key, value in info.items()}


@pytest.mark.parametrize("mode", MODES)
def test_reset_infos_have_the_keys_and_types_of_every_step(mode):
    env = make(mode, max_cycles=4)
    _, reset_infos = env.reset(seed=3)
    expected = BASE_KEYS | SHIELD_KEYS.get(mode, set())
    assert set(reset_infos) == set(env.possible_agents)
    for info in reset_infos.values():
        assert set(info) == expected
    rng = np.random.default_rng(3)
    while env.agents:
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        *_, infos = env.step(actions)
        for agent, info in infos.items():
            assert signature(info) == signature(reset_infos[agent])


@pytest.mark.parametrize("mode", MODES)
def test_reset_infos_describe_the_initial_state_and_nothing_yet(mode):
    env = make(mode)
    _, infos = env.reset(seed=5)
    q = env.unwrapped._state.q
    gaps = np.linalg.norm(q[:, None] - q[None], axis=-1) + np.diag(np.full(len(q), np.inf))
    base = env.unwrapped
    for i, agent in enumerate(env.possible_agents):
        info = infos[agent]
        assert info["min_distance"] == pytest.approx(gaps[i].min(), rel=1e-12)
        assert info["cost"] == int(np.sum(gaps[i] <= base.scenario.params.r))
        assert info["neighbors_in_range"] == int(np.sum(gaps[i] <= base.scenario.params.R))
        assert (info["control_ratio"], info["saturated"]) == (0.0, False)
        assert info["arrived"] == bool(np.linalg.norm(base.scenario.goal(0.0)[i] - q[i]) <= 0.5)
        if mode is None:
            continue
        assert (info["shield_active"], info["shield_delta"]) == (False, 0.0)
        assert info["certified"] is env.certified
        if mode == "cbf":
            assert (info["cbf_infeasible"], info["cbf_infeasible_total"]) == (0, 0)
        else:
            assert (info["w_increase"], info["w_step_increase"]) == (0.0, 0.0)
        if mode in ("setpoint", "tank"):
            assert info[SHIELD_KEYS[mode].difference(SHIELD_KEYS["additive"]).pop()] == pytest.approx(
                base._state.store[i]
            )


def test_a_crowded_reset_reports_its_collision_cost(swarm):
    """The reset's ``cost`` is the initial state's: two agents placed within r of each other."""
    _, infos = lagav_env.parallel_env(swarm([[0.0, 0.0], [1.5, 0.0]])).reset(seed=0)
    assert [infos[a]["cost"] for a in ("agent_0", "agent_1")] == [1, 1]
    assert infos["agent_0"]["min_distance"] == pytest.approx(1.5)


@pytest.mark.parametrize("mode", MODES)
def test_aec_and_gymnasium_views_keep_the_keys(mode):
    aec = lagav_env.env("circle", N=4, shield=mode)
    aec.reset(seed=0)
    reset_keys = set(aec.infos["agent_0"])
    aec.step(aec.action_space("agent_0").sample())
    assert set(aec.infos["agent_0"]) == reset_keys
    genv = gymnasium.make(lagav_env.env_id("circle"), N=4, shield=mode)
    _, info = genv.reset(seed=0)
    _, _, _, _, step_info = genv.step(genv.action_space.sample())
    assert set(info) == set(step_info) == {"agents", "cost"}
    assert set(info["agents"]["agent_0"]) == set(step_info["agents"]["agent_0"]) == reset_keys


@pytest.mark.skipif(not hasattr(pettingzoo, "register"), reason="PettingZoo < 1.27 has no registry")
def test_pettingzoo_registry_builds_shielded_envs():
    env = pettingzoo.make("parallel", lagav_env.env_id("circle"), N=4, shield="setpoint",
                          shield_options={"waypoint_range": 2.0})  # fmt: skip
    assert isinstance(env, ShieldedEnv) and env.shield_mode == "setpoint" and env.waypoint_range == 2.0
    aec = pettingzoo.make("aec", lagav_env.env_id("circle"), N=4, shield="tank", max_cycles=5)
    assert aec.unwrapped.max_cycles == 5
    aec.reset(seed=1)
    assert "tank" in aec.infos["agent_0"]


def test_gymnasium_registry_builds_shielded_envs():
    genv = gymnasium.make(lagav_env.env_id("crossing"), N=4, shield="tank")
    par = genv.unwrapped.par
    assert isinstance(par, ShieldedEnv) and par.shield_mode == "tank"
    size = par.observation_space("agent_0").shape[0]
    assert genv.observation_space.shape == (4 * size,)
    assert size == lagav_env.parallel_env("crossing", N=4).layout.size + 1  # the tank's fill


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"shield": "magic"}, "unknown shield mode 'magic'"),
        ({"strict": True}, "need a shield mode"),
        ({"shield_options": {"margin": 0.2}}, "need a shield mode"),
        ({"shield": "tank", "shield_options": [("margin", 0.2)]}, "shield_options must be a mapping"),
        (
            {"shield": "tank", "shield_options": {"waypoint_range": 1.0}},
            "applies to the 'setpoint' shield only",
        ),
        ({"shield": "tank", "shield_options": {"colour": 1}}, "unknown shield option"),
    ],
)
def test_bad_shield_arguments_say_what_is_allowed(kwargs, message):
    with pytest.raises(ValueError, match=message):
        lagav_env.parallel_env("circle", N=4, **kwargs)
