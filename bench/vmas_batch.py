"""Agent-steps per second of lagav's batched core beside VMAS's ``navigation``, both batched, in one run.

VMAS is not a dependency of ``lagav_env``: it lives in the benchmark's own environment only, and
needs torch; install it first, the CPU build unless the GPU is wanted (the default wheel on Linux is
a multi-GB CUDA build; VMAS runs here on ``device="cpu"``)::

    python -m venv /tmp/vmas-venv
    . /tmp/vmas-venv/bin/activate
    pip install torch --index-url https://download.pytorch.org/whl/cpu
    pip install -r bench/requirements-vmas.txt        # vmas from PyPI
    pip install -e /path/to/lagav_env

Then::

    python bench/vmas_batch.py                        # 5 repeats x 50 steps, B = 1024, N = 12
    python bench/vmas_batch.py --repeats 7 --steps 100 --num-envs 256 --out out/vmas_batch.md
    python bench/vmas_batch.py --threads 1 --numba-threads 1      # one thread each

What is timed, for every row alike: ``steps`` calls of the batched step with the random action draw
before each one, and the resets of the environments that ended (inside the loop, see below). Building
the environments, their one reset before the first repeat and ``--warmup`` steps (numba compiles or
loads its cache) are not timed; a repeat goes on from where the previous one stopped.

* ``vmas navigation``: ``vmas.make_env("navigation", num_envs=B, device="cpu",
  continuous_actions=True, n_agents=N, collisions=...)``, ``max_steps=None`` (VMAS's default: an
  infinite horizon; its own MPE comparison runs the same way). One env step is the world's
  ``dt`` = 0.1 s (``vmas.simulator.core.World``'s default) in ``substeps`` = 2 integration steps of
  0.05 s (set by the scenario's ``make_world``); both are read from the built world and printed. VMAS
  has no automatic reset: an environment whose ``done`` is set (all agents on their goals) is reset
  with ``env.reset_at(i)``, as VMAS's RLlib wrapper does, inside the timed loop. The scenario ties its
  lidar to ``collisions``: ``collisions=False`` is the row without lidar (and then agents neither
  collide nor sense each other); ``collisions=True`` adds a lidar of ``n_lidar_rays`` = 12 rays of
  range ``lidar_range`` = 0.35 on every agent, seeing the other agents, and collisions between agents.
  The lidar row is slow, so it runs ``--lidar-steps`` steps per repeat (agent-steps/s is a rate).
* ``lagav circle``: ``lagav_env.batch.SwarmBatch("circle", num_envs=B, N=N, substeps=s)``, one env
  step = 0.1 s of simulated time in ``s`` kernel steps of 0.1/s s (the default s = 10; s = 2 is
  VMAS's count; s = 1 one integration step per env step). Automatic reset of finished swarms happens
  inside ``step`` and is timed with it (episodes end at the preset's ``max_cycles``, or on arrival).
* random actions: one uniform draw per step for all agents of all environments inside the action
  bounds (VMAS: ``[-u_range, u_range]`` of its action spaces, a seeded ``torch.Generator``, split
  into its list of per-agent tensors; lagav: its ``single_action_space``, a seeded ``numpy``
  generator). Its cost is inside every loop.

Threads: torch gets ``--threads`` (default 2, the machine's cores), numba its default unless
``--numba-threads`` is given; both are printed. Repeats run round-robin (repeat 1 of every row, then
repeat 2, ...), so that a slow spell of the machine falls on all rows alike. The table gives agent-steps/s
(env steps x B x N per second) as the median over the repeats with the min-max spread, and the ratio of
medians to VMAS navigation without lidar measured in the same run; on a shared machine absolute numbers
move, the ratios much less. The target, lagav at least 2x VMAS navigation without lidar, is reported,
never asserted.
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from _report import publish, target_line, versions

from lagav_env.batch import SwarmBatch

#: The target: lagav at least this many times VMAS navigation's agent-steps/s without lidar.
TARGET_RATIO = 2.0
#: The distributions whose versions the report gives.
VERSIONS = ("lagav_env", "vmas", "torch", "numpy", "numba")
BASELINE = "vmas navigation, no lidar"


class VmasRunner:
    """VMAS ``navigation``, B environments, stepped with uniform random actions; done ones reset."""

    def __init__(self, num_envs: int, agents: int, lidar: bool, seed: int):
        import torch
        import vmas

        self.torch = torch
        self.env = env = vmas.make_env(
            "navigation", num_envs=num_envs, device="cpu", continuous_actions=True, seed=seed,
            n_agents=agents, collisions=lidar,
        )  # fmt: skip
        world = env.world
        self.dt, self.substeps = world.dt, world._substeps  # VMAS has no public substeps accessor
        scenario = env.scenario
        self.detail = (
            f"lidar: {scenario.n_lidar_rays} rays, range {scenario.lidar_range}" if lidar else "no lidar"
        ) + f", obs {env.observation_space[0].shape[0]}"
        low = np.stack([s.low for s in env.action_space])
        high = np.stack([s.high for s in env.action_space])
        self.low = torch.as_tensor(low)[:, None, :]  # (N, 1, n): one draw for all agents and envs
        self.span = torch.as_tensor(high - low)[:, None, :]
        self.shape = (agents, num_envs, low.shape[1])
        self.generator = torch.Generator().manual_seed(seed)

    def run(self, steps: int) -> tuple[float, int]:
        """Seconds for ``steps`` steps (action draws and resets of done envs included), and resets."""
        env, torch, resets = self.env, self.torch, 0
        start = time.perf_counter()
        for _ in range(steps):
            actions = self.low + self.span * torch.rand(self.shape, generator=self.generator)
            _, _, done, _ = env.step(list(actions.unbind(0)))
            for i in torch.nonzero(done).flatten().tolist():
                env.reset_at(i)
                resets += 1
        return time.perf_counter() - start, resets


class LagavRunner:
    """lagav's batched core on the circle preset, stepped with uniform random actions."""

    def __init__(self, num_envs: int, agents: int, substeps: int, seed: int):
        self.core = core = SwarmBatch("circle", num_envs=num_envs, N=agents, substeps=substeps)
        obs, _ = core.reset(seed=seed)
        self.dt, self.substeps = core.dt, core.substeps
        self.detail = f"obs {obs.shape[-1]}, no shield"
        space = core.single_action_space
        self.low, self.high = space.low, space.high
        self.shape, self.dtype = (num_envs, agents, core.n), space.dtype
        self.rng = np.random.default_rng(seed)

    def run(self, steps: int) -> tuple[float, int]:
        """Seconds for ``steps`` steps (action draws and automatic resets included), and resets."""
        core, resets = self.core, 0
        start = time.perf_counter()
        for _ in range(steps):
            actions = self.rng.uniform(self.low, self.high, self.shape).astype(self.dtype)
            _, _, terminations, truncations, _ = core.step(actions)
            resets += int((terminations[:, 0] | truncations[:, 0]).sum())
        return time.perf_counter() - start, resets


