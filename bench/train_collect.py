"""How fast ``lagav train`` collects: PPO on the batched core beside PPO on PettingZoo env copies.

    python bench/train_collect.py                                  # circle8_tank, 3 repeats of 4 rollouts
    python bench/train_collect.py --config training/configs/circle8_setpoint.toml --rollouts 2
    python bench/train_collect.py --set run.n_envs=16 --set ppo.n_steps=64    # more copies, same rollout

Both rows run the config's own training loop, as ``lagav train`` builds it (the config's
``[env]``, ``[ppo]`` and ``[run]``: its copies, ``VecMonitor``, ``VecNormalize``, torch threads,
PPO's updates; ``--set section.key=value`` as ``lagav train`` takes it), for ``--rollouts``
rollouts of ``n_steps`` per copy, and differ only in the VecEnv:

* ``batched core``: :class:`lagav_env.training.vec_env.BatchVecEnv` over one
  :class:`lagav_env.batch.SwarmBatch` of the copies (shield included), what ``lagav train`` uses;
* ``PettingZoo copies``: :class:`~lagav_env.training.vec_env.ParallelVecEnv` over one
  (shielded) ``parallel_env`` per copy, what ``lagav train`` used before the batched core ran
  shields. The two give the same slots bit for bit (``tests/training/test_batch_vec_env.py``).

Each row reports agent-steps/s while collecting (the time between a rollout's start and its end,
policy inference included: SB3's ``collect_rollouts``) and overall (PPO's updates included).
After an untimed warm-up of each row, the repeats alternate the rows (repeat 1 of both, then
repeat 2, ...); the table gives medians and the ratio of medians to the PettingZoo copies. The
target, collection at least 3x the copies, is reported, never asserted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import torch
from _report import publish, target_line, versions
from stable_baselines3.common.vec_env import VecMonitor

from lagav_env.training.callbacks import ThroughputCallback
from lagav_env.training.config import apply_set, load, resolve
from lagav_env.training.envs import make_batch, make_parallel_env
from lagav_env.training.train import new_model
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
    model = new_model(VecMonitor(base), cfg)
    throughput = ThroughputCallback(run["n_envs"])
    model.learn(total_timesteps=rollouts * model.n_steps * base.num_envs, callback=throughput)
    model.get_env().close()
    summary = throughput.summary()
    return summary["collect_env_steps_per_s"] * slots, summary["env_steps_per_s"] * slots


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", type=Path, default=Path("training/configs/circle8_tank.toml"))
    parser.add_argument("--rollouts", type=int, default=4, help="rollouts per measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--out", type=Path, default=Path("out/train_collect.md"))
    args = parser.parse_args(argv)
    config = load(args.config)
    for assignment in args.set:
        config = apply_set(config, assignment)
    cfg = resolve(config)
    for make in ROWS.values():  # warm-up, not timed: numba's caches, torch's first calls
        measure(cfg, make, 1)
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in ROWS}
    for repeat in range(args.repeats):
        for name, make in ROWS.items():
            results[name].append(measure(cfg, make, args.rollouts))
            print(f"# repeat {repeat + 1} {name}: {results[name][-1]}", file=sys.stderr, flush=True)
    median = {name: [statistics.median(r[k] for r in runs) for k in (0, 1)] for name, runs in results.items()}
    collect = {name: [r[0] for r in runs] for name, runs in results.items()}
    env = cfg["env"]
    lines = [
        f"PPO collection, {' '.join([str(args.config), *args.set])} (shield {env['shield']}, "
        f"{cfg['run']['n_envs']} copies, "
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
