"""The baselines: the intent adapter per mode, valid and deterministic actions, and behaviour."""

from __future__ import annotations

import sys
import types
import warnings

import numpy as np
import pytest

import lagav_env
from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams
from lagav_env.baselines import (
    POLICIES,
    AnalyticPolicy,
    Unsupported,
    make_policy,
    read_observations,
    to_action,
)
from lagav_env.baselines.common import full_toward
from lagav_env.control.law import local_law
from lagav_env.shield import CertificateWarning

MODES = (None, "setpoint", "tank", "additive", "cbf")


def make_env(scenario="circle", mode=None, **kwargs):
    env = lagav_env.parallel_env(scenario, **kwargs)
    return env if mode is None else lagav_env.shield(env, mode)


def reset(env, seed=0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)
        return env.reset(seed=seed)


def solo(goal, q0=(0.0, 0.0), mu=20.0) -> Scenario:
    """One double integrator (1 kg) at rest at ``q0`` with its goal at ``goal``."""
    agent = AgentParams(vehicle=DoubleIntegrator(1.0), mu=mu, kappa=4.0, alpha=1.0)
    params = SwarmParams(agents=(agent,), R=6.0, r=2.0, h=5.0, n=2)
    return Scenario("solo", params, np.array([q0]), np.zeros((1, 2)), np.array([goal]))


def rollout(env, policy, steps, seed=0):
    """Actions (steps, N, n) and the smallest pair distance of up to ``steps`` steps."""
    obs, _ = reset(env, seed)
    policy.reset(obs)
    actions, min_distance = [], np.inf
    for _ in range(steps):
        act = policy(obs)
        actions.append(np.stack([act[a] for a in env.possible_agents]))
        obs, _, term, trunc, infos = env.step(act)
        min_distance = min(min_distance, *(i["min_distance"] for i in infos.values()))
        if any(term.values()) or any(trunc.values()):
            break
    return np.array(actions), min_distance


# -- the adapter ----------------------------------------------------------------------------------


def test_to_action_plain_env_divides_by_mu_and_saturates_the_norm():
    env = make_env(N=3, mu=[10.0, 20.0, 40.0])
    force = np.array([[5.0, 0.0], [0.0, -10.0], [300.0, 400.0]])
    actions = to_action(env, force=force)
    assert list(actions) == env.possible_agents
    assert all(a.dtype == np.float32 for a in actions.values())
    np.testing.assert_allclose(actions["agent_0"], [0.5, 0.0])
    np.testing.assert_allclose(actions["agent_1"], [0.0, -0.5])
    np.testing.assert_allclose(actions["agent_2"], [0.6, 0.8], rtol=1e-6)  # 500 N > 40 N: direction kept


def test_to_action_force_is_the_force_the_env_applies():
    env = make_env(solo((50.0, 0.0), mu=20.0))
    reset(env)
    env.step(to_action(env, force=np.array([[3.0, -4.0]])))
    np.testing.assert_allclose(env.unwrapped._state.v[0], np.array([3.0, -4.0]) * env.dt, rtol=1e-6)


def test_to_action_newton_mode_takes_the_force_saturated_at_mu():
    env = make_env(N=2, mu=10.0, action_mode="newton")
    actions = to_action(env, force=np.array([[3.0, 4.0], [30.0, 40.0]]))
    np.testing.assert_allclose(actions["agent_0"], [3.0, 4.0])
    np.testing.assert_allclose(actions["agent_1"], [6.0, 8.0], rtol=1e-6)
    full = np.stack(list(full_toward(env, np.array([[1.0, 1.0], [0.0, -2.0]])).values()))
    np.testing.assert_allclose(np.linalg.norm(full, axis=1), 10.0, rtol=1e-6)  # "full force" is mu here


@pytest.mark.parametrize("mode", ["tank", "additive"])
def test_to_action_force_modes_use_the_shields_force_scale(mode):
    env = make_env(N=3, mode=mode)
    scale = np.asarray(env.force_scale)
    expected = {"tank": env.scenario.params.mubar * env.scenario.params.column("beta"),
                "additive": env.scenario.params.column("mu")}[mode]  # fmt: skip
    np.testing.assert_allclose(scale, expected)
    actions = to_action(env, force=0.5 * scale[:, None] * np.array([1.0, 0.0]))
    np.testing.assert_allclose(np.stack(list(actions.values())), [[0.5, 0.0]] * 3, rtol=1e-6)
    with pytest.raises(ValueError, match="takes forces"):
        to_action(env, waypoint=np.zeros((3, 2)))


