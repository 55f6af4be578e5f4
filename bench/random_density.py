"""How crowding limits the certified law on ``random`` N = 20: agents home against the box's size.

    python bench/random_density.py                       # box sides 1.6 (the preset's), 2, 2.5, 3 R sqrt(N)
    python bench/random_density.py --factors 1.6 3 --seeds 4

Each (factor, seed) runs the kernel's law (banked rule, presets' defaults, step 0.01 s) on
``random`` N = 20 with ``side = factor R sqrt(N)`` for the preset's 200 s. Columns: the share of
agents within 0.5 m of their goals at the end, and the episodes with every agent home. Runs in
parallel over the cores and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from lagav_env.rollout import simulate
from lagav_env.scenarios import PRESETS, make_scenario

N = 20
TOLERANCE = 0.5


def run(job: tuple[float, int]) -> tuple[float, float]:
    factor, seed = job
    R = PRESETS["random"].defaults["R"]
    scenario = make_scenario("random", np.random.default_rng(seed), N=N, side=factor * R * math.sqrt(N))
    env = PRESETS["random"].env_defaults
    duration = env["max_cycles"] * env["dt"]
    traj = simulate(scenario, duration, record_every=1.0)
    return factor, float(np.mean(traj.distance_to_goal(duration) <= TOLERANCE))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--factors", type=float, nargs="+", default=[1.6, 2.0, 2.5, 3.0])
    parser.add_argument("--seeds", type=int, default=8)
    args = parser.parse_args(argv)
    with ProcessPoolExecutor() as pool:
        rows = list(pool.map(run, [(f, s) for f in args.factors for s in range(args.seeds)]))
    print("| side / (R sqrt(N)) | agents home | episodes all home |\n|---:|---:|---:|")
    for factor in args.factors:
        home = [h for f, h in rows if f == factor]
        print(f"| {factor:g} | {100 * np.mean(home):.0f} % | {sum(h == 1.0 for h in home)} / {len(home)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
