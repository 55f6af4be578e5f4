"""How fast ``lagav train`` collects: PPO on the batched core beside PPO on PettingZoo env copies.

    python bench/train_collect.py                                  # circle8_tank, 3 repeats of 4 rollouts
    python bench/train_collect.py --config training/configs/circle8_setpoint.toml --rollouts 2

Both rows run the config's own training loop, as ``lagav train`` builds it (the config's
``[env]``, ``[ppo]`` and ``[run]``: its copies, ``VecMonitor``, ``VecNormalize``, torch threads,
PPO's updates), for ``--rollouts`` rollouts of ``n_steps`` per copy, and differ only in the VecEnv:

* ``batched core``: :class:`lagav_env.training.vec_env.BatchVecEnv` over one
  :class:`lagav_env.batch.SwarmBatch` of the copies (shield included), what ``lagav train`` uses;
* ``PettingZoo copies``: :class:`~lagav_env.training.vec_env.ParallelVecEnv` over one
  (shielded) ``parallel_env`` per copy, what ``lagav train`` used before the batched core ran
  shields. The two give the same slots bit for bit (``tests/training/test_batch_vec_env.py``).

Each row reports agent-steps/s while collecting (the time between a rollout's start and its end,
policy inference included: SB3's ``collect_rollouts``) and overall (PPO's updates included). The
repeats alternate the rows (repeat 1 of both, then repeat 2, ...); the table gives medians and
the ratio of medians to the PettingZoo copies. The issue's target, collection at least 3x, is
reported, never asserted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import torch
from _report import publish, target_line, versions
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from lagav_env.training.callbacks import ThroughputCallback
from lagav_env.training.config import load, resolve
from lagav_env.training.envs import make_batch, make_parallel_env
from lagav_env.training.train import ppo_kwargs
from lagav_env.training.vec_env import BatchVecEnv, ParallelVecEnv

ROWS = {
    "batched core": lambda env, n: BatchVecEnv(make_batch(env, n)),
    "PettingZoo copies": lambda env, n: ParallelVecEnv([lambda: make_parallel_env(env)] * n),
}
BASELINE = "PettingZoo copies"


def measure(cfg: dict, make, rollouts: int) -> tuple[float, float]:
    """``(collect, overall)`` agent-steps/s of ``rollouts`` rollouts of PPO on ``make``'s VecEnv."""
    run = cfg["run"]
    torch.set_num_threads(run["torch_threads"])
    base = make(cfg["env"], run["n_envs"])
    slots = base.num_envs // run["n_envs"]
    venv = VecMonitor(base)
    if run["normalize_obs"] or run["normalize_reward"]:
        venv = VecNormalize(
            venv,
            norm_obs=run["normalize_obs"],
            norm_reward=run["normalize_reward"],
            gamma=cfg["ppo"]["gamma"],
        )
    model = PPO("MlpPolicy", venv, seed=run["seed"], device="cpu", **ppo_kwargs(cfg["ppo"]))
    throughput = ThroughputCallback(run["n_envs"])
    model.learn(total_timesteps=rollouts * model.n_steps * base.num_envs, callback=throughput)
    venv.close()
    summary = throughput.summary()
    return summary["collect_env_steps_per_s"] * slots, summary["env_steps_per_s"] * slots


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", type=Path, default=Path("training/configs/circle8_tank.toml"))
    parser.add_argument("--rollouts", type=int, default=4, help="rollouts per measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("out/train_collect.md"))
    args = parser.parse_args(argv)
    cfg = resolve(load(args.config))
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in ROWS}
    for repeat in range(args.repeats):
        for name, make in ROWS.items():
            results[name].append(measure(cfg, make, args.rollouts))
            print(f"# repeat {repeat + 1} {name}: {results[name][-1]}", file=sys.stderr, flush=True)
    median = {name: [statistics.median(r[k] for r in runs) for k in (0, 1)] for name, runs in results.items()}
    collect = {name: [r[0] for r in runs] for name, runs in results.items()}
    env = cfg["env"]
    lines = [
        f"PPO collection, {args.config} (shield {env['shield']}, {cfg['run']['n_envs']} copies, "
        f"n_steps {cfg['ppo']['n_steps']}), {args.rollouts} rollouts x {args.repeats} repeats, medians",
        "",
        "| VecEnv | collect agent-steps/s | x copies | overall agent-steps/s (updates included) | x copies |",
        "|---|---|---|---|---|",
    ]
    base_collect, base_overall = median[BASELINE]
    for name, (rate, overall) in median.items():
        lines.append(
            f"| {name} | {rate:,.0f} | {rate / base_collect:.2f} | {overall:,.0f} | "
            f"{overall / base_overall:.2f} |"
        )
    label = "collection, batched core / PettingZoo copies"
    lines += ["", target_line(label, collect["batched core"], collect[BASELINE], 3.0, 2), ""]
    lines.append(versions(["lagav_env", "stable-baselines3", "torch", "numba", "numpy"]))
    publish("\n".join(lines), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
