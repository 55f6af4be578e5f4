"""examples/torchrl_ippo.py: TorchRL's PettingZooWrapper carries every info at every step; IPPO runs."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("torchrl", reason="TorchRL is not installed (pip install -e '.[torchrl]')")

import torch
from example_loader import ENV_INFO, MODE_INFO, load_example

import lagav_env

example = load_example("torchrl_ippo")
N, STEPS = 8, 50


@pytest.mark.parametrize("shield", example.SHIELDS)
def test_rollout_has_every_info_at_every_step(shield):
    """A 50-step random rollout: at reset (root) and after every step ("next"), each info key of
    every agent is in the TensorDict (as float32, bools 0/1 and counts integral); cost is a count
    >= 0, min_distance finite > 0; under a certified shield no pair comes within r."""
    torch.manual_seed(0)  # the rollout's random actions come from torch's generator
    rollout = example.make_env(N, shield, seed=0).rollout(STEPS)
    assert rollout.batch_size == (STEPS,)
    expected = {**ENV_INFO, **MODE_INFO[shield]}
    for where in ((), ("next",)):
        info = rollout[(*where, example.GROUP, "info")]
        assert set(info.keys()) == set(expected)
        for key, kind in expected.items():
            value = info[key]
            assert value.shape == (STEPS, N), key
            # TorchRL 0.15 builds each info spec without a dtype: every value arrives as float32
            assert value.dtype == torch.float32, key
            if kind is bool:
                assert ((value == 0) | (value == 1)).all(), key
            elif kind is int:
                assert (value == value.round()).all(), key
        cost, distance = info["cost"], info["min_distance"]
        assert (cost >= 0).all()
        assert torch.isfinite(distance).all() and (distance > 0).all()
        if shield in ("setpoint", "tank"):
            assert (cost == 0).all() and (distance > 2.0).all()  # r = 2 m
    if shield == "none":  # the certified shields' zero can fail: full random forces alone collide
        assert rollout["next", example.GROUP, "info", "cost"].sum() > 0
    reset_info = lagav_env.parallel_env("circle", N=N).reset(seed=0)[1]
    first = rollout[example.GROUP, "info"][0]
    assert (first["cost"] == 0).all()
    assert first["min_distance"].flatten().tolist() == pytest.approx(
        [reset_info[f"agent_{i}"]["min_distance"] for i in range(N)]
    )


def test_ippo_runs_and_reports():
    history = example.main(["--iterations", "2", "--N", "4", "--frames", "64", "--minibatch", "32",
                            "--epochs", "2", "--shield", "tank"])  # fmt: skip
    assert len(history) == 2
    for stats in history:
        assert all(math.isfinite(v) for v in stats.values())
        assert stats["cost"] == 0 and stats["min_distance"] > 2.0


def test_bad_shield_is_rejected():
    with pytest.raises(ValueError, match="shield must be one of"):
        example.make_env(N, "bogus")
