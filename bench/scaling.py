"""Steps per second against swarm size, in three shells: the raw kernel, the array core and the
PettingZoo API; the cell list against the all-pairs loops.

    python bench/scaling.py                         # N = 12, 100, 1000, 5000
    python bench/scaling.py --sizes 100 1000 --repeats 5

One swarm of the ``random`` preset at its density (box side ``max(30, 1.6 R sqrt(N))``), the
default 0.1 s environment step in its kernel substeps, random actions. Three loops: the raw kernel
step (``run_steps`` in ``MODE_FORCE`` plus ``sense_neighbors``: the floor, no observation assembled,
no reward), the array core (:func:`lagav_env.batched_env` with one swarm: checked actions in,
observations, rewards and info arrays out) and the PettingZoo ``parallel_env`` step (no shield:
the same episode with per-agent dicts). Each figure is the median over ``--repeats`` timed
blocks (each at least ``--block`` seconds, after a warm-up step). The all-pairs figures come from a
subprocess in which :data:`lagav_env.neighbors.CELL_LIST_MIN_N` is raised above every N before
numba compiles (with its own ``NUMBA_CACHE_DIR``, so no cached kernel of the other path is reused).

The preset's rejection sampler is ``O(N^2)`` draws of 128 candidates (30 s for N = 1000, more than
5 minutes for N = 5000), so this script replaces it, for every N, with a jittered lattice in the
same box: pairwise at least R apart, the preset's density.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def _lattice_sampler(rng: np.random.Generator, N: int, side: float, R: float, what: str) -> np.ndarray:
    """N points in ``[-side/2, side/2]^2`` pairwise >= R: random sites of a square lattice, jittered."""
    m = math.ceil(math.sqrt(N))
    a = side / m
    if a < R:
        raise ValueError(
            f"{what}: a lattice of {m} x {m} sites in a box of side {side} is closer than R = {R}"
        )
    sites = rng.choice(m * m, N, replace=False)
    centre = (np.stack([sites % m, sites // m], axis=1) + 0.5) * a - side / 2
    return centre + rng.uniform(-(a - R) / 2, (a - R) / 2, (N, 2))


def _timed(step, repeats: int, block: float) -> float:
    """Median seconds per call of ``step`` over ``repeats`` blocks of at least ``block`` seconds."""
    step()
    per_call = []
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        while True:
            step()
            calls += 1
            elapsed = time.perf_counter() - start
            if elapsed >= block:
                break
        per_call.append(elapsed / calls)
    return statistics.median(per_call)


def measure(sizes: list[int], repeats: int, block: float) -> dict[int, dict[str, float]]:
    """Seconds per environment step, ``{N: {"kernel": s, "batch": s, "env": s}}``."""
    import lagav_env.scenarios as scenarios

    scenarios._sample_separated = _lattice_sampler  # see the module docstring
    out = {}
    for N in sizes:
        out[N] = _measure_size(N, repeats, block)
        print(f"# N = {N}: {json.dumps(out[N])}", file=sys.stderr, flush=True)
    return out


def _measure_size(N: int, repeats: int, block: float) -> dict[str, float]:
    """Seconds per environment step of the raw kernel (with sensing), the array core and ``parallel_env``."""
    from lagav_env import batched_env, parallel_env
    from lagav_env.sensing import sense_neighbors
    from lagav_env.sim import run_steps
    from lagav_env.state import MODE_FORCE, Diagnostics, kernel_config

    rng = np.random.default_rng(N)
    env = parallel_env("random", N=N)
    env.reset(seed=0)
    params, state = env.scenario.params, env.scenario.initial_state()
    cfg, diag = kernel_config(params, mode=MODE_FORCE), Diagnostics(N)
    mu = np.array([a.mu for a in params.agents])
    K, n, substeps = env.K, env.n, env.substeps
    rel_pos, rel_vel, mask = np.empty((N, K, n)), np.empty((N, K, n)), np.empty((N, K))

    def kernel_step():
        diag.reset_window()
        u = rng.uniform(-1, 1, (N, n)) * mu[:, None]
        run_steps(params, state, env.dt / substeps, substeps, diag, cfg, u_ext=u)
        sense_neighbors(state.q, state.v, params.R, rel_pos, rel_vel, mask)

    core = batched_env("random", 1, N=N)
    core.reset(seed=0)

    def batch_step():
        core.step(rng.uniform(-1, 1, (1, N, n)))

    def env_step():
        if not env.agents:
            env.reset(seed=int(rng.integers(1 << 31)))
        env.step({a: rng.uniform(-1, 1, n) for a in env.agents})

    loops = {"kernel": kernel_step, "batch": batch_step, "env": env_step}
    return {name: _timed(step, repeats, block) for name, step in loops.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[12, 100, 1000, 5000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--block", type=float, default=1.0, help="seconds per timed block (at least one step)"
    )
    parser.add_argument("--all-pairs", action="store_true", help=argparse.SUPPRESS)  # the subprocess
    args = parser.parse_args(argv)
    if args.all_pairs:
        import lagav_env.neighbors as neighbors

        neighbors.CELL_LIST_MIN_N = (sys.maxsize,) * 3
        print(json.dumps(measure(args.sizes, args.repeats, args.block)))
        return 0
    cells = measure(args.sizes, args.repeats, args.block)
    with tempfile.TemporaryDirectory() as cache:
        cmd = [
            sys.executable,
            __file__,
            "--all-pairs",
            "--repeats",
            str(args.repeats),
            "--block",
            str(args.block),
        ]
        done = subprocess.run(
            [*cmd, "--sizes", *map(str, args.sizes)],
            env={**os.environ, "NUMBA_CACHE_DIR": cache},
            capture_output=True,
            text=True,
            check=True,
        )
    pairs = {int(k): v for k, v in json.loads(done.stdout.strip().splitlines()[-1]).items()}
    print("| N | loop | env-steps/s | agent-steps/s | all-pairs env-steps/s | cell list / all pairs |")
    print("|---:|---|---:|---:|---:|---:|")
    names = {"kernel": "kernel + sensing (floor)", "batch": "array core, B = 1", "env": "parallel_env"}
    for N in args.sizes:
        for loop, name in names.items():
            c, p = cells[N][loop], pairs[N][loop]
            print(f"| {N} | {name} | {1 / c:.1f} | {N / c:.3g} | {1 / p:.2f} | {p / c:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