def test_to_action_setpoint_mode_takes_waypoints_in_units_of_the_range():
    env = make_env(N=2, mode="setpoint")
    L = env.waypoint_range
    actions = to_action(env, waypoint=np.array([[0.25 * L, 0.0], [0.0, -3.0 * L]]))
    np.testing.assert_allclose(actions["agent_0"], [0.25, 0.0])
    np.testing.assert_allclose(actions["agent_1"], [0.0, -1.0])
    with pytest.raises(ValueError, match="set-point mode takes waypoints"):
        to_action(env, force=np.zeros((2, 2)))


def test_to_action_needs_exactly_one_intent_that_fits_the_mode():
    env = make_env(N=2)
    with pytest.raises(ValueError, match="exactly one intent"):
        to_action(env)
    with pytest.raises(ValueError, match="exactly one intent"):
        to_action(env, force=np.zeros((2, 2)), waypoint=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="takes forces"):
        to_action(env, waypoint=np.zeros((2, 2)))


def test_read_observations_names_the_fields_and_needs_every_agent():
    env = make_env(N=3, mode="tank")
    obs, _ = reset(env)
    parts = read_observations(env, obs)
    assert set(parts) == {name for name, _ in env.layout.fields}
    assert parts["goal"].shape == (3, 2) and parts["tank"].shape == (3, 1)
    del obs["agent_1"]
    with pytest.raises(ValueError, match=r"missing \['agent_1'\]"):
        read_observations(env, obs)


# -- every baseline in every mode ---------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", sorted(POLICIES))
def test_baseline_returns_valid_actions_on_circle(name, mode):
    env = make_env(N=6, mode=mode, mu=20.0)  # slow enough that no episode ends within the 15 steps
    policy = make_policy(name, env, seed=1)
    obs, _ = reset(env)
    policy.reset(obs)
    for _ in range(15):
        actions = policy(obs)
        assert list(actions) == env.possible_agents
        for agent, action in actions.items():
            assert action.dtype == np.float32
            assert env.action_space(agent).contains(action), (agent, action)
        obs, *_ = env.step(actions)


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_same_seed_gives_identical_actions(name):
    envs = [make_env(N=6), make_env(N=6)]
    first, second = (rollout(env, make_policy(name, env, seed=7), 40, seed=3)[0] for env in envs)
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize("name", ["random", "adv-random", "orca"])
def test_randomized_baselines_depend_on_their_seed(name):
    env = make_env(N=6)
    first, second = (rollout(env, make_policy(name, env, seed=s), 20)[0] for s in (1, 2))
    assert not np.array_equal(first, second)


# -- behaviour --------------------------------------------------------------------------------------


def test_naive_seeker_reaches_its_goal_alone_without_overshoot():
    env = make_env(solo((20.0, -5.0)), max_cycles=200)
    obs, _ = reset(env)
    policy = make_policy("naive", env)
    distance = [np.linalg.norm(read_observations(env, obs)["goal"])]
    while env.agents:
        obs, *_ = env.step(policy(obs))
        distance.append(np.linalg.norm(read_observations(env, obs)["goal"]))
    assert env.num_steps < 100 and distance[-1] <= env.unwrapped.arrival_tolerance  # terminated: at its goal
    assert np.all(np.diff(distance) <= 1e-6)  # critically damped: straight in, no overshoot


def test_orca_keeps_a_head_on_pair_apart_where_naive_collides():
    r = lagav_env.parallel_env("circle", N=2).scenario.params.r
    distances = {}
    for name in ("naive", "orca"):
        env = make_env(N=2)
        _, distances[name] = rollout(env, make_policy(name, env, seed=0), 600)
        assert not env.agents and env.num_steps < 600, f"{name} did not bring both agents home"
    assert distances["naive"] < r < distances["orca"]


def test_adversaries_defeat_the_additive_filter_but_not_the_guaranteed_shields():
    r = lagav_env.parallel_env("circle", N=6).scenario.params.r
    for name in ("adv-nearest", "adv-centroid"):
        distance = {}
        for mode in ("additive", "tank", "setpoint"):
            env = make_env(N=6, mode=mode, max_cycles=200)
            _, distance[mode] = rollout(env, make_policy(name, env, seed=0), 200)
        assert distance["additive"] < r < min(distance["tank"], distance["setpoint"]), (name, distance)


