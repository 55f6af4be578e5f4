"""Wall time of the paper's full 20,000 s example on the simulation kernel.

    python bench/speed_core.py --repeats 5

Reports the median (and spread) of several runs after one warm-up (numba compilation), the
real-time factor, the time per kernel step, and the ratio to a fixed numpy workload timed in
the same process, so that figures from machines of different speed can be compared.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from lagav_env import paper
from lagav_env.rollout import simulate
from lagav_env.sim import DEFAULT_DT, DEFAULT_METHOD


def reference_workload() -> float:
    """Seconds for a fixed numpy task (200 products of 200 x 200 matrices)."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((200, 200))
    start = time.perf_counter()
    for _ in range(200):
        a = np.tanh(a @ a / 200.0)
    return time.perf_counter() - start


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=paper.DURATION)
    parser.add_argument("--dt", type=float, default=DEFAULT_DT)
    parser.add_argument("--method", default=DEFAULT_METHOD)
    args = parser.parse_args()
    scenario = paper.section_vi()
    simulate(scenario, 10.0, dt=args.dt, method=args.method)  # compile
    walls, refs = [], []
    for _ in range(args.repeats):
        refs.append(reference_workload())
        start = time.perf_counter()
        simulate(scenario, args.duration, dt=args.dt, method=args.method)
        walls.append(time.perf_counter() - start)
    wall = statistics.median(walls)
    ref = statistics.median(refs)
    steps = args.duration / args.dt
    print(f"Section VI, {args.duration:g} s at dt = {args.dt:g} ({args.method}), {args.repeats} runs")
    print(f"wall time: median {wall:.2f} s (min {min(walls):.2f}, max {max(walls):.2f})")
    print(f"real-time factor: {args.duration / wall:.0f}x; {wall / steps * 1e6:.2f} us per step (12 agents)")
    print(f"ratio to the reference numpy workload: {wall / ref:.1f} (reference median {ref:.3f} s)")


if __name__ == "__main__":
    main()
