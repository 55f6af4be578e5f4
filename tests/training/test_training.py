"""Training shell: train, save, load, resume, validate, reproduce, on tiny runs (circle N = 3)."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

import lagav_env
from lagav_env.cli import main as lagav_main
from lagav_env.training import load_policy
from lagav_env.training.config import ConfigError, apply_set, resolve
from lagav_env.training.train import main, train
from lagav_env.training.vec_env import ParallelVecEnv

N = 3
N_STEPS = 32
ROLLOUT = N_STEPS * N  # agent-steps of one rollout (one copy)


def tiny(rollouts: int = 10, **run) -> dict:
    """A configuration that trains in about a second: circle N = 3, short episodes, a small net."""
    return {
        "env": {"scenario": "circle", "overrides": {"N": N, "max_cycles": 40}},
        "ppo": {"n_steps": N_STEPS, "batch_size": 48, "n_epochs": 2, "net_arch": [16]},
        "run": {"total_timesteps": rollouts * ROLLOUT, "progress_bar": False, **run},
    }


def parameters(model_zip: Path) -> dict[str, torch.Tensor]:
    with zipfile.ZipFile(model_zip) as archive, archive.open("policy.pth") as f:
        return torch.load(f, weights_only=True)


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "safety.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    train(tiny(rollouts=30, eval_every=10 * ROLLOUT), out, quiet=True)
    return out


def test_train_save_load_and_run_an_episode(trained):
    summary = json.loads((trained / "summary.json").read_text())
    assert summary["timesteps"] == 30 * ROLLOUT
    assert summary["agent_steps"] == 30 * ROLLOUT and summary["env_steps"] == 30 * N_STEPS
    assert summary["env_steps_per_s"] > 0
    assert summary["episodes"] >= 20  # 960 swarm steps of 40-step episodes, minus the last one
    assert 0 <= summary["collision_episodes"] <= summary["episodes"]
    assert [int(r["timesteps"]) for r in rows(trained)] == [ROLLOUT * (k + 1) for k in range(30)]
    assert json.loads((trained / "config.json").read_text()) == resolve(
        tiny(rollouts=30, eval_every=10 * ROLLOUT)
    )

    env = lagav_env.parallel_env("circle", N=N, max_cycles=40)
    policy = load_policy(trained, env)
    obs, _ = env.reset(seed=3)
    first = policy(obs)
    assert set(first) == set(env.agents)
    assert all(a.shape == (2,) and np.all(np.abs(a) <= 1) for a in first.values())
    assert all(np.array_equal(first[a], policy(obs)[a]) for a in first)  # deterministic by default
    steps = 0
    while env.agents:
        obs, *_ = env.step(policy(obs))
        steps += 1
    assert steps == 40


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        (
            lambda: lagav_env.parallel_env("circle", N=4),
            ["neighbors_pos(2x2)", "neighbors_pos(3x2)", "layout"],
        ),
        (
            lambda: lagav_env.shield(lagav_env.parallel_env("circle", N=N), "tank"),
            ["shield none", "shield tank", "obs size 14", "obs size 15"],
        ),
        (lambda: lagav_env.parallel_env("circle", N=N, action_mode="newton"), ["action bounds", "agent_0"]),
    ],
    ids=["other-K", "shielded", "newton-actions"],
)
def test_load_policy_refuses_another_layout(trained, env, expected):
    with pytest.raises(ValueError, match="model trained on layout") as err:
        load_policy(trained / "model.zip", env())
    for text in expected:
        assert text in str(err.value)


class Interrupt(BaseCallback):
    """Stands in for a crash: raises at the first rollout that starts at or after ``at`` timesteps."""

    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt

    def _on_step(self) -> bool:
        return True


def test_resume_reaches_the_total_from_the_last_checkpoint(tmp_path):
    out = tmp_path / "run"
    config = tiny(rollouts=10, checkpoint_every=2 * ROLLOUT)
    with pytest.raises(KeyboardInterrupt):
        train(config, out, callbacks=[Interrupt(at=5 * ROLLOUT)], quiet=True)
    assert (out / "checkpoints" / "latest").read_text() == f"step_{4 * ROLLOUT:012d}"
    assert not (out / "model.zip").exists()
    with pytest.raises(ConfigError, match="already holds a run"):
        train(config, out, quiet=True)
    changed = apply_set(json.loads((out / "config.json").read_text()), "ppo.gamma=0.9")
    with pytest.raises(ConfigError, match=r"ppo\.gamma"):
        train(changed, out, resume=True, quiet=True)

    assert main(["--out", str(out), "--resume", "--quiet"]) == 0  # the saved config.json
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_from"] == 4 * ROLLOUT
    assert summary["timesteps"] == 10 * ROLLOUT
    # the counters went on from the checkpoint's: nothing counted twice, nothing lost since it
    assert summary["env_steps"] == 10 * N_STEPS
    assert [int(r["timesteps"]) for r in rows(out)] == [ROLLOUT * (k + 1) for k in range(10)]
    assert (
        json.loads((out / "checkpoints" / f"step_{10 * ROLLOUT:012d}" / "state.json").read_text())[
            "timesteps"
        ]
        == 10 * ROLLOUT
    )


def test_same_seed_same_parameters(tmp_path):
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        train(tiny(rollouts=6, seed=seed), tmp_path / name, quiet=True)
    a, b, c = (parameters(tmp_path / name / "model.zip") for name in "abc")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


@pytest.mark.parametrize(
    ("change", "names"),
    [
        ({"optim": {}}, ["unknown section 'optim'", "env, ppo, run"]),
        ({"ppo": {"learnin_rate": 1e-3}}, ["'ppo.learnin_rate'", "'learning_rate'?", "batch_size"]),
        ({"ppo": {"learning_rate": -1e-4}}, ["ppo.learning_rate", "(0, 1]"]),
        ({"ppo": {"gamma": 1.5}}, ["ppo.gamma", "(0, 1]"]),
        ({"ppo": {"n_steps": 0}}, ["ppo.n_steps", "integer >= 1"]),
        ({"ppo": {"net_arch": "big"}}, ["ppo.net_arch", "layer widths"]),
        ({"run": {"seed": True}}, ["run.seed", "integer"]),
        ({"env": {"shield": "wall"}}, ["env.shield", "'tank'"]),
    ],
)
def test_config_errors_name_the_key(change, names):
    config = tiny()
    for section, keys in change.items():
        config[section] = {**config.get(section, {}), **keys}
    with pytest.raises(ConfigError) as err:
        resolve(config)
    for text in names:
        assert text in str(err.value)


@pytest.mark.parametrize(
    ("assignment", "names"),
    [
        ("ppo.learning_rate=1e-4", None),
        ("env.overrides.mu=50", None),
        ("ppo.learning_rate=0", ["ppo.learning_rate", "(0, 1]"]),
        ("ppo.gama=0.9", ["'ppo.gama'", "did you mean 'gamma'"]),
        ("env.overrides=3", ["env.overrides.KEY=value"]),
        ("run.total_timesteps", ["section.key=value"]),
    ],
)
def test_set_is_validated_like_the_file(assignment, names):
    if names is None:
        resolve(apply_set(tiny(), assignment))
        return
    with pytest.raises(ConfigError) as err:
        resolve(apply_set(tiny(), assignment))
    for text in names:
        assert text in str(err.value)


@pytest.mark.parametrize(
    ("assignment", "names"),
    [
        ("ppo.batch_size=50", ["ppo.batch_size", "96 samples", "48"]),
        ("run.total_timesteps=1000", ["run.total_timesteps", "960, 1056"]),
        ("env.overrides.speed=3", ["env.overrides", "'speed'"]),
        ("env.shield_options.tank_size=-1", ["env.shield_options"]),
    ],
)
def test_errors_that_need_the_env_name_the_key(tmp_path, assignment, names):
    config = apply_set(tiny(), assignment)
    if "shield_options" in assignment:
        config = apply_set(config, "env.shield=tank")
    with pytest.raises(ConfigError) as err:
        train(config, tmp_path / "run", quiet=True)
    for text in names:
        assert text in str(err.value)
    assert not (tmp_path / "run").exists()


def test_cli_reports_config_errors(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text('[ppo]\ngamma = 2.0\n[env]\nscenario = "circle"\n')
    assert main([str(config), "--out", str(tmp_path / "run")]) == 2
    assert "ppo.gamma" in capsys.readouterr().err
    # the same through the lagav command, which hands everything after "train" to this parser
    assert lagav_main(["train", str(config), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "lagav train: error" in err and "ppo.gamma" in err


def test_shielded_and_centralized_runs_load(tmp_path):
    shielded = apply_set(tiny(rollouts=2), "env.shield=tank")
    train(shielded, tmp_path / "tank", quiet=True)
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=N, max_cycles=40), "tank")
    obs, _ = env.reset(seed=0)
    env.step(load_policy(tmp_path / "tank", env)(obs))

    central = apply_set(apply_set(tiny(rollouts=2), "env.view=centralized"), "ppo.batch_size=16")
    central["run"]["total_timesteps"] = 2 * N_STEPS  # one slot per copy under the centralized view
    train(central, tmp_path / "central", quiet=True)
    env = lagav_env.parallel_env("circle", N=N, max_cycles=40)
    obs, _ = env.reset(seed=0)
    actions = load_policy(tmp_path / "central", env)(obs)
    assert set(actions) == set(env.agents) and all(a.shape == (2,) for a in actions.values())
    with pytest.raises(ValueError, match="centralized"):
        load_policy(tmp_path / "central", lagav_env.parallel_env("circle", N=N + 1))


def test_adapter_seeds_and_marks_truncation():
    def make():
        return lagav_env.parallel_env("random", N=N, max_cycles=3)

    first, second = ParallelVecEnv([make] * 2), ParallelVecEnv([make] * 2)
    for venv in (first, second):
        venv.seed(7)
    obs = first.reset()
    assert obs.shape == (2 * N, 14)
    np.testing.assert_array_equal(obs, second.reset())
    assert not np.array_equal(obs[:N], obs[N:])  # the copies draw different scenarios
    for _ in range(3):
        _, _, dones, infos = first.step(np.zeros((2 * N, 2), np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] and info["terminal_observation"].shape == (14,) for info in infos)


def test_video_of_a_trained_policy(trained, tmp_path):
    pytest.importorskip("imageio")
    from lagav_env.training.video import main as video

    assert video([str(trained), "--out", str(tmp_path / "x.gif"), "--steps", "6", "--every", "3"]) == 0
    assert (tmp_path / "x.gif").stat().st_size > 0
