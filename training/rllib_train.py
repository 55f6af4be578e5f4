"""``lagav train-rllib``: PPO with RLlib on the swarm, on a local or a remote Ray cluster.

RLlib's new API stack (RLModule, Learner, EnvRunner): one RLModule, ``shared``, acts for every
agent (parameter sharing), so each environment step gives N samples of one policy. Each of
``--env-runners`` Ray actors (0: the driver samples) steps ``--envs-per-runner`` copies of
``ParallelPettingZooEnv(lagav_env.parallel_env(scenario, **overrides))``, under
``lagav_env.shield(env, mode)`` unless ``--shield none``. One iteration samples at least
``--train-batch`` environment steps and runs ``--epochs`` passes of PPO over them in minibatches
of ``--minibatch`` agent-steps (RLlib requires ``--minibatch`` <= ``--train-batch``).

Each iteration prints the mean episode return (summed over the agents), the mean episode length,
the collision agent-steps (``info["cost"] > 0``), and the throughput: environment steps and
agent-steps sampled in the iteration divided by its wall time (sampling and learning). The out
folder gets ``checkpoint/`` (``Algorithm.from_checkpoint`` restores the run; the policy alone is
``checkpoint/learner_group/learner/rl_module/shared``, for ``RLModule.from_checkpoint``) and
``summary.json`` (the arguments, one row per iteration, the medians of the throughput).

Without ``--address`` a local Ray cluster is started (and stopped at the end); ``--address auto``
joins the cluster of this machine (``ray start --head``), ``--address ray://HOST:10001`` a remote
one through Ray Client. Every node needs lagav_env and ray[rllib] installed in the same versions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

import lagav_env
from lagav_env._cli_checks import Parser, integer, out_folder, override, plain, run, seconds
from lagav_env.scenarios import PRESETS
from lagav_env.shield import SHIELD_MODES

ENV_NAME = "lagav_env"
MODULE_ID = "shared"
CHECKPOINT_DIR = "checkpoint"
SUMMARY_FILE = "summary.json"
COLLISIONS = "collision_agent_steps"
SHIELDS = ("none", *SHIELD_MODES)


def make_env(env_config: dict[str, Any]) -> ParallelPettingZooEnv:
    """The RLlib env of ``{"scenario", "overrides", "shield"}``: the (shielded) ParallelEnv, wrapped."""
    env = lagav_env.parallel_env(env_config["scenario"], **env_config["overrides"])
    if env_config["shield"] != "none":
        env = lagav_env.shield(env, env_config["shield"])
    return ParallelPettingZooEnv(env)


class CollisionCount(RLlibCallback):
    """Logs the agent-steps with a neighbour within r (``info["cost"] > 0``), summed per iteration."""

    def on_episode_step(self, *, episode, metrics_logger, **kwargs) -> None:
        infos = episode.get_infos(-1)
        metrics_logger.log_value(COLLISIONS, sum(info["cost"] > 0 for info in infos.values()), reduce="sum")


def env_config(args: argparse.Namespace) -> dict[str, Any]:
    """The env creator's config from the arguments (``-N`` overrides ``--set N=...``)."""
    overrides = dict(args.set)
    if args.agents is not None:
        overrides["N"] = args.agents
    return {"scenario": args.scenario, "overrides": overrides, "shield": args.shield}


def build_config(args: argparse.Namespace) -> PPOConfig:
    """PPO on the new API stack with one RLModule shared by every agent."""
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config(args))
        .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=args.envs_per_runner)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=lambda agent_id, episode, **kw: MODULE_ID)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(args.hidden)))
        .training(
            train_batch_size_per_learner=args.train_batch,
            minibatch_size=args.minibatch,
            num_epochs=args.epochs,
            lr=args.lr,
        )
        .callbacks(CollisionCount)
        .debugging(seed=args.seed)
    )


def iteration_row(result: dict[str, Any], wall_s: float) -> dict[str, Any]:
    """One iteration's figures from ``Algorithm.train()``'s result; throughput over ``wall_s``."""
    runners = result["env_runners"]
    env_steps = int(runners["num_env_steps_sampled"])
    agent_steps = int(sum(runners["num_agent_steps_sampled"].values()))
    return {
        "iteration": int(result["training_iteration"]),
        "episode_return_mean": float(runners.get("episode_return_mean", math.nan)),
        "episode_len_mean": float(runners.get("episode_len_mean", math.nan)),
        "env_steps": env_steps,
        "agent_steps": agent_steps,
        "collision_agent_steps": int(runners.get(COLLISIONS, 0)),
        "wall_s": wall_s,
        "env_steps_per_s": env_steps / wall_s,
        "agent_steps_per_s": agent_steps / wall_s,
    }


def _print_row(row: dict[str, Any]) -> None:
    print(
        f"iter {row['iteration']:3d}  return {row['episode_return_mean']:9.3f}  "
        f"length {row['episode_len_mean']:7.1f}  collisions {row['collision_agent_steps']:5d}  "
        f"env-steps/s {row['env_steps_per_s']:8.1f}  agent-steps/s {row['agent_steps_per_s']:9.1f}",
        flush=True,
    )


