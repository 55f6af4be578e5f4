"""Seeded determinism over whole episodes (PettingZoo's own parallel seed test checks one step)."""

from __future__ import annotations

import numpy as np
import pytest

import lagav_env
from lagav_env.scenarios import PRESETS

STEPS = 200


def rollout(env, seed: int, steps: int = STEPS, action_seed: int | None = None):
    """Reset with ``seed`` and step under actions from ``default_rng(action_seed or seed)``."""
    rng = np.random.default_rng(seed if action_seed is None else action_seed)
    obs, infos = env.reset(seed=seed)
    record = [(obs, infos)]
    for _ in range(steps):
        if not env.agents:
            break
        # some actions beyond the unit ball, so that saturation is exercised too
        actions = {a: rng.uniform(-1.3, 1.3, env.n).astype(np.float32) for a in env.agents}
        record.append(env.step(actions))
    return record


def assert_same(first, second):
    assert len(first) == len(second)
    for t, (a, b) in enumerate(zip(first, second, strict=True)):
        assert len(a) == len(b)
        obs_a, obs_b = a[0], b[0]
        assert obs_a.keys() == obs_b.keys(), t
        for agent in obs_a:
            np.testing.assert_array_equal(obs_a[agent], obs_b[agent], err_msg=f"step {t}, {agent}")
        for part_a, part_b in zip(a[1:], b[1:], strict=True):  # rewards, terms, truncs, infos
            assert part_a == part_b, f"step {t}"


CASES = [(name, {}) for name in sorted(PRESETS)] + [
    ("circle", {"obs_noise": 0.05, "obs_dropout": 0.2}),
    ("random", {"obs_noise": 0.1, "obs_dropout": 0.3, "N": 8}),
    ("formation", {"obs_noise": 0.1}),
]


@pytest.mark.parametrize(("preset", "kwargs"), CASES, ids=[f"{p}-{sorted(k)}" for p, k in CASES])
def test_same_seed_same_episode(preset, kwargs):
    env_a = lagav_env.parallel_env(preset, **kwargs)
    env_b = lagav_env.parallel_env(preset, **kwargs)
    first = rollout(env_a, seed=123)
    assert len(first) == STEPS + 1
    assert_same(first, rollout(env_b, seed=123))


@pytest.mark.parametrize(("preset", "kwargs"), CASES, ids=[f"{p}-{sorted(k)}" for p, k in CASES])
def test_reset_with_the_same_seed_replays_the_episode(preset, kwargs):
    env = lagav_env.parallel_env(preset, **kwargs)
    first = rollout(env, seed=7, steps=100)
    rollout(env, seed=99, steps=30)  # something else in between
    assert_same(first, rollout(env, seed=7, steps=100))


@pytest.mark.parametrize("preset", ["random", "formation"])
def test_different_seeds_give_different_starts_for_random_presets(preset):
    env = lagav_env.parallel_env(preset)
    obs_0, _ = env.reset(seed=0)
    q_0 = env._state.q.copy()
    obs_1, _ = env.reset(seed=1)
    assert not np.array_equal(q_0, env._state.q)
    assert any(not np.array_equal(obs_0[a], obs_1[a]) for a in env.agents)


def _drive_to_centre(env, seed: int, steps: int):
    """Push every agent toward the origin at a quarter of its force limit (the same actions whatever
    the seed, and too few steps for a ring agent to reach its antipodal goal); yield observations."""
    obs, _ = env.reset(seed=seed)
    yield obs, None
    for _ in range(steps):
        q = env._state.q
        toward = -0.25 * q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-9)
        actions = dict(zip(env.agents, toward.astype(np.float32), strict=True))
        obs, _, _, _, infos = env.step(actions)
        yield obs, infos


def test_obs_noise_makes_seeds_differ_on_a_deterministic_preset():
    """circle ignores the seed; with obs_noise > 0 the sensed neighbours differ between seeds, and
    only in the filled neighbour slots (goal and velocity are exact)."""
    runs = {}
    for noise in (0.0, 0.1):
        for seed in (0, 1):
            env = lagav_env.parallel_env("circle", N=6, mu=20.0, obs_noise=noise)
            runs[noise, seed] = (env, list(_drive_to_centre(env, seed, 25)))
    env = runs[0.1, 0][0]
    sl = env.observation_layout()
    # without noise the seed does not matter at all
    for (o0, _), (o1, _) in zip(runs[0.0, 0][1], runs[0.0, 1][1], strict=True):
        for a in o0:
            np.testing.assert_array_equal(o0[a], o1[a])
    crowded = 0
    for (o0, i0), (o1, _) in zip(runs[0.1, 0][1], runs[0.1, 1][1], strict=True):
        for a in o0:
            for key in ("goal", "velocity", "neighbors_mask"):
                np.testing.assert_array_equal(o0[a][sl[key]], o1[a][sl[key]])
            if i0 is not None and i0[a]["neighbors_in_range"] > 0:
                crowded += 1
                assert not np.array_equal(o0[a][sl["neighbors_pos"]], o1[a][sl["neighbors_pos"]])
                assert not np.array_equal(o0[a][sl["neighbors_vel"]], o1[a][sl["neighbors_vel"]])
            else:
                np.testing.assert_array_equal(o0[a], o1[a])
    assert crowded > 0, "the agents never came within R of each other; the test drove them wrong"


def test_obs_dropout_is_seeded():
    def masks(seed):
        env = lagav_env.parallel_env("circle", N=6, mu=20.0, obs_dropout=0.5)
        sl = env.observation_layout()
        return np.array([[o[a][sl["neighbors_mask"]] for a in o] for o, _ in _drive_to_centre(env, seed, 25)])

    m0, m1 = masks(0), masks(1)
    np.testing.assert_array_equal(m0, masks(0))
    assert not np.array_equal(m0, m1)
    assert set(np.unique(m0)) <= {0.0, 1.0}
