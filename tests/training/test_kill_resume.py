"""``lagav train`` killed (SIGKILL, SIGINT) or cut short in a write, then resumed: the run that never stopped.

The run: ``configs/circle8_tank.toml`` shrunk to circle N = 2 (tank shield, both normalisations, the
linear learning rate, two copies, evaluation), 1,024 agent-steps in 8 rollouts, a checkpoint every
256 (2 rollouts). "The same" is bit for bit: policy and optimiser tensors, normalisation statistics,
``safety.csv`` and every counter of ``summary.json``.
"""

from __future__ import annotations

import json
import pickle
import shlex
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

import lagav_env.training
from lagav_env.training.config import apply_set, load
from lagav_env.training.train import main, train

ROLLOUT = 32 * 2 * 2  # ppo.n_steps x run.n_envs x agents
TOTAL = 8 * ROLLOUT
EVERY = 2 * ROLLOUT
SETS = (
    "env.overrides.N=2",
    "env.overrides.max_cycles=50",  # five episodes per copy: resets inside the run
    "ppo.n_steps=32",
    "run.n_envs=2",
    "ppo.batch_size=64",
    "ppo.n_epochs=2",
    "ppo.net_arch=[16]",
    f"run.total_timesteps={TOTAL}",
    f"run.checkpoint_every={EVERY}",
    f"run.eval_every={EVERY}",
    "run.eval_episodes=1",
    "run.progress_bar=false",
)
TIMING = ("env_steps_per_s", "collect_env_steps_per_s", "elapsed_s", "resumed_from")
LAGAV = str(Path(sys.executable).with_name("lagav"))


def config() -> dict:
    cfg = load(Path(lagav_env.training.__file__).parent / "configs" / "circle8_tank.toml")
    for assignment in SETS:
        cfg = apply_set(cfg, assignment)
    return cfg


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The run without a stop."""
    out = tmp_path_factory.mktemp("reference") / "run"
    train(config(), out, quiet=True)
    return out


def leaves(run: Path) -> dict[str, object]:
    """Every tensor and setting of the model's policy and optimiser, by path."""
    with zipfile.ZipFile(run / "model.zip") as archive:
        return {
            f"{part}/{key}": value
            for part in ("policy", "policy.optimizer")
            for key, value in _flat(torch.load(archive.open(f"{part}.pth"), weights_only=True))
        }


def _flat(tree, prefix=""):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _flat(value, f"{prefix}{key}.")
    elif isinstance(tree, list):
        for k, value in enumerate(tree):
            yield from _flat(value, f"{prefix}{k}.")
    else:
        yield prefix, tree


def statistics(run: Path) -> list[np.ndarray]:
    with (run / "vecnormalize.pkl").open("rb") as f:
        norm = pickle.load(f)
    return [norm.obs_rms.mean, norm.obs_rms.var, norm.ret_rms.mean, norm.ret_rms.var]


def assert_same_run(
    run: Path, reference: Path, resumed_from: int, total: int = TOTAL, episodes: int = 8
) -> None:
    ours, theirs = leaves(run), leaves(reference)
    assert ours.keys() == theirs.keys()
    assert sum(isinstance(v, torch.Tensor) for v in ours.values()) > 10
    same = {k: torch.equal(v, theirs[k]) if torch.is_tensor(v) else v == theirs[k] for k, v in ours.items()}
    assert [k for k, ok in same.items() if not ok] == []
    for a, b in zip(statistics(run), statistics(reference), strict=True):
        np.testing.assert_array_equal(a, b)
    assert (run / "safety.csv").read_text() == (reference / "safety.csv").read_text()
    summary, expected = (json.loads((r / "summary.json").read_text()) for r in (run, reference))
    assert summary["resumed_from"] == resumed_from
    assert {k: v for k, v in summary.items() if k not in TIMING} == {
        k: v for k, v in expected.items() if k not in TIMING
    }
    assert summary["timesteps"] == total and summary["episodes"] >= episodes
    assert list(run.rglob("*.tmp*")) == []


def latest(run: Path) -> tuple[Path, int]:
    """The checkpoint ``latest`` names, and its timestep."""
    name = (run / "checkpoints" / "latest").read_text()
    return run / "checkpoints" / name, int(name.removeprefix("step_"))