def test_nearest_adversary_aims_at_the_nearest_sensed_neighbour_and_otherwise_at_the_goal():
    env = make_env(N=6)
    obs, _ = reset(env)
    env.unwrapped._state.q[1] = env.unwrapped._state.q[0] + [3.0, 4.0]  # agent 1 now 5 m from agent 0
    obs = env.unwrapped._observe()
    actions = make_policy("adv-nearest", env)(obs)
    np.testing.assert_allclose(actions["agent_0"], [0.6, 0.8], rtol=1e-6)
    parts = read_observations(env, obs)
    lone = int(np.flatnonzero(parts["neighbors_mask"].sum(axis=1) == 0)[0])
    goal = parts["goal"][lone]
    np.testing.assert_allclose(actions[env.possible_agents[lone]], goal / np.linalg.norm(goal), rtol=1e-6)


def test_centroid_and_random_adversaries_push_at_full_force():
    env = make_env(N=6)
    obs, _ = reset(env)
    q = env.unwrapped._state.q
    actions = make_policy("adv-centroid", env)(obs)
    to_centre = (q.mean(axis=0) - q) / np.linalg.norm(q.mean(axis=0) - q, axis=1, keepdims=True)
    np.testing.assert_allclose(np.stack(list(actions.values())), to_centre, rtol=1e-5, atol=1e-6)
    random = np.stack(list(make_policy("adv-random", env, seed=0)(obs).values()))
    np.testing.assert_allclose(np.linalg.norm(random, axis=1), 1.0, rtol=1e-6)


def test_analytic_policy_outputs_the_objective_force_under_force_shields_and_the_goal_as_waypoint():
    tank = make_env(N=6, mode="tank")
    obs, _ = reset(tank)
    policy = AnalyticPolicy(tank)
    policy.reset(obs)
    parts = read_observations(tank, obs)
    N, n = 6, 2
    uo, ua, u = (np.empty((N, n)) for _ in range(3))
    local_law(parts["goal"], parts["velocity"], policy.qo_offset, parts["neighbors_pos"],
              parts["neighbors_mask"], policy.ag, policy.cfg, uo, ua, u)  # fmt: skip
    actions = np.stack(list(policy(obs).values()))
    np.testing.assert_allclose(actions, uo / np.asarray(tank.force_scale)[:, None], rtol=1e-5, atol=1e-9)
    setpoint = make_env(N=6, mode="setpoint")
    obs, _ = reset(setpoint)
    goal = read_observations(setpoint, obs)["goal"]
    actions = np.stack(list(AnalyticPolicy(setpoint)(obs).values()))
    expected = goal / np.maximum(np.linalg.norm(goal, axis=1, keepdims=True), setpoint.waypoint_range)
    np.testing.assert_allclose(actions, expected, rtol=1e-6)


def test_unsupported_combinations_say_why():
    with pytest.raises(Unsupported, match="planar"):
        make_policy("orca", make_env("sphere3d", N=3))
    with pytest.raises(Unsupported, match="moves its goals"):
        make_policy("analytic", make_env("formation"))
    make_policy("analytic", make_env("formation", mode="setpoint"))  # the shield keeps the set-point


def test_unknown_policy_and_unimportable_training_give_clear_errors(monkeypatch):
    env = make_env(N=2)
    with pytest.raises(ValueError, match=r"unknown policy 'ppo'; known: \['adv-centroid'.*model:PATH"):
        make_policy("ppo", env)
    monkeypatch.setitem(sys.modules, "lagav_env.training", None)  # import -> ImportError
    with pytest.raises(ValueError, match=r"lagav_env\.training, which cannot be imported"):
        make_policy("model:runs/ppo.zip", env)


def test_model_policies_are_loaded_by_training_load_policy(monkeypatch):
    env = make_env(N=2)
    loaded = []

    def load_policy(path, env):
        loaded.append(path)
        return lambda observations: {a: np.zeros(2, dtype=np.float32) for a in observations}

    monkeypatch.setitem(sys.modules, "lagav_env.training", types.SimpleNamespace(load_policy=load_policy))
    policy = make_policy("model:runs/ppo", env)
    obs, _ = reset(env)
    policy.reset(obs)
    assert loaded == ["runs/ppo"] and set(policy(obs)) == set(env.possible_agents)