@dataclass
class Row:
    """One table row: its runner, the steps it takes per repeat, and the rates measured."""

    label: str
    runner: Any
    steps: int
    agent_steps: int  # per env step: B x N
    rates: list[float] = field(default_factory=list)  # agent-steps/s per repeat
    resets: int = 0


def build_rows(args: argparse.Namespace) -> list[Row]:
    B, N, seed = args.num_envs, args.agents, args.seed
    rows = [
        Row(BASELINE, VmasRunner(B, N, False, seed), args.steps, B * N),
        Row("vmas navigation, lidar", VmasRunner(B, N, True, seed), args.lidar_steps, B * N),
    ]
    for s in args.lagav_substeps:
        rows.append(Row(f"lagav circle, substeps={s}", LagavRunner(B, N, s, seed), args.steps, B * N))
        print(f"built: {rows[-1].label}", file=sys.stderr)
    return rows


def measure(rows: list[Row], repeats: int, warmup: int) -> None:
    for row in rows:
        row.runner.run(warmup)
        print(f"warmed up: {row.label}", file=sys.stderr)
    for r in range(repeats):
        for row in rows:
            elapsed, resets = row.runner.run(row.steps)
            row.rates.append(row.steps * row.agent_steps / elapsed)
            row.resets += resets
        summary = ", ".join(f"{row.label}: {row.rates[-1]:,.0f}" for row in rows)
        print(f"repeat {r + 1}/{repeats} (agent-steps/s): {summary}", file=sys.stderr)


