"""``lagav train CONFIG [--set section.key=value ...] [--out DIR] [--resume]``: PPO on the swarm.

One network acts for every agent (parameter sharing): each agent of each of ``run.n_envs`` copies
of the (possibly shielded) environment is one slot of an SB3 VecEnv. The adapter is our own
(:mod:`lagav_env.training.vec_env`): SuperSuit's SB3 stack cannot be seeded with these versions and drops
the truncation signal, as that module explains. ``env.view = "centralized"`` trains the Gymnasium
view ``lagav/<Name>-v0`` (joint observation and action) with plain SB3 instead. Timesteps count
SB3 samples: agent-steps under the parallel view, swarm steps under the centralized one. The
configuration is described in :mod:`lagav_env.training.config`; ``configs/`` has examples.

The out folder (default ``runs/<config name>``):

==================================== ==========================================================
``config.json``                      the resolved configuration (every key); running it as
                                     CONFIG repeats the run
``model.zip``, ``vecnormalize.pkl``  the final model, carrying its policy spec (layout, shield,
                                     spaces, configuration), and its normalisation statistics;
                                     :func:`lagav_env.training.load_policy` reads them
``checkpoints/step_<t>/``            the same files plus ``state.json`` (counters) and
                                     ``resume.pkl`` (the environments mid-episode, the random
                                     generators) every ``run.checkpoint_every`` timesteps and at
                                     the end; ``checkpoints/latest`` names the last complete one
``safety.csv``, ``summary.json``     collisions (agent-steps with ``info["cost"] > 0``),
                                     episodes with a collision, successes; per rollout, and the
                                     run's totals with its throughput
``tb/``                              TensorBoard: PPO's ``train/*``, ``rollout/*``; ``safety/*``,
                                     ``shield/*``, ``time/env_steps_per_s``, ``eval/*``
==================================== ==========================================================

``--resume`` continues the run in ``--out`` from its last checkpoint to ``run.total_timesteps``
(which alone may be raised; every other key must match the saved configuration). A checkpoint is
taken between two rollouts and holds all the run's state there: the model with its optimiser, the
normalisation statistics with reward normalisation's running returns, the environments with the
episodes in progress, the random generators of torch, NumPy and Python, and the counters. A run
killed at any moment and resumed thus ends with the parameters, ``safety.csv`` and counters of
the run that was never stopped; only the work since the checkpoint is done twice. Every file is
written whole or not at all (see :mod:`lagav_env.training.callbacks`); TensorBoard's event files
are the exception, appended to as they go (a torn last record is skipped by TensorBoard's reader,
and the steps replayed after a resume appear twice). Same configuration and seed give the same
parameters on the same machine (torch uses ``run.torch_threads`` threads; 1 is the fastest for
these small nets).
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import random
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from lagav_env._atomic import atomic_write, atomic_write_text
from lagav_env._cli_checks import Interrupted, Parser, out_folder, plain, run

from .callbacks import (
    STATE_FILE,
    CheckpointCallback,
    EvalCallback,
    ProgressBarCallback,
    SafetyCallback,
    SafetyCounts,
    ThroughputCallback,
    latest_checkpoint,
    remove_partial,
    save_checkpoint,
)
from .config import RESUMABLE, ConfigError, apply_set, check_rollout, differences, load, resolve
from .envs import describe, described_env, make_parallel_env, make_vec_env, slots_per_env
from .policy import MODEL_FILE, NORMALIZER_FILE, TrainedPolicy

CONFIG_FILE = "config.json"
SUMMARY_FILE = "summary.json"
RESUME_FILE = "resume.pkl"
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


def ppo_kwargs(ppo: Mapping[str, Any]) -> dict[str, Any]:
    """SB3 ``PPO(...)`` keyword arguments from the resolved ``[ppo]`` section."""
    lr = ppo["learning_rate"]
    direct = ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "clip_range_vf")
    return {
        **{key: ppo[key] for key in direct},
        **{key: ppo[key] for key in ("normalize_advantage", "ent_coef", "vf_coef", "max_grad_norm")},
        "target_kl": ppo["target_kl"],
        "learning_rate": lr if ppo["lr_schedule"] == "constant" else LinearSchedule(lr, 0.0, 1.0),
        "policy_kwargs": {
            "net_arch": ppo["net_arch"],
            "activation_fn": ACTIVATIONS[ppo["activation"]],
            "log_std_init": ppo["log_std_init"],
            "ortho_init": ppo["ortho_init"],
        },
    }


def new_model(venv: VecEnv, cfg: Mapping[str, Any]) -> PPO:
    """A new PPO model of the resolved config ``cfg`` on ``venv``, wrapped in ``VecNormalize`` first
    when ``[run]`` normalises observations or rewards."""
    run = cfg["run"]
    if run["normalize_obs"] or run["normalize_reward"]:
        venv = VecNormalize(
            venv,
            norm_obs=run["normalize_obs"],
            norm_reward=run["normalize_reward"],
            gamma=cfg["ppo"]["gamma"],
        )
    return PPO("MlpPolicy", venv, seed=run["seed"], device="cpu", **ppo_kwargs(cfg["ppo"]))


def _check_out(out: Path, cfg: dict, resume: bool) -> Path | None:
    """The checkpoint to resume from (None: start afresh); refuses to mix two runs in one folder."""
    saved = out / CONFIG_FILE
    if not resume:
        if saved.exists():
            raise ConfigError(
                f"{out} already holds a run; pass --resume to continue it, or choose another --out"
            )
        return None
    if not saved.exists():
        raise ConfigError(f"--resume: {out} holds no run ({CONFIG_FILE} is missing)")
    previous = resolve(load(saved))
    changed = [key for key in differences(previous, cfg) if key not in RESUMABLE]
    if changed:
        raise ConfigError(
            f"--resume: the configuration differs from the run in {out} in {', '.join(changed)}; "
            f"only {', '.join(sorted(RESUMABLE))} may change"
        )
    return latest_checkpoint(out)


def _resume_state(base: VecEnv, monitor: VecMonitor, normalizer: VecNormalize | None) -> dict[str, Any]:
    """What a checkpoint needs besides the model and the statistics to go on exactly: the environments
    (the base VecEnv, episodes in progress), the monitor's episode counters, reward normalisation's
    running returns (``VecNormalize`` does not pickle them) and the global random generators."""
    return {
        "venv": base,
        "monitor": (monitor.episode_returns, monitor.episode_lengths, monitor.episode_count),
        "returns": None if normalizer is None else normalizer.returns,
        # SB3 shuffles minibatches with NumPy's legacy global generator, hence get_state
        "rng": (torch.get_rng_state(), np.random.get_state(), random.getstate()),  # noqa: NPY002
    }


def _load_resume_state(checkpoint: Path) -> dict[str, Any]:
    file = checkpoint / RESUME_FILE
    if not file.is_file():
        raise ConfigError(
            f"--resume: {checkpoint} has no {RESUME_FILE} (an older lagav_env wrote it) and cannot be "
            "continued exactly; start the run again in another --out"
        )
    with file.open("rb") as f:
        return pickle.load(f)


def _set_rng(states: tuple) -> None:
    torch_state, numpy_state, python_state = states
    torch.set_rng_state(torch_state)
    np.random.set_state(numpy_state)  # noqa: NPY002 (SB3 draws from the legacy global generator)
    random.setstate(python_state)


def _finite_or_none(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()}


def train(
    config: Mapping[str, Any],
    out: str | Path,
    *,
    resume: bool = False,
    callbacks: Sequence[BaseCallback] = (),
    quiet: bool = False,
) -> dict[str, Any]:
    """Train PPO as ``config`` says, writing the run to ``out``; returns the summary (``summary.json``).

    ``callbacks`` run after the run's own (a test interrupts a run with one).
    """
    cfg = resolve(config)
    out = Path(out)
    run = cfg["run"]
    checkpoint = _check_out(out, cfg, resume)
    state = json.loads((checkpoint / STATE_FILE).read_text()) if checkpoint else None
    if state and state["timesteps"] >= run["total_timesteps"]:
        if not quiet:
            print(f"{out}: already trained for {state['timesteps']} timesteps")
        return json.loads((out / SUMMARY_FILE).read_text())

    torch.set_num_threads(run["torch_threads"])
    resumed = _load_resume_state(checkpoint) if checkpoint else None
    base = resumed["venv"] if resumed else make_vec_env(cfg["env"], run["n_envs"])
    slots = slots_per_env(base)
    check_rollout(cfg, slots)
    spec = {
        **describe(described_env(base), cfg["env"]["view"]),
        "normalize_obs": run["normalize_obs"],
        "config": cfg,
    }
    if out.exists():
        remove_partial(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / CONFIG_FILE, json.dumps(cfg, indent=2))

    venv = monitor = VecMonitor(base)
    normalize = run["normalize_obs"] or run["normalize_reward"]
    if checkpoint:
        monitor.episode_returns, monitor.episode_lengths, monitor.episode_count = resumed["monitor"]
        if normalize:
            venv = VecNormalize.load(str(checkpoint / NORMALIZER_FILE), venv)
            venv.returns = resumed["returns"]
        # seed=None: no reseeding (of torch, of the environments' next reset); the states come below
        model = PPO.load(checkpoint / MODEL_FILE, env=venv, device="cpu", force_reset=False, seed=None)
        model.seed = run["seed"]
    else:
        model = new_model(venv, cfg)
    model.lagav_spec = spec
    model.set_logger(configure(str(out / "tb"), ["tensorboard"]))
    normalizer = model.get_vec_normalize_env()

    def save(folder: Path) -> None:
        atomic_write(folder / MODEL_FILE, model.save)
        if normalizer is not None:
            atomic_write(folder / NORMALIZER_FILE, lambda tmp: tmp.write_bytes(pickle.dumps(normalizer)))

    def save_all(folder: Path) -> None:
        save(folder)
        everything = _resume_state(base, monitor, normalizer)
        atomic_write(folder / RESUME_FILE, lambda tmp: tmp.write_bytes(pickle.dumps(everything)))

    copies = run["n_envs"]
    prior = SafetyCounts.from_dict(state["safety"]) if state else None
    shielded = cfg["env"]["shield"] != "none"
    safety = SafetyCallback(out, slots, copies, shielded, prior, state["collided"] if state else None)
    safety.start_csv(state["timesteps"] if state else None)
    throughput = ThroughputCallback(copies)
    prior_elapsed = state["elapsed_s"] if state else 0.0

    def run_state() -> dict[str, Any]:
        return {
            "safety": safety.tracker.total.as_dict(),
            "collided": safety.tracker.collided.tolist(),
            "elapsed_s": prior_elapsed + throughput.elapsed,
        }

    own: list[BaseCallback] = [safety, throughput]
    if run["checkpoint_every"]:
        own.append(CheckpointCallback(out, run["checkpoint_every"], save_all, run_state))
    if run["eval_every"]:
        obs_norm = normalizer.normalize_obs if normalizer is not None and run["normalize_obs"] else None
        agents = list(spec["agents"])
        own.append(
            EvalCallback(
                make_parallel_env(cfg["env"]),
                lambda: TrainedPolicy(model, spec, agents, obs_norm),
                run["eval_every"],
                run["eval_episodes"],
                seed=run["seed"] + 1_000_000,
            )
        )
    progress = (
        ProgressBarCallback(run["total_timesteps"], safety) if run["progress_bar"] and not quiet else None
    )
    if progress is not None:
        own.append(progress)
    if resumed:
        _set_rng(resumed["rng"])  # last: building the callbacks' envs must not move them
    try:
        model.learn(
            total_timesteps=run["total_timesteps"] - model.num_timesteps,
            callback=CallbackList([*own, *callbacks]),
            reset_num_timesteps=False,
        )
        totals = safety.tracker.total
        summary = _finite_or_none(
            {
                "view": cfg["env"]["view"],
                "shield": cfg["env"]["shield"],
                "timesteps": model.num_timesteps,
                "resumed_from": state["timesteps"] if state else None,
                **totals.as_dict(),
                **totals.rates(),
                **throughput.summary(),
                "elapsed_s": prior_elapsed + throughput.elapsed,
            }
        )
        # the final checkpoint last: until it is in place, --resume redoes (and rewrites) all this
        save(out)
        atomic_write_text(out / SUMMARY_FILE, json.dumps(summary, indent=2))
        save_checkpoint(out, save_all, run_state(), model.num_timesteps)
    finally:
        if progress is not None:
            progress.close()
        model.logger.close()
        venv.close()
    if not quiet:
        print(
            f"trained {summary['timesteps']} timesteps ({summary['env_steps_per_s']:.0f} env steps/s); "
            f"collisions: {totals.collision_agent_steps} agent-steps, {totals.collision_episodes} of "
            f"{totals.episodes} episodes; successes: {totals.successes}; wrote {out / MODEL_FILE}"
        )
    return summary


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="lagav train", description=plain(__doc__.split("\n")[0]))
    parser.add_argument("config", nargs="?", help="TOML configuration (or a run's config.json)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="override a key, e.g. --set ppo.learning_rate=1e-4 --set env.overrides.N=8 (repeatable)",
    )  # fmt: skip
    parser.add_argument("--out", help="run folder (default runs/<config name>)")
    parser.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its last checkpoint"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no closing line")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.config is None and not (args.resume and args.out):
        parser.error("give CONFIG, or --resume --out DIR to continue a run with its saved configuration")
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    return run(parser.prog, lambda: _run(args, out))


def _run(args: argparse.Namespace, out: Path) -> int:
    """``lagav train`` once parsed: the configuration and ``out`` checked, then :func:`train`."""
    out_folder(out)
    config = load(args.config if args.config is not None else out / CONFIG_FILE)
    for assignment in args.set:
        config = apply_set(config, assignment)
    try:
        train(config, out, resume=args.resume, quiet=args.quiet)
    except KeyboardInterrupt:
        again = f"lagav train --out {shlex.quote(str(out))} --resume"
        last = latest_checkpoint(out)
        if not (out / CONFIG_FILE).exists():
            raise Interrupted(f"nothing was written to {out}") from None
        if last is None:
            raise Interrupted(f"no checkpoint was written yet; {again} starts the run again") from None
        steps = json.loads((last / STATE_FILE).read_text())["timesteps"]
        raise Interrupted(f"kept the checkpoint {last} ({steps} timesteps); continue with: {again}") from None
    return 0


if __name__ == "__main__":
    sys.exit(main())
