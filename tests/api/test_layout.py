"""The named observation layout: fields, tiling, nearest-first neighbours, mask, relative frames."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import lagav_env
from lagav_env.scenarios import PRESETS

FIELDS = ("goal", "velocity", "neighbors_pos", "neighbors_vel", "neighbors_mask")


def assert_matches_reference(env, obs, infos=None) -> np.ndarray:
    """Check every agent's observation against ``env._state`` by brute force (float64); returns the
    number of agents within R of each agent.

    Ties in distance may fill slots in either order, so each filled slot is matched to the agent
    it describes (by its relative position) instead of to a fixed order: the slot distances must be
    the K smallest distances <= R, nondecreasing, each slot a different agent, its relative velocity
    that agent's.
    """
    s = env._state
    q, v, R, K = s.q, s.v, env.scenario.params.R, env.K
    goals = env.scenario.goal(s.t)
    counts = np.zeros(env.N, dtype=int)
    for i, agent in enumerate(env.possible_agents):
        got = env.layout.unflatten(obs[agent])
        np.testing.assert_allclose(got["goal"], goals[i] - q[i], rtol=1e-6, atol=1e-6, err_msg=agent)
        np.testing.assert_allclose(got["velocity"], v[i], rtol=1e-6, atol=1e-6, err_msg=agent)
        d = np.linalg.norm(q - q[i], axis=1)
        d[i] = np.inf
        in_range = np.sort(d[d <= R])
        counts[i] = len(in_range)
        filled = min(K, counts[i])
        mask = got["neighbors_mask"]
        np.testing.assert_array_equal(mask, np.r_[np.ones(filled), np.zeros(K - filled)], err_msg=agent)
        pos, vel = got["neighbors_pos"].astype(float), got["neighbors_vel"].astype(float)
        np.testing.assert_array_equal(pos[filled:], 0.0, err_msg=agent)
        np.testing.assert_array_equal(vel[filled:], 0.0, err_msg=agent)
        slot_d = np.linalg.norm(pos[:filled], axis=1)
        np.testing.assert_allclose(slot_d, in_range[:filled], rtol=1e-6, atol=1e-6, err_msg=agent)
        seen = set()
        for slot in range(filled):
            j = int(
                np.argmin(np.linalg.norm(q - q[i] - pos[slot], axis=1) + np.where(d == np.inf, np.inf, 0))
            )
            assert j not in seen, f"{agent}: agent {j} fills two slots"
            seen.add(j)
            np.testing.assert_allclose(pos[slot], q[j] - q[i], rtol=1e-6, atol=1e-6, err_msg=agent)
            np.testing.assert_allclose(vel[slot], v[j] - v[i], rtol=1e-6, atol=1e-6, err_msg=agent)
        if infos is not None:
            assert infos[agent]["neighbors_in_range"] == counts[i], agent
    return counts


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_layout_fields_tile_the_vector(preset):
    env = lagav_env.parallel_env(preset)
    obs, _ = env.reset(seed=0)
    n, K = env.n, env.K
    assert K == min(env.scenario.params.nbar_valid, env.N - 1)
    for agent in env.possible_agents:
        slices = env.observation_layout(agent)
        assert slices == env.observation_layout()
        assert set(FIELDS) <= set(slices)
        spans = sorted((s.start, s.stop) for s in slices.values())
        assert spans[0][0] == 0
        for (_, stop), (start, _) in itertools.pairwise(spans):
            assert stop == start, "fields must be contiguous and non-overlapping"
        size = env.observation_space(agent).shape[0]
        assert spans[-1][1] == size == obs[agent].shape[0] == env.layout.size
        sizes = {k: s.stop - s.start for k, s in slices.items()}
        assert sizes["goal"] == sizes["velocity"] == n
        assert sizes["neighbors_pos"] == sizes["neighbors_vel"] == K * n
        assert sizes["neighbors_mask"] == K
        # unflatten agrees with the slices
        parts = env.layout.unflatten(obs[agent])
        for key, s in slices.items():
            np.testing.assert_array_equal(parts[key].ravel(), obs[agent][s])
        assert parts["neighbors_pos"].shape == (K, n)


def test_hand_placed_neighbours(swarm):
    """Agent 0 at the origin; others at 1, 2.5, 3 (in that order of distance, listed shuffled),
    exactly R = 6 (in range: ``<= R``) and 7 m (out of range)."""
    q0 = [[0.0, 0.0], [0.0, 3.0], [-1.0, 0.0], [7.0, 0.0], [1.5, -2.0], [6.0, 0.0]]
    v0 = [[1.0, 0.0], [0.0, 2.0], [0.5, 0.5], [0.0, 0.0], [-1.0, 1.0], [0.0, -3.0]]
    goals = [[4.0, 4.0], [0.0, -20.0], [20.0, 0.0], [7.0, 10.0], [-5.0, 5.0], [6.0, 30.0]]
    env = lagav_env.parallel_env(swarm(q0, v0, goals))
    obs, _ = env.reset(seed=0)
    assert env.K == 5
    got = env.layout.unflatten(obs["agent_0"])
    np.testing.assert_array_equal(got["goal"], [4.0, 4.0])
    np.testing.assert_array_equal(got["velocity"], [1.0, 0.0])
    np.testing.assert_array_equal(got["neighbors_mask"], [1, 1, 1, 1, 0])
    np.testing.assert_array_equal(got["neighbors_pos"], [[-1, 0], [1.5, -2], [0, 3], [6, 0], [0, 0]])
    np.testing.assert_array_equal(got["neighbors_vel"], [[-0.5, 0.5], [-2, 1], [-1, 2], [-1, -3], [0, 0]])
    # the far agent sees only agent 5 (1 m) and agent 4 (sqrt(5.5^2 + 2^2) = 5.85 m)
    got = env.layout.unflatten(obs["agent_3"])
    np.testing.assert_array_equal(got["neighbors_mask"], [1, 1, 0, 0, 0])
    np.testing.assert_array_equal(got["neighbors_pos"][:2], [[-1, 0], [-5.5, -2]])
    assert_matches_reference(env, obs)
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["agent_0"]["neighbors_in_range"] == 4


def test_more_agents_in_range_than_slots_keeps_the_nearest(swarm):
    """R = 2.1, r = 2 in 2-D: nbar_valid = 6, so K = 6 with N = 9; crowd 8 agents around agent 0."""
    rng = np.random.default_rng(5)
    angles = rng.permutation(8) * 2 * np.pi / 8
    radii = np.linspace(0.3, 2.0, 8)
    q0 = np.vstack([[0.0, 0.0], np.c_[radii * np.cos(angles), radii * np.sin(angles)]])
    env = lagav_env.parallel_env(swarm(q0, R=2.1, r=2.0, h=2.0))
    assert env.K == 6 < env.N - 1
    obs, _ = env.reset(seed=0)
    counts = assert_matches_reference(env, obs)
    assert counts[0] == 8
    got = env.layout.unflatten(obs["agent_0"])
    np.testing.assert_array_equal(got["neighbors_mask"], np.ones(6))
    dist = np.linalg.norm(got["neighbors_pos"], axis=1)
    np.testing.assert_allclose(dist, radii[:6], rtol=1e-6)
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["agent_0"]["neighbors_in_range"] == 8


@pytest.mark.parametrize(
    ("preset", "kwargs"),
    [("random", {"N": 10}), ("sphere3d", {"N": 8}), ("circle", {"N": 8}), ("formation", {})],
)
def test_observations_match_the_state_while_agents_crowd(preset, kwargs):
    """Drive every agent toward the origin and check each observation against ``env._state``:
    positions and velocities relative to the observer, nearest first, mask iff distance <= R,
    and ``info["neighbors_in_range"]``."""
    env = lagav_env.parallel_env(preset, **kwargs)
    obs, _ = env.reset(seed=3)
    assert_matches_reference(env, obs)
    most = 0
    for _ in range(30):
        q = env._state.q
        toward = -0.3 * q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-9)
        actions = dict(zip(env.agents, toward.astype(np.float32), strict=True))
        obs, _, _, _, infos = env.step(actions)
        counts = assert_matches_reference(env, obs, infos)
        most = max(most, counts.max())
    assert most >= 2, "agents never crowded; the test does not test neighbours"
