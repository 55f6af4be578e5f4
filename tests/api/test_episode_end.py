"""Episode end (truncation, arrival, collision) and the per-step costs and distances in ``info``."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import lagav_env
from lagav_env.episode import REWARD_WEIGHTS


def pair_distance(env, i=0, j=1) -> float:
    q = env._state.q
    return float(np.linalg.norm(q[i] - q[j]))


# -- truncation -----------------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["circle", "random", "sphere3d", "formation"])
def test_truncation_at_max_cycles(preset, zeros):
    env = lagav_env.parallel_env(preset, max_cycles=5)
    env.reset(seed=0)
    for step in range(1, 6):
        assert env.agents == env.possible_agents
        obs, rew, term, trunc, infos = env.step(zeros(env))
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(env.possible_agents)
        assert not any(term.values())
        assert all(trunc.values()) == (step == 5) and any(trunc.values()) == (step == 5)
    assert env.agents == []
    assert env.num_steps == 5


def test_truncation_of_the_aec_and_gymnasium_views():
    aec = lagav_env.env("circle", N=3, max_cycles=4)
    aec.reset(seed=0)
    turns = 0
    for _agent in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else np.zeros(2, np.float32))
        turns += 1
    assert turns == 3 * 4 + 3  # four cycles, then each agent steps once with None
    assert aec.agents == []

    genv = gymnasium.make(lagav_env.env_id("circle"), N=3, max_cycles=4)
    genv.reset(seed=0)
    for step in range(1, 5):
        _, _, terminated, truncated, _ = genv.step(np.zeros(6, np.float32))
        assert not terminated and truncated == (step == 4)


# -- arrival --------------------------------------------------------------------------------------


def test_termination_when_all_start_within_tolerance(swarm, zeros):
    q0 = [[0.0, 0.0], [50.0, 0.0], [0.0, 50.0]]
    goals = [[0.1, 0.0], [50.0, -0.3], [0.2, 50.2]]
    env = lagav_env.parallel_env(swarm(q0, goals=goals), arrival_tolerance=0.5)
    env.reset(seed=0)
    _, rew, term, trunc, infos = env.step(zeros(env))
    assert all(term.values()) and not any(trunc.values())
    assert all(info["arrived"] for info in infos.values())
    # the arrival bonus is for arriving during a step, not for starting there
    assert rew == {a: 0.0 for a in env.possible_agents}
    assert env.agents == []


def test_termination_when_the_last_agent_arrives(swarm):
    """Agent 0 sits on its goal; agent 1 is pushed 2 m to its goal (tolerance 0.5 m). The episode ends
    at the first step at whose end agent 1 is within the tolerance, and not before; the arrival
    bonus is paid once, in that step."""
    q0 = [[0.0, 0.0], [50.0, 0.0]]
    goals = [[0.0, 0.0], [52.0, 0.0]]
    env = lagav_env.parallel_env(swarm(q0, goals=goals, mu=10.0), arrival_tolerance=0.5)
    env.reset(seed=0)
    push = {"agent_0": np.zeros(2), "agent_1": np.array([0.1, 0.0])}  # 1 N on 1 kg
    steps = 0
    for steps in range(1, 100):  # noqa: B007 - read after the loop
        d_before = np.linalg.norm(env._state.q[1] - goals[1])
        _, rew, term, trunc, infos = env.step(push)
        d = np.linalg.norm(env._state.q[1] - goals[1])
        assert infos["agent_0"]["arrived"] is True
        arrived = bool(d <= 0.5)
        assert infos["agent_1"]["arrived"] is arrived
        assert all(term.values()) is arrived and any(term.values()) is arrived
        assert not any(trunc.values())
        effort = REWARD_WEIGHTS["effort"] * 0.1**2 * env.dt
        bonus = REWARD_WEIGHTS["arrival"] * arrived
        assert rew["agent_1"] == pytest.approx(d_before - d + bonus - effort, rel=1e-9, abs=1e-12)
        assert rew["agent_0"] == 0.0
        if arrived:
            break
    assert 10 < steps < 30 and env.agents == []


def test_termination_wins_over_truncation_in_the_same_step(swarm, zeros):
    env = lagav_env.parallel_env(
        swarm([[0.0, 0.0], [9.0, 0.0]], goals=[[0.0, 0.0], [9.0, 0.0]]), max_cycles=1
    )
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(zeros(env))
    assert all(term.values()) and not any(trunc.values())


# -- collisions -----------------------------------------------------------------------------------


def test_terminate_on_collision_when_pushed_together(swarm):
    """Two agents 20 m apart pushed at each other at full force: the episode runs while they are
    more than r apart and terminates (all agents) in the step where they first come within r."""
    env = lagav_env.parallel_env(swarm([[-10.0, 0.0], [10.0, 0.0]]), terminate_on_collision=True)
    env.reset(seed=0)
    r = env.scenario.params.r
    push = {"agent_0": np.array([1.0, 0.0]), "agent_1": np.array([-1.0, 0.0])}
    for _ in range(100):
        _, rew, term, trunc, infos = env.step(push)
        if not any(term.values()):
            assert pair_distance(env) > r and infos["agent_0"]["cost"] == 0
            continue
        assert all(term.values()) and not any(trunc.values())
        assert infos["agent_0"]["cost"] == infos["agent_1"]["cost"] == 1
        assert infos["agent_0"]["min_distance"] <= r
        assert rew["agent_0"] < -REWARD_WEIGHTS["collision"] + 1.0  # the collision penalty is paid
        break
    else:
        pytest.fail("never terminated")
    assert env.agents == []


def test_without_terminate_on_collision_the_episode_goes_on(swarm):
    env = lagav_env.parallel_env(swarm([[-0.9, 0.0], [0.9, 0.5]]))  # 1.87 m apart, r = 2
    env.reset(seed=0)
    for _ in range(3):
        _, _, term, trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
        assert infos["agent_0"]["cost"] == 1
        assert not any(term.values()) and not any(trunc.values())


def test_cost_counts_neighbours_inside_r(swarm):
    """Agents at rest: agent 0 has agents 1 (1 m) and 2 (1.5 m) inside r = 2, and agent 3 exactly at
    r (inside: ``d <= r``); the others are more than r apart (1-2: 2.5 m, 1-3: 2.24 m, 2-3: 2.5 m);
    agent 4 is alone."""
    q0 = [[0.0, 0.0], [1.0, 0.0], [-1.5, 0.0], [0.0, 2.0], [30.0, 0.0]]
    env = lagav_env.parallel_env(swarm(q0, r=2.0))
    env.reset(seed=0)
    _, rew, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    cost = [infos[a]["cost"] for a in env.possible_agents]
    assert cost == [3, 1, 1, 1, 0]
    nearest = [infos[a]["min_distance"] for a in env.possible_agents]
    np.testing.assert_allclose(nearest, [1.0, 1.0, 1.5, 2.0, 29.0], rtol=1e-12)
    # at rest and without effort, the reward is the collision penalty alone
    for a, c in zip(env.possible_agents, cost, strict=True):
        assert rew[a] == pytest.approx(-REWARD_WEIGHTS["collision"] * c, abs=1e-12)
    env = lagav_env.parallel_env(swarm(q0, r=2.0), reward_weights={"collision": 0.5})
    env.reset(seed=0)
    _, rew, _, _, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert rew["agent_0"] == pytest.approx(-1.5, abs=1e-12)


def test_min_distance_sees_a_pass_through_within_one_step(swarm):
    """Closing at 60 m/s from 3 m apart (0.1 m lateral offset), the pair passes within one 0.1 s
    step and ends it 3 m apart again (on swapped sides): min_distance is the closest approach, far
    below the end distance, and the brush counts as a collision (cost) and ends the episode."""
    q0 = [[-1.5, 0.05], [1.5, -0.05]]
    v0 = [[30.0, 0.0], [-30.0, 0.0]]
    env = lagav_env.parallel_env(swarm(q0, v0), dt=0.1, substeps=10, terminate_on_collision=True)
    env.reset(seed=0)
    _, _, term, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    end = pair_distance(env)
    assert env._state.q[0, 0] > env._state.q[1, 0]  # they did pass
    assert end == pytest.approx(np.hypot(3.0, 0.1), rel=1e-9)
    for a in env.possible_agents:
        assert infos[a]["min_distance"] < end
        assert infos[a]["min_distance"] <= 0.1 + 1e-9
        assert infos[a]["cost"] == 1
    assert all(term.values())


def test_min_distance_includes_the_end_of_the_step(swarm):
    """Info is about the environment step just taken, end included ("over every kernel step of this
    environment step (not just at its end)"). Two agents closing at constant speed: the distance
    falls through the step, so the smallest is the end-of-step distance, the one the observation
    shows."""
    q0 = [[-5.0, 0.0], [5.0, 0.0]]
    v0 = [[5.0, 0.0], [-5.0, 0.0]]
    env = lagav_env.parallel_env(swarm(q0, v0), dt=0.1, substeps=10)
    env.reset(seed=0)
    for _ in range(5):
        *_, infos = env.step({a: np.zeros(2) for a in env.agents})
        end = pair_distance(env)
        for a in env.possible_agents:
            assert infos[a]["min_distance"] <= end + 1e-12, (infos[a]["min_distance"], end)


def test_collision_at_the_end_of_a_step_is_counted_in_that_step(swarm):
    """Closing at 10 m/s from 2.95 m, the pair ends the first 0.1 s step 1.95 m apart, inside r = 2:
    that step must carry the cost (and with terminate_on_collision end the episode), not the next."""
    q0 = [[-1.475, 0.0], [1.475, 0.0]]
    v0 = [[5.0, 0.0], [-5.0, 0.0]]
    env = lagav_env.parallel_env(swarm(q0, v0, r=2.0), dt=0.1, substeps=10, terminate_on_collision=True)
    env.reset(seed=0)
    _, _, term, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert pair_distance(env) == pytest.approx(1.95, rel=1e-9)
    assert [infos[a]["cost"] for a in env.possible_agents] == [1, 1]
    assert all(term.values())


def test_a_collision_before_the_episode_is_not_charged_to_its_first_step(swarm):
    """The reset state is not part of any environment step: a pair that starts 1.9 m apart (inside
    r = 2) and separates at 20 m/s is 2.1 m apart after the first 0.01 s kernel step, so no kernel
    step of the first environment step ends inside r. Charging the state at the start of a step
    charges every instant twice: once to the step it ends, once to the step it starts."""
    q0 = [[-0.95, 0.0], [0.95, 0.0]]
    v0 = [[-10.0, 0.0], [10.0, 0.0]]
    env = lagav_env.parallel_env(swarm(q0, v0, r=2.0), dt=0.1, substeps=10, terminate_on_collision=True)
    env.reset(seed=0)
    _, _, term, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert pair_distance(env) == pytest.approx(3.9, rel=1e-9)
    assert [infos[a]["cost"] for a in env.possible_agents] == [0, 0]
    assert not any(term.values())


def test_time_cost_charges_agents_away_from_their_goals():
    """Agents at rest: the time cost is -time * dt for each agent outside arrival_tolerance, 0 inside."""
    env = lagav_env.parallel_env("circle", N=3, reward_weights={"time": 2.0, "effort": 0.0})
    env.reset(seed=0)
    env._state.q[1] = env.scenario.goals[1]  # agent_1 already at its goal
    env._goal_dist = env._goal_distances()
    env._reached[1] = True  # its arrival bonus is already paid
    _, rew, _, _, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert rew["agent_0"] == pytest.approx(-2.0 * env.dt, abs=1e-12)
    assert rew["agent_1"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("shield", ["tank", "setpoint", None])
def test_store_weight_pays_the_change_of_the_fill(shield):
    """The ``store`` term is ``store * (f - f_prev)``, f the tank or bank fill the observation
    carries: two envs differing only in that weight differ by it on every step, from the step
    after reset (whose fill is the full tank, not the empty one before the shield filled it); it
    sums to ``store * (f_end - f_0)`` and is 0 without a store."""
    options = {"N": 4, "jitter": 1.0, "mass": 1.0, "mu": 500.0, "kappa": 2.0, "max_cycles": 40}
    envs = []
    for weight in (0.0, 7.0):
        env = lagav_env.parallel_env("circle", reward_weights={"store": weight}, **options)
        envs.append(lagav_env.shield(env, mode=shield) if shield else env)
    for env in envs:
        obs, _ = env.reset(seed=3)
    store = getattr(envs[1], "store", None)  # "tank" or "bank": the observation field

    def fill_of(obs):
        field = envs[1].observation_layout()[store] if store else None
        return np.array([obs[a][field][0] if store else 0.0 for a in obs])

    fills = [fill_of(obs)]
    rng = np.random.default_rng(0)
    total = np.zeros(4)
    while envs[1].agents:
        actions = {a: rng.uniform(-1, 1, 2) for a in envs[1].agents}
        (_, base, *_), (obs, shaped, *_) = (env.step(actions) for env in envs)
        fills.append(fill_of(obs))
        diff = np.array([shaped[a] - base[a] for a in shaped])
        np.testing.assert_allclose(diff, 7.0 * (fills[-1] - fills[-2]), atol=1e-5)  # float32 fills
        total += diff
    np.testing.assert_allclose(total, 7.0 * (fills[-1] - fills[0]), atol=1e-4)
    if shield == "tank":
        assert fills[0].min() > 0.99 and np.ptp(np.array(fills)) > 0.1  # started full, then spent
    if shield is None:
        assert not total.any()


def own_energy(env) -> np.ndarray:
    """``(T_i + KE_i / mubar_i) / Tbar_i`` from the env's state, through the vehicles' own
    :meth:`kinetic_energy` (0 for an agent without a store)."""
    state, params = env.unwrapped._state, env.unwrapped.scenario.params
    kinetic = np.array(
        [a.vehicle.kinetic_energy(q, v) for a, q, v in zip(params.agents, state.q, state.v, strict=True)]
    )
    cap = state.store_cap
    return np.where(cap > 0, (state.store + kinetic / params.mubar) / np.where(cap > 0, cap, 1.0), 0.0)


@pytest.mark.parametrize(
    "shield, vehicle",
    [
        ("tank", "double_integrator"),
        ("tank", "terrain"),
        ("setpoint", "double_integrator"),
        (None, "double_integrator"),
    ],
)
def test_energy_weight_pays_the_change_of_store_plus_kinetic_energy(shield, vehicle):
    """The ``energy`` term is ``energy * (e - e_prev)``, ``e = (T + KE / mubar) / Tbar``: two envs
    differing only in that weight differ by it on every step, and it is 0 without a shield's store
    (whatever banks the plain env's state carries for the paper's law)."""
    options = {
        "N": 4,
        "jitter": 1.0,
        "mass": 1.0,
        "mu": 500.0,
        "kappa": 2.0,
        "max_cycles": 40,
        "vehicle": vehicle,
    }
    envs = []
    for weight in (0.0, 7.0):
        env = lagav_env.parallel_env("circle", reward_weights={"energy": weight}, **options)
        envs.append(lagav_env.shield(env, mode=shield) if shield else env)
    for env in envs:
        env.reset(seed=3)
    energy_of = own_energy if shield else lambda env: np.zeros(4)  # the plain env has no store
    energies = [energy_of(envs[1])]
    rng = np.random.default_rng(0)
    while envs[1].agents:
        actions = {a: rng.uniform(-1, 1, 2) for a in envs[1].agents}
        (_, base, *_), (_, shaped, *_) = (env.step(actions) for env in envs)
        energies.append(energy_of(envs[1]))
        diff = np.array([shaped[a] - base[a] for a in shaped])
        np.testing.assert_allclose(diff, 7.0 * (energies[-1] - energies[-2]), atol=1e-9)
    assert shield is None or np.ptp(np.array(energies)) > 0.01


def test_a_lone_agent_under_the_tank_keeps_its_energy():
    """With ``refill = 1`` and nobody within R, what the tank pays goes into the motion and what the
    damping or a braking force takes comes back (the discrete accounting is exact for a double
    integrator): ``e`` stays 1, and braking to rest fills the tank to its capacity again."""
    env = lagav_env.shield(
        lagav_env.parallel_env("circle", N=2, mass=1.0, mu=500.0, kappa=2.0, max_cycles=2000), mode="tank"
    )
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    state = env.unwrapped._state
    for _ in range(20):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        np.testing.assert_allclose(own_energy(env), 1.0, atol=1e-12)
    assert state.store.min() < 0.9 * state.store_cap.min()  # the motion holds a share of it
    while np.abs(state.v).max() > 1e-4 and env.agents:
        env.step(braking(env))
    np.testing.assert_allclose(own_energy(env), 1.0, atol=1e-12)
    np.testing.assert_allclose(state.store, state.store_cap, rtol=1e-7)


def braking(env) -> dict[str, np.ndarray]:
    """Actions against each agent's velocity that take half of it away in one step (mass 1), at
    most the full force."""
    v = env.unwrapped._state.v * 0.5 / (env.force_limit[:, None] * env.dt)
    return {a: -v[i] / max(np.linalg.norm(v[i]), 1.0) for i, a in enumerate(env.agents)}
