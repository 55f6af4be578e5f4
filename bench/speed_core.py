"""Wall time of the paper's full 20,000 s example on the simulation kernel, per variant.

    python bench/speed_core.py --repeats 5                       # both variants of lagav reproduce
    python bench/speed_core.py --variant paper --duration 2000

For each variant of ``lagav reproduce`` (``paper``: Table I and eq. (6); ``certified``: the
banked rule), the median (and spread) of several runs after one warm-up (numba compilation),
the real-time factor and the time per kernel step; the variants' runs alternate, and the
summary gives the ratio of their medians and the ratio to a fixed numpy workload timed in the
same process, so that figures from machines of different speed can be compared.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from lagav_env import paper
from lagav_env.reproduce import VARIANTS
from lagav_env.rollout import simulate
from lagav_env.state import DEFAULT_DT, DEFAULT_METHOD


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
    parser.add_argument("--variant", choices=sorted(VARIANTS), action="append")
    args = parser.parse_args()
    names = args.variant or ["paper", "certified"]
    scenarios = {name: VARIANTS[name].scenario() for name in names}
    for scenario in scenarios.values():
        simulate(scenario, 10.0, dt=args.dt, method=args.method)  # compile
    walls: dict[str, list[float]] = {name: [] for name in names}
    refs = []
    for _ in range(args.repeats):
        refs.append(reference_workload())
        for name, scenario in scenarios.items():
            start = time.perf_counter()
            simulate(scenario, args.duration, dt=args.dt, method=args.method)
            walls[name].append(time.perf_counter() - start)
    ref = statistics.median(refs)
    steps = args.duration / args.dt
    print(f"Section VI, {args.duration:g} s at dt = {args.dt:g} ({args.method}), {args.repeats} runs each")
    for name, times in walls.items():
        wall = statistics.median(times)
        print(
            f"{name}: median {wall:.2f} s (min {min(times):.2f}, max {max(times):.2f}); "
            f"real-time factor {args.duration / wall:.0f}x; {wall / steps * 1e6:.2f} us per step; "
            f"{wall / ref:.1f} x the reference numpy workload (median {ref:.3f} s)"
        )
    if len(names) == 2:
        a, b = names
        print(f"ratio {b} / {a}: {statistics.median(walls[b]) / statistics.median(walls[a]):.2f}")


if __name__ == "__main__":
    main()
