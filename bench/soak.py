"""Soak test: does memory stay flat over a million environment steps?

Steps one environment (default ``lagav_env.parallel_env("circle", N=12)``, optionally shielded) with
seeded uniform random actions in [-1, 1], resetting whenever the episode ends, and prints at
1e3, 1e4, 1e5, ... steps and every 1e5 steps in between:

* the process's resident memory (``VmRSS`` of ``/proc/self/status``; elsewhere the peak RSS of
  ``resource.getrusage``, which can only grow);
* for the ``--window`` steps just before each decade mark, under ``tracemalloc``: the Python memory
  allocated in the window and still alive at its end (a leak's rate, per step) and the window's
  peak; tracing only those windows keeps the run at full speed (tracing everything is 3-4x slower);
* the wall time and the steps per second so far.

Then the least-squares slope of the RSS over the marks from 1e4 on (bytes per step), and the
growth from 1e4 to the end. Exit status 1 if that growth exceeds ``--tolerance-mb`` (default 10 MB
over the run: 10 bytes per step for 1e6 steps; allocator noise is well under that), else 0. With
``--top K`` the K allocation sites holding most of a window's retained memory are printed too::

    python bench/soak.py                                  # circle N = 12, no shield, 1e6 steps
    python bench/soak.py --shield tank --steps 1e5 --top 5
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

import lagav_env

MB = 2**20


def rss_bytes() -> int:
    """Resident memory now (Linux ``VmRSS``), or the peak resident memory where /proc is missing."""
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024  # bytes on macOS, KiB on Linux


def marks(steps: int) -> list[int]:
    """1e3, 1e4, ... up to ``steps``, every 1e5 in between, and ``steps`` itself."""
    decades = [10**k for k in range(3, 20) if 10**k <= steps]
    return sorted({*decades, *range(100_000, steps + 1, 100_000), steps})


def make_env(scenario: str, n_agents: int, shield: str):
    env = lagav_env.parallel_env(scenario, N=n_agents)
    return env if shield == "none" else lagav_env.shield(env, shield)


def slope(points: list[tuple[int, int]]) -> float:
    """Least-squares d(RSS)/d(step) in bytes per step."""
    x, y = (np.array(v, dtype=float) for v in zip(*points, strict=True))
    return float(np.polyfit(x, y, 1)[0]) if len(points) > 1 else 0.0


def soak(args: argparse.Namespace) -> int:
    env = make_env(args.scenario, args.N, args.shield)
    rng = np.random.default_rng(args.seed)
    env.reset(seed=args.seed)
    agents = list(env.possible_agents)
    shape = (len(agents), *env.action_space(agents[0]).shape)
    todo = marks(args.steps)
    traced = {m: max(1, min(args.window, m // 10)) for m in todo if m in {10**k for k in range(3, 20)}}
    print(f"soak: {args.scenario} N={args.N} shield={args.shield} steps={args.steps} seed={args.seed}")
    print(f"{'step':>9} {'RSS MB':>8} {'traced window':>24} {'wall s':>8} {'steps/s':>8}")
    points, episodes, start = [], 0, time.perf_counter()
    window_start = {m - w: m for m, w in traced.items()}
    for step in range(1, args.steps + 1):
        if step - 1 in window_start:
            tracemalloc.start()
        actions = rng.uniform(-1.0, 1.0, shape).astype(np.float32)
        env.step(dict(zip(agents, actions, strict=True)))
        if not env.agents:
            env.reset()
            episodes += 1
        if step not in todo:
            continue
        window, top = "", []
        if step in traced:
            retained, peak = tracemalloc.get_traced_memory()
            if args.top:
                top = tracemalloc.take_snapshot().statistics("lineno")[: args.top]
            tracemalloc.stop()
            window = f"{retained / traced[step]:7.1f} B/step, peak {peak / MB:5.2f} MB"
        wall = time.perf_counter() - start
        points.append((step, rss_bytes()))
        print(f"{step:>9} {points[-1][1] / MB:8.1f} {window:>24} {wall:8.1f} {step / wall:8.0f}", flush=True)
        for stat in top:
            print(f"{'':>12}{stat.size / 1024:8.1f} KiB in {stat.count} blocks at {stat.traceback}")
    later = [(s, r) for s, r in points if s >= 10_000]
    print(f"episodes: {episodes}; wall time {time.perf_counter() - start:.0f} s")
    if len(later) < 2:
        print("fewer than two marks from 1e4 on: no growth check")
        return 0
    growth = later[-1][1] - later[0][1]
    verdict = "FAIL" if growth > args.tolerance_mb * MB else "ok"
    print(
        f"RSS {later[0][1] / MB:.1f} MB at {later[0][0]} -> {later[-1][1] / MB:.1f} MB at {later[-1][0]}: "
        f"growth {growth / MB:+.2f} MB (tolerance {args.tolerance_mb:g} MB), slope {slope(later):+.3f} "
        f"bytes/step: {verdict}"
    )
    return 1 if verdict == "FAIL" else 0


def positive_count(text: str) -> int:
    value = float(text)
    if not value.is_integer() or value < 1:
        raise argparse.ArgumentTypeError(f"a whole number of steps >= 1 (1e6 is fine), got {text!r}")
    return int(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench/soak.py", description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="circle", help="preset name (default circle)")
    parser.add_argument("--N", type=positive_count, default=12, help="agents (default 12)")
    modes = ["none", "setpoint", "tank", "additive", "cbf"]
    parser.add_argument("--shield", default="none", choices=modes, help="shield mode (default none)")
    parser.add_argument("--steps", type=positive_count, default=1_000_000, help="environment steps (1e6)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first reset and the actions")
    parser.add_argument("--tolerance-mb", type=float, default=10.0, help="allowed RSS growth from 1e4 on")
    parser.add_argument("--window", type=positive_count, default=1000, help="traced steps before a decade")
    parser.add_argument("--top", type=int, default=0, help="allocation sites to list per traced window")
    return soak(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
