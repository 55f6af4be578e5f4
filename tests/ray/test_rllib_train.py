"""RLlib backend: two PPO iterations with one shared policy on circle N = 8, in the driver and on two
Ray env runners, plain and tank-shielded; the checkpointed policy acts; bad input exits 2 before any work."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import ray
import torch
from ray.rllib.core.rl_module.rl_module import RLModule

import lagav_env
from lagav_env.training import rllib_train

N, MAX_CYCLES, BATCH = 8, 25, 100
TINY = [
    *("--scenario", "circle", "-N", str(N), "--set", f"max_cycles={MAX_CYCLES}", "--iterations", "2"),
    *("--train-batch", str(BATCH), "--minibatch", str(BATCH), "--epochs", "1", "--hidden", "16"),
]


@pytest.fixture(scope="module")
def local_ray():
    """One local cluster for the module: the driver and two runners (logical CPUs)."""
    ray.init(address="local", num_cpus=3, include_dashboard=False)  # not another user's cluster
    yield
    ray.shutdown()


@pytest.mark.parametrize("runners", [0, 2])
@pytest.mark.parametrize("shield", ["none", "tank"])
def test_two_iterations_shared_policy(local_ray, tmp_path, capsys, shield, runners):
    argv = [*TINY, "--shield", shield, "--env-runners", str(runners), "--out", str(tmp_path)]
    assert rllib_train.main(argv) == 0
    assert capsys.readouterr().out.count("env-steps/s") == 2 + 1  # two iterations, the closing line
    summary = json.loads((tmp_path / rllib_train.SUMMARY_FILE).read_text())
    rows = summary["iterations"]
    assert [r["iteration"] for r in rows] == [1, 2]
    for r in rows:
        assert r["env_steps"] >= BATCH
        assert r["agent_steps"] == N * r["env_steps"]  # every agent acts at every step, one policy
        assert r["episode_len_mean"] == MAX_CYCLES  # random forces take nobody home in 2.5 s
        assert np.isfinite(r["episode_return_mean"]) and r["env_steps_per_s"] > 0
        if shield == "tank":
            assert r["collision_agent_steps"] == 0  # the shield's guarantee, under an untrained policy
    assert summary["arguments"]["env"] == {
        "scenario": "circle", "overrides": {"max_cycles": MAX_CYCLES, "N": N}, "shield": shield,
    }  # fmt: skip
    _check_policy(tmp_path / rllib_train.CHECKPOINT_DIR, shield)


def _check_policy(checkpoint, shield):
    """The checkpoint's shared module maps a batch of the env's observations to Gaussian parameters."""
    module_dir = checkpoint / "learner_group" / "learner" / "rl_module" / rllib_train.MODULE_ID
    module = RLModule.from_checkpoint(module_dir)
    env = lagav_env.parallel_env("circle", N=N)
    env = env if shield == "none" else lagav_env.shield(env, shield)
    obs, _ = env.reset(seed=0)
    batch = torch.as_tensor(np.stack([obs[a] for a in env.agents]))
    out = module.forward_inference({"obs": batch})["action_dist_inputs"]
    assert out.shape == (N, 2 * 2)  # mean and log std of the 2-D force
    assert torch.isfinite(out).all()


def test_bad_override_exits_2_before_ray(tmp_path, capsys):
    out = tmp_path / "run"
    assert rllib_train.main([*TINY, "--set", "r=10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lagav train-rllib: error:") and "avoidance radius r = 10.0" in err
    assert not out.exists()  # found before the out folder and Ray


def test_minibatch_larger_than_batch_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        rllib_train.main([*TINY, "--minibatch", str(BATCH + 1)])
    assert exit_info.value.code == 2
    assert "--minibatch 101 must be at most --train-batch 100" in capsys.readouterr().err