def table(rows: list[Row]) -> str:
    base = statistics.median(rows[0].rates)
    lines = [
        "| row | sim s per env step (substeps x dt) | steps per repeat | median agent-steps/s | min-max "
        f"| median env steps/s | ratio to {BASELINE} | timed resets |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        run, median = row.runner, statistics.median(row.rates)
        sim = f"{run.dt:g} ({run.substeps} x {run.dt / run.substeps:g} s)"
        cells = (
            row.label, sim, str(row.steps), f"{median:,.0f}", f"{min(row.rates):,.0f}-{max(row.rates):,.0f}",
            f"{median / row.agent_steps:,.2f}", f"{median / base:.2f}x", str(row.resets),
        )  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def verdict(rows: list[Row]) -> list[str]:
    """The target line per lagav row, with the spread of the paired per-repeat ratios."""
    return [
        target_line(row.label, row.rates, rows[0].rates, TARGET_RATIO, 2)
        for row in rows
        if row.label.startswith("lagav")
    ]


def report(rows: list[Row], args: argparse.Namespace, threads: str, loads: list[str]) -> str:
    details = "; ".join(f"{row.label}: {row.runner.detail}" for row in rows)
    lines = [
        "# Batched agent-steps per second: lagav's core and VMAS navigation",
        "",
        f"`{shlex.join(['python', 'bench/vmas_batch.py', *sys.argv[1:]])}`: B = {args.num_envs} environments "
        f"of N = {args.agents} agents, random actions, {args.repeats} repeats (round-robin) after "
        f"{args.warmup} warm-up steps per row; median and min-max over the repeats; ratios of medians "
        f"against {BASELINE} of the same run.",
        "",
        table(rows),
        "",
        *verdict(rows),
        "",
        f"Rows: {details}. VMAS's lidar is tied to its `collisions` option: the row without lidar has no "
        "collisions between agents either.",
        "",
        f"{threads}. Load average (1 min) at start and end: {' / '.join(loads)}; the CPU is shared, so "
        "absolute rates are low, the ratios of one alternating run are what counts.",
        "",
        f"{versions(VERSIONS)}.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per row (default 5)")
    parser.add_argument("--steps", type=int, default=50, help="env steps per repeat (default 50)")
    parser.add_argument(
        "--lidar-steps", type=int, default=5, help="env steps per repeat of the VMAS lidar row (default 5)"
    )
    parser.add_argument("--num-envs", type=int, default=1024, help="environments per batch B (default 1024)")
    parser.add_argument("--agents", type=int, default=12, help="agents per environment N (default 12)")
    parser.add_argument(
        "--lagav-substeps", type=int, nargs="+", default=[10, 2, 1], help="lagav kernel steps per env step"
    )
    parser.add_argument("--warmup", type=int, default=2, help="untimed steps per row first (default 2)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--numba-threads", type=int, default=None, help="numba threads (default: numba's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/vmas_batch.md", help="Markdown report (out/vmas_batch.md)")
    args = parser.parse_args()
    counts = (args.repeats, args.steps, args.lidar_steps, args.num_envs, args.agents, args.warmup)
    if min(*counts, args.threads) < 1 or min(args.lagav_substeps) < 1:
        parser.error(
            "--repeats, --steps, --lidar-steps, --num-envs, --agents, --warmup, --threads and "
            "--lagav-substeps must be positive integers"
        )
    if args.numba_threads is not None and not 1 <= args.numba_threads <= numba.config.NUMBA_NUM_THREADS:
        parser.error(f"--numba-threads must be between 1 and {numba.config.NUMBA_NUM_THREADS}")
    try:
        import torch
        import vmas  # noqa: F401
    except ImportError as err:
        sys.exit(
            f"VMAS or torch is missing ({err}); create the benchmark's environment as this script's "
            "docstring says (pip install torch==2.13.0, then pip install -r bench/requirements-vmas.txt)."
        )
    torch.set_num_threads(args.threads)
    if args.numba_threads is not None:
        numba.set_num_threads(args.numba_threads)
    threads = f"torch threads {torch.get_num_threads()}, numba threads {numba.get_num_threads()}"
    print(threads, file=sys.stderr)

    loads = [f"{os.getloadavg()[0]:.1f}"]
    rows = build_rows(args)
    measure(rows, args.repeats, args.warmup)
    loads.append(f"{os.getloadavg()[0]:.1f}")
    text = report(rows, args, threads, loads)
    publish(text, args.out)


if __name__ == "__main__":
    main()
