"""The SB3 VecEnv over the batched core gives the slots of the one over PettingZoo env copies."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

import lagav_env
from lagav_env.batch import SwarmBatch
from lagav_env.training.vec_env import BatchVecEnv, ParallelVecEnv


@pytest.mark.parametrize(
    "shield",
    [{}, {"shield": "tank", "mu": 500.0, "kappa": 2.0, "mass": 1.0}, {"shield": "setpoint"}],
    ids=["none", "tank", "setpoint"],
)
def test_batch_slots_equal_the_copies_slots_through_episode_ends(shield):
    options = {"N": 4, "max_cycles": 5, **shield}
    batch = BatchVecEnv(SwarmBatch("circle", num_envs=2, **options))
    copies = ParallelVecEnv([lambda: lagav_env.parallel_env("circle", **options)] * 2)
    batch.seed(3)
    copies.seed(3)
    np.testing.assert_array_equal(batch.reset(), copies.reset())
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(12):
        actions = rng.uniform(-1, 1, (8, 2))
        obs, rewards, dones, infos = batch.step(actions)
        want_obs, want_rewards, want_dones, want_infos = copies.step(actions)
        np.testing.assert_array_equal(obs, want_obs)
        np.testing.assert_array_equal(rewards, want_rewards)
        np.testing.assert_array_equal(dones, want_dones)
        for info, want in zip(infos, want_infos, strict=True):
            assert set(info) == set(want)
            for key in info:
                np.testing.assert_array_equal(info[key], want[key])
        ends += int(dones.sum())
    assert ends == 16  # both swarms truncated twice, every slot reporting it


def test_ppo_trains_on_it_reproducibly():
    def run():
        venv = VecMonitor(BatchVecEnv(SwarmBatch("circle", num_envs=2, N=3, max_cycles=8)))
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=48, n_epochs=1, seed=0, device="cpu")
        model.learn(96)
        return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])

    np.testing.assert_array_equal(run(), run())


def test_one_action_space_is_needed():
    core = SwarmBatch("circle", num_envs=1, N=2, action_mode="newton", mu=[10.0, 20.0])
    with pytest.raises(ValueError, match="one action space"):
        BatchVecEnv(core)
