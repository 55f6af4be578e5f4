"""examples/supersuit_sb3.py: the way that works, and the two limitations of SuperSuit 3.11 with SB3 2.9.

The two limitation tests assert today's behaviour, so that they fail (and tell us to update the
example and the README) once SuperSuit or SB3 fixes it.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("supersuit", reason="SuperSuit is not installed (pip install -e '.[supersuit]')")

import torch
from example_loader import load_example
from stable_baselines3 import PPO

import lagav_env
from lagav_env.training.vec_env import ParallelVecEnv

example = load_example("supersuit_sb3")
ARGS = ["--iterations", "2", "--N", "4", "--n-steps", "16", "--shield", "tank"]


def test_ppo_trains_and_the_workaround_seeds_it():
    """Two runs with the same --seed end with the same weights, a third seed with others."""
    first, again, other = (example.main([*ARGS, "--seed", s]) for s in ("3", "3", "4"))
    weights = [m.policy.state_dict() for m in (first, again, other)]
    assert first.num_timesteps == 2 * 16 * 4
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert not all(torch.equal(weights[0][k], weights[2][k]) for k in weights[0])


def test_ppo_seed_argument_fails_on_concat_vec_env():
    """Limitation 1: PPO(seed=...) calls env.seed, which SuperSuit's ConcatVecEnv lacks."""
    venv = example.make_vec_env(4)
    with pytest.raises(AttributeError, match="seed"):
        PPO("MlpPolicy", venv, n_steps=16, seed=0)
    venv.close()


def test_time_limit_is_reported_as_termination():
    """Limitation 2: at max_cycles SuperSuit says done without TimeLimit.truncated, so SB3 does not
    bootstrap there; the project's own adapter marks the same step as truncated."""
    steps, zeros = 3, np.zeros((4, 2), dtype=np.float32)

    def last_step(venv):
        venv.reset()
        for _ in range(steps):
            _, _, dones, infos = venv.step(zeros)
        venv.close()
        return dones, infos

    dones, infos = last_step(example.make_vec_env(4, max_cycles=steps))
    assert dones.all()
    assert all("terminal_observation" in info for info in infos)
    assert not any(info.get("TimeLimit.truncated", False) for info in infos)
    own = ParallelVecEnv([lambda: lagav_env.parallel_env("circle", N=4, max_cycles=steps)])
    dones, infos = last_step(own)
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)


def test_bad_shield_is_rejected():
    with pytest.raises(ValueError, match="shield must be one of"):
        example.make_vec_env(4, "bogus")
