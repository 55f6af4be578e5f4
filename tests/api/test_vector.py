"""The Gymnasium VectorEnv of the centralized view: swarm b is CentralizedEnv reset with seed + b."""

from __future__ import annotations

import numpy as np
import pytest

from lagav_env.vector import CentralizedVectorEnv
from lagav_env.wrappers import CentralizedEnv


def test_each_swarm_is_the_centralized_env_of_its_seed_through_autoreset():
    options = {"N": 3, "max_cycles": 4}
    B, seed = 2, 7
    venv = CentralizedVectorEnv("circle", num_envs=B, **options)
    envs = [CentralizedEnv("circle", **options) for _ in range(B)]
    obs, infos = venv.reset(seed=seed)
    for b, env in enumerate(envs):
        env_obs, env_info = env.reset(seed=seed + b)
        np.testing.assert_array_equal(obs[b], env_obs)
        assert infos["cost"][b] == env_info["cost"]
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(9):
        actions = rng.uniform(-1, 1, venv.action_space.shape)
        obs, rewards, terms, truncs, infos = venv.step(actions)
        for b, env in enumerate(envs):
            env_obs, env_reward, env_term, env_trunc, env_info = env.step(actions[b])
            assert rewards[b] == pytest.approx(env_reward, rel=1e-12, abs=1e-12)
            assert (terms[b], truncs[b]) == (env_term, env_trunc)
            assert infos["cost"][b] == env_info["cost"]
            for key, value in env_info["agents"]["agent_1"].items():
                assert infos["agents"][key][b, 1] == value
            if env_term or env_trunc:
                ends += 1
                assert infos["_final_obs"][b]
                np.testing.assert_array_equal(infos["final_obs"][b], env_obs)
                env_obs, _ = env.reset()
            else:
                assert infos["final_obs"][b] is None
            np.testing.assert_array_equal(obs[b], env_obs)
    assert ends == 4
    assert venv.observation_space.contains(obs)


def test_wrong_action_shape_is_refused():
    venv = CentralizedVectorEnv("circle", num_envs=2, N=3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 6\)"):
        venv.step(np.zeros((2, 3, 2)))


def test_make_vec_builds_it_and_sync_mode_keeps_the_shields():
    import gymnasium

    import lagav_env

    venv = gymnasium.make_vec(lagav_env.env_id("circle"), num_envs=3, N=4)
    assert isinstance(venv, CentralizedVectorEnv) and venv.observation_space.shape[0] == 3
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gymnasium.make_vec(lagav_env.env_id("circle"), num_envs=2, shield="tank")
    sync = gymnasium.make_vec(
        lagav_env.env_id("circle"), num_envs=2, vectorization_mode="sync", shield="tank"
    )
    obs, _ = sync.reset(seed=0)
    assert obs.shape[0] == 2
