"""examples/rllib_ppo.py, the recipe the README points RLlib users to, runs: one tiny PPO iteration
on its own local Ray, a saved shared module, and one shielded episode with it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib")

EXAMPLE = Path(__file__).parents[2] / "examples" / "rllib_ppo.py"


def test_the_rllib_recipe_trains_saves_and_drives_a_shielded_episode(tmp_path, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    spec = importlib.util.spec_from_file_location("rllib_ppo", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    result = example.main(
        ["--iterations", "1", "--batch", "100", "--max-cycles", "25", "--out", str(tmp_path)]
    )
    assert (result["checkpoint"] / "learner_group" / "learner" / "rl_module" / "shared").is_dir()
    assert result["collision_agent_steps"] == 0  # the tank shield, whatever the barely trained policy does
    assert 0 <= result["arrived"] <= 8