def _start_ray(address: str | None, env_runners: int) -> bool:
    """Connect to ``address`` or start a local cluster; True if this call started Ray.

    The local cluster is a new one even if another runs on this machine (``ray.init()`` alone would
    join it) and gets at least ``env_runners + 1`` logical CPUs (the driver's learner and one per
    runner), so that the runners are scheduled on a small machine too."""
    if ray.is_initialized():
        return False
    if address is None:
        ray.init(address="local", num_cpus=max(os.cpu_count() or 1, env_runners + 1), include_dashboard=False)
    else:
        ray.init(address=address)
    return True


def train(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """Train ``args.iterations`` PPO iterations; write the checkpoint and the summary; return the summary."""
    make_env(env_config(args)).close()  # bad scenario, overrides or shield: fail before Ray starts
    out.mkdir(parents=True, exist_ok=True)
    started = _start_ray(args.address, args.env_runners)
    try:
        register_env(ENV_NAME, make_env)
        algo = build_config(args).build_algo()
        rows = []
        for _ in range(args.iterations):
            start = time.perf_counter()
            result = algo.train()
            rows.append(iteration_row(result, time.perf_counter() - start))
            _print_row(rows[-1])
        checkpoint = algo.save_to_path(str((out / CHECKPOINT_DIR).resolve()))
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    summary = {
        "arguments": {k: v for k, v in vars(args).items() if k != "set"} | {"env": env_config(args)},
        "iterations": rows,
        "median_env_steps_per_s": statistics.median(r["env_steps_per_s"] for r in rows),
        "median_agent_steps_per_s": statistics.median(r["agent_steps_per_s"] for r in rows),
        "checkpoint": str(checkpoint),
    }
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _hidden(text: str) -> tuple[int, ...]:
    """``64,64`` -> (64, 64): the widths of the policy and value networks' hidden layers."""
    try:
        widths = tuple(int(w) for w in text.split(","))
    except ValueError:
        widths = ()
    if not widths or min(widths) < 1:
        raise argparse.ArgumentTypeError(f"must be comma-separated integers >= 1, e.g. 64,64; got {text!r}")
    return widths


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="lagav train-rllib", description=plain(__doc__.split("\n")[0]))
    parser.add_argument(
        "--scenario", choices=sorted(PRESETS), default="circle", metavar="PRESET",
        help=f"preset: {', '.join(sorted(PRESETS))} (default circle)",
    )  # fmt: skip
    parser.add_argument("-N", "--agents", type=integer(1), help="number of agents (default: the preset's)")
    parser.add_argument(
        "--set", type=override, action="append", default=[], metavar="KEY=VALUE",
        help="scenario override or environment option, e.g. --set max_cycles=600 (repeatable)",
    )  # fmt: skip
    parser.add_argument("--shield", choices=SHIELDS, default="none", help="shield mode (default none)")
    parser.add_argument("--iterations", type=integer(1), default=10, help="PPO iterations (default 10)")
    parser.add_argument(
        "--env-runners", type=integer(0), default=2, help="Ray env runner actors; 0: the driver samples (2)"
    )
    parser.add_argument(
        "--envs-per-runner", type=integer(1), default=1, help="environment copies per runner (default 1)"
    )
    parser.add_argument(
        "--train-batch", type=integer(1), default=4000, help="env steps sampled per iteration (4000)"
    )
    parser.add_argument(
        "--minibatch", type=integer(1), default=1024, help="agent-steps per minibatch, <= --train-batch"
    )
    parser.add_argument("--epochs", type=integer(1), default=5, help="passes over each batch (default 5)")
    parser.add_argument("--lr", type=seconds, default=3e-4, help="learning rate (default 3e-4)")
    parser.add_argument("--hidden", type=_hidden, default=(64, 64), help="hidden layer widths (64,64)")
    parser.add_argument("--seed", type=integer(0), default=0, help="seed of RLlib and the env resets (0)")
    parser.add_argument("--out", default="runs/rllib", help="output folder (default runs/rllib)")
    parser.add_argument(
        "--address", help="join this Ray cluster (auto, HOST:6379 or ray://HOST:10001); default: start one"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.minibatch > args.train_batch:
        parser.error(f"--minibatch {args.minibatch} must be at most --train-batch {args.train_batch}")

    def command() -> int:
        out = out_folder(args.out)
        summary = train(args, out)
        env_rate, agent_rate = summary["median_env_steps_per_s"], summary["median_agent_steps_per_s"]
        print(
            f"wrote {out / SUMMARY_FILE} and {summary['checkpoint']}; median env-steps/s {env_rate:.1f}, "
            f"agent-steps/s {agent_rate:.1f}"
        )
        return 0

    return run(parser.prog, command)


if __name__ == "__main__":
    sys.exit(main())
