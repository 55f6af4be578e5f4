"""Steps per second against swarm size, in three shells: the compiled work alone, the array core and the
PettingZoo API; the cell list against the all-pairs loops.

    python bench/scaling.py                         # N = 12, 100, 1000, 5000
    python bench/scaling.py --sizes 100 1000 --repeats 5

One swarm of the ``random`` preset at its density (box side ``max(30, 1.6 R sqrt(N))``), the
default 0.1 s environment step in its kernel substeps, random actions. Three loops: the compiled
work alone (the floor: ``run_steps`` in ``MODE_FORCE``, then the array core's own observation pass
``observe_swarms`` into one reused buffer, on the same threads; no action checks, rewards or info
arrays), the array core (:func:`lagav_env.batched_env` with one swarm: checked actions in,
observations, rewards and info arrays out) and the PettingZoo ``parallel_env`` step (no shield:
the same episode with per-agent dicts). The three loops run round-robin: after a warm-up step
each, ``--repeats`` rounds of one timed block per loop (each at least ``--block`` seconds), so
that a slow spell of the shared machine falls on all three alike. Each figure is the median over
the rounds, with the min-max spread; the paired ratios are per round, the array core's rate over
the floor's and ``parallel_env``'s over the array core's (what the per-agent dicts leave of it),
as the median and spread over the rounds. The all-pairs figures come from a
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


def _block(step, block: float) -> float:
    """Seconds per call of ``step`` over one block of at least ``block`` seconds (one call at least)."""
    calls, start = 0, time.perf_counter()
    while True:
        step()
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= block:
            return elapsed / calls


def _timed_round_robin(loops: dict, repeats: int, block: float) -> dict[str, list[float]]:
    """Seconds per call of each of ``loops`` (name -> step), one warm-up call each, then ``repeats``
    rounds of one block per loop: a slow spell of the machine falls on every loop alike."""
    for step in loops.values():
        step()
    per_call: dict[str, list[float]] = {name: [] for name in loops}
    for _ in range(repeats):
        for name, step in loops.items():
            per_call[name].append(_block(step, block))
    return per_call


def measure(sizes: list[int], repeats: int, block: float) -> dict[int, dict[str, list[float]]]:
    """Seconds per environment step of each round: ``{N: {"kernel": [s, ...], "batch": [...],
    "env": [...]}}``."""
    import lagav_env.scenarios as scenarios

    scenarios._sample_separated = _lattice_sampler  # see the module docstring
    out = {}
    for N in sizes:
        out[N] = _measure_size(N, repeats, block)
        medians = {loop: statistics.median(t) for loop, t in out[N].items()}
        print(f"# N = {N}, median s per step: {json.dumps(medians)}", file=sys.stderr, flush=True)
    return out


def _measure_size(N: int, repeats: int, block: float) -> dict[str, list[float]]:
    """Seconds per environment step, round by round, of the compiled work alone (kernel and
    observations), the array core and ``parallel_env``."""
    from lagav_env import batched_env, parallel_env
    from lagav_env.sensing import BASE_FIELDS, base_layout, observe_swarms
    from lagav_env.sim import agent_threads, run_steps
    from lagav_env.state import MODE_FORCE, Diagnostics, kernel_config

    rng = np.random.default_rng(N)
    env = parallel_env("random", N=N)
    env.reset(seed=0)
    params, state = env.scenario.params, env.scenario.initial_state()
    cfg, diag = kernel_config(params, mode=MODE_FORCE), Diagnostics(N)
    mu = np.array([a.mu for a in params.agents])
    K, n, substeps = env.K, env.n, env.substeps
    layout, goals = base_layout(n, K), env.scenario.goals[None].copy()
    obs, in_range = np.empty((1, N, layout.size), dtype=np.float32), np.empty((1, N), dtype=np.int64)
    one_swarm, starts, threads = np.zeros(1, dtype=np.int64), layout.starts(BASE_FIELDS), agent_threads(N, n)

    def kernel_step():
        diag.reset_window()
        u = rng.uniform(-1, 1, (N, n)) * mu[:, None]
        run_steps(params, state, env.dt / substeps, substeps, diag, cfg, u_ext=u)
        observe_swarms(
            goals, state.q[None], state.v[None], params.R, K, one_swarm, starts, obs, in_range, threads
        )

    core = batched_env("random", 1, N=N)
    core.reset(seed=0)

    def batch_step():
        core.step(rng.uniform(-1, 1, (1, N, n)))

    def env_step():
        if not env.agents:
            env.reset(seed=int(rng.integers(1 << 31)))
        env.step({a: rng.uniform(-1, 1, n) for a in env.agents})

    loops = {"kernel": kernel_step, "batch": batch_step, "env": env_step}
    return _timed_round_robin(loops, repeats, block)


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
    print(
        "| N | loop | env-steps/s (median) | min-max | agent-steps/s | paired ratio | "
        "all-pairs env-steps/s | cell list / all pairs |"
    )
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    names = {"kernel": "kernel + observations (floor)", "batch": "array core, B = 1", "env": "parallel_env"}
    against = {"batch": "kernel", "env": "batch"}  # each shell's rate over the one below it
    for N in args.sizes:
        for loop, name in names.items():
            c, p = statistics.median(cells[N][loop]), statistics.median(pairs[N][loop])
            fastest, slowest = 1 / min(cells[N][loop]), 1 / max(cells[N][loop])
            ratio = ""
            if loop in against:  # per round: this loop's rate / the rate of the loop below it
                rounds = [b / a for a, b in zip(cells[N][loop], cells[N][against[loop]], strict=True)]
                spread = f"{min(rounds):.2f}-{max(rounds):.2f}"
                ratio = f"{statistics.median(rounds):.2f} ({spread}) of {against[loop]}"
            print(
                f"| {N} | {name} | {1 / c:.1f} | {slowest:.1f}-{fastest:.1f} | {N / c:.3g} | {ratio} | "
                f"{1 / p:.2f} | {p / c:.1f} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