def start(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    """``lagav train`` on the configuration written to ``tmp_path``, waited for until its first checkpoint."""
    file = tmp_path / "tiny_tank.json"
    file.write_text(json.dumps(config()))
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [LAGAV, "train", str(file), "--out", str(run), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 300  # a guard against a hang, not a timing claim
    while not (run / "checkpoints" / "latest").exists():
        if proc.poll() is not None:
            pytest.fail(f"lagav train ended before its first checkpoint: {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("no checkpoint after 300 s")
        time.sleep(0.01)
    return proc, run


def test_sigkill_mid_run_then_resume_gives_the_uninterrupted_run(tmp_path, reference):
    proc, run = start(tmp_path)
    proc.kill()  # mid-rollout: the first checkpoint has just been written
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert not (run / "summary.json").exists()  # stopped before the end
    _, kept = latest(run)
    assert EVERY <= kept < TOTAL
    assert main(["--out", str(run), "--resume", "--quiet"]) == 0
    assert_same_run(run, reference, resumed_from=kept)


def test_ctrl_c_keeps_the_checkpoint_says_how_to_resume_and_resume_gives_the_same_run(tmp_path, reference):
    proc, run = start(tmp_path)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate()
    assert proc.returncode == 130
    folder, kept = latest(run)
    again = f"lagav train --out {shlex.quote(str(run))} --resume"
    assert f"interrupted; kept the checkpoint {folder} ({kept} timesteps); continue with: {again}" in err
    assert main(["--out", str(run), "--resume", "--quiet"]) == 0
    assert_same_run(run, reference, resumed_from=kept)


class Stop(BaseCallback):
    """Raises at the first step at or after ``at`` timesteps (inside a rollout)."""

    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt
        return True


def test_resume_ignores_what_a_kill_during_a_write_leaves(tmp_path, reference):
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(config(), run, callbacks=[Stop(at=EVERY + ROLLOUT // 2)], quiet=True)
    folder, kept = latest(run)
    assert kept == EVERY
    checkpoints = run / "checkpoints"
    half = (folder / "model.zip").read_bytes()[:1000]
    # killed while filling the next checkpoint's folder, while replacing the manifest, while
    # rewriting safety.csv, while writing the final model; and after renaming a (here broken)
    # folder into place but before the manifest named it
    partial = checkpoints / f".step_{2 * EVERY:012d}.tmp"
    partial.mkdir()
    (partial / "model.zip").write_bytes(half)
    (checkpoints / ".latest.4242.tmp").write_text("step_0000")
    (run / ".safety.4242.tmp.csv").write_text((run / "safety.csv").read_text()[:50])
    (run / ".model.4242.tmp.zip").write_bytes(half)
    stale = checkpoints / f"step_{2 * EVERY:012d}"
    stale.mkdir()
    (stale / "model.zip").write_bytes(half)

    assert main(["--out", str(run), "--resume", "--quiet"]) == 0
    assert_same_run(run, reference, resumed_from=EVERY)
    assert json.loads((stale / "state.json").read_text())["timesteps"] == 2 * EVERY  # rewritten whole


def test_the_pettingzoo_copies_resume_mid_episode_bit_for_bit(tmp_path):
    """With sensing faults the shield runs on PettingZoo env copies (ParallelVecEnv), not the batched
    core: they too, pickled mid-episode in the checkpoint, go on as if never stopped (4 rollouts, no
    evaluation: the short version)."""
    total = 2 * EVERY
    cfg = config()
    sets = ("env.shield_options.sensing={noise = 0.001}", "env.shield_options.robust=true")
    for assignment in (*sets, f"run.total_timesteps={total}", f"run.eval_every={2 * total}"):
        cfg = apply_set(cfg, assignment)
    reference = tmp_path / "reference"
    train(cfg, reference, quiet=True)
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(cfg, run, callbacks=[Stop(at=EVERY + ROLLOUT // 2)], quiet=True)
    assert latest(run)[1] == EVERY
    train(cfg, run, resume=True, quiet=True)
    assert_same_run(run, reference, resumed_from=EVERY, total=total, episodes=4)
