"""Environment steps per second of ``lagav_env`` beside MPE2's ``simple_spread``, in the same run.

MPE2 is not a dependency of ``lagav_env``: it lives in the benchmark's own environment only.
Create that environment once (torch and the package's extras are not needed)::

    python -m venv /tmp/bench-venv
    . /tmp/bench-venv/bin/activate
    pip install -e /path/to/lagav_env -r bench/requirements-bench.txt    # i.e. mpe2 from PyPI

(``pip install /path/to/lagav_env`` works as well, if an editable install is unwanted.) Then::

    python bench/bench_env.py                       # 5 repeats of 2,000 steps, N = 12 50 200
    python bench/bench_env.py --repeats 7 --steps 5000 --sizes 12 --out out/bench_env.md
    python bench/bench_env.py --profile             # cProfile of the lagav N = 12 loops as well

Without MPE2 the lagav rows are still measured, and the baseline is skipped with a message.

What is timed, for every row alike: ``steps`` calls of ``env.step`` with the policy's call
before each one, and a ``reset`` (plus the policy's reset) whenever the episode ends, so each
environment pays for its own resets at its own episode length. Construction, the first reset of a
repeat and a warm-up (numba compiles or loads its cache on the first call) are not timed.

* ``lagav circle``: ``lagav_env.parallel_env("circle", N=N)`` at its defaults, one environment
  step = 0.1 s = 10 kernel steps of 0.01 s, episodes of the preset's ``max_cycles`` (2,000).
  For N = 50 and 200 the preset grows the circle's radius by itself.
* ``mpe2 simple_spread``: ``simple_spread_v3.parallel_env(N=N, max_cycles=25,
  continuous_actions=True)``, the other arguments (``local_ratio`` ...) at their defaults; one
  step = one physics step of 0.1 s; episodes of 25 steps (MPE's usual length, ``--mpe-max-cycles``).
* ``random`` policy: one draw per step for all agents at once from the action spaces' bounds with a
  seeded ``numpy`` generator, split into the action dict. Its cost is inside the timed loop for
  every environment alike (a few microseconds per step at N = 12).
* ``analytic`` policy: ``lagav_env.baselines.AnalyticPolicy`` (the paper's controller on the
  observations), its own cost inside the loop too.

Repeats run round-robin (repeat 1 of every row, then repeat 2, ...), so that a slow spell of the
machine falls on all rows alike. The table gives the median steps/s over the repeats, the
min-max spread, and the ratio of medians to MPE2 ``simple_spread`` (N = 12, random) measured in the
same run; absolute numbers depend on the machine, the ratios much less. The project's target,
lagav circle at least 10x MPE2 at N = 12, is reported, never asserted.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import shlex
import statistics
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from _report import publish, target_line, versions

import lagav_env
from lagav_env.baselines import AnalyticPolicy

#: The baseline row: MPE2 simple_spread at this N with random actions.
BASELINE_N = 12
#: The target: lagav circle at N = 12 at least this many times MPE2's steps/s.
TARGET_RATIO = 10.0
#: The distributions whose versions the report gives.
VERSIONS = ("lagav_env", "mpe2", "pettingzoo", "gymnasium", "numpy", "numba")

Policy = Callable[[Mapping[str, Any]], dict[str, Any]]


class RandomPolicy:
    """Uniform actions inside every agent's action space, drawn once per step for all agents."""

    def __init__(self, env: Any, seed: int):
        self.agents = list(env.possible_agents)
        spaces = [env.action_space(a) for a in self.agents]
        self.low = np.stack([s.low for s in spaces]).astype(np.float64)
        self.high = np.stack([s.high for s in spaces]).astype(np.float64)
        self.dtype = spaces[0].dtype
        self.rng = np.random.default_rng(seed)

    def reset(self, observations: Mapping[str, Any]) -> None:
        del observations

    def __call__(self, observations: Mapping[str, Any]) -> dict[str, Any]:
        draw = self.rng.uniform(self.low, self.high).astype(self.dtype)
        return {a: draw[i] for i, a in enumerate(self.agents) if a in observations}


@dataclass
class Case:
    """One table row: how to build the environment and its policy, and the rates measured."""

    env_name: str
    N: int
    policy_name: str
    make_env: Callable[[], Any]
    make_policy: Callable[[Any, int], Any]
    episode_of: Callable[[Any], int]
    rates: list[float] = field(default_factory=list)
    episode: int = 0
    resets: list[int] = field(default_factory=list)
    env: Any = None
    policy: Any = None

    @property
    def label(self) -> str:
        return f"{self.env_name} N={self.N} {self.policy_name}"

    def setup(self, seed: int) -> None:
        self.env = self.make_env()
        self.policy = self.make_policy(self.env, seed)
        self.episode = self.episode_of(self.env)


def run_steps(env: Any, policy: Any, steps: int, seed: int) -> tuple[float, int]:
    """Steps/s over ``steps`` policy calls and environment steps, resetting when an episode ends.

    The first reset is not timed; later resets (and the policy's) are. Returns the rate and the
    number of timed resets.
    """
    observations, _ = env.reset(seed=seed)
    policy.reset(observations)
    resets = 0
    start = time.perf_counter()
    for _ in range(steps):
        observations, _, _, _, _ = env.step(policy(observations))
        if not env.agents:
            observations, _ = env.reset()
            policy.reset(observations)
            resets += 1
    elapsed = time.perf_counter() - start
    return steps / elapsed, resets


def random_policy(env: Any, seed: int) -> RandomPolicy:
    return RandomPolicy(env, seed)


def analytic_policy(env: Any, seed: int) -> AnalyticPolicy:
    del seed  # deterministic
    return AnalyticPolicy(env)


def lagav_episode(env: Any) -> int:
    return env.max_cycles


def lagav_cases(sizes: list[int]) -> list[Case]:
    cases = []
    for N in sizes:

        def make(N: int = N) -> Any:
            return lagav_env.parallel_env("circle", N=N)

        cases.append(Case("lagav circle", N, "random", make, random_policy, lagav_episode))
        cases.append(Case("lagav circle", N, "analytic", make, analytic_policy, lagav_episode))
    return cases


def mpe2_cases(sizes: list[int], max_cycles: int) -> tuple[list[Case], str | None]:
    """MPE2 rows, or none and the reason when MPE2 is not installed."""
    try:
        from mpe2 import simple_spread_v3
    except ImportError as err:
        return [], (
            f"MPE2 is not installed ({err}); the simple_spread baseline is skipped and no ratios are "
            "given. Install it in the benchmark's environment: pip install mpe2 "
            "(see this script's docstring)."
        )
    cases = []
    for N in sizes:

        def make(N: int = N) -> Any:
            return simple_spread_v3.parallel_env(N=N, max_cycles=max_cycles, continuous_actions=True)

        cases.append(Case("mpe2 simple_spread", N, "random", make, random_policy, lambda env: max_cycles))
    return cases, None


def measure(cases: list[Case], repeats: int, steps: int, warmup: int, seed: int) -> None:
    for case in cases:
        case.setup(seed)
        run_steps(case.env, case.policy, warmup, seed)  # numba compiles / loads; caches warm up
        print(f"warmed up: {case.label}", file=sys.stderr)
    for r in range(repeats):
        for case in cases:
            rate, resets = run_steps(case.env, case.policy, steps, seed + 1 + r)
            case.rates.append(rate)
            case.resets.append(resets)
        summary = ", ".join(f"{c.label}: {c.rates[-1]:,.0f}" for c in cases)
        print(f"repeat {r + 1}/{repeats} (steps/s): {summary}", file=sys.stderr)


def baseline_of(cases: list[Case]) -> Case | None:
    for case in cases:
        if case.env_name.startswith("mpe2") and case.N == BASELINE_N and case.policy_name == "random":
            return case
    return None


def table(cases: list[Case], baseline: Case | None) -> str:
    base = statistics.median(baseline.rates) if baseline else None
    lines = [
        "| env | N | policy | median steps/s | min-max | ratio to MPE2 simple_spread "
        f"(N={BASELINE_N}, random) |",
        "|---|---:|---|---:|---:|---:|",
    ]
    for case in cases:
        median = statistics.median(case.rates)
        ratio = f"{median / base:.1f}x" if base else "n/a"
        spread = f"{min(case.rates):,.0f}-{max(case.rates):,.0f}"
        row = (case.env_name, str(case.N), case.policy_name, f"{median:,.0f}", spread, ratio)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def verdict(cases: list[Case], baseline: Case | None) -> list[str]:
    """The target line per lagav N = 12 row, with the spread of the paired per-repeat ratios."""
    if baseline is None:
        return [f"Target (lagav >= {TARGET_RATIO:g}x MPE2 at N = {BASELINE_N}): not checked, MPE2 missing."]
    return [
        target_line(case.label, case.rates, baseline.rates, TARGET_RATIO, 1)
        for case in cases
        if case.env_name.startswith("lagav") and case.N == BASELINE_N
    ]


def report(cases: list[Case], args: argparse.Namespace, skipped: str | None) -> str:
    baseline = baseline_of(cases)
    episodes = sorted({(c.env_name, c.N, c.episode) for c in cases})
    lines = [
        "# Environment steps per second",
        "",
        f"`{shlex.join(['python', 'bench/bench_env.py', *sys.argv[1:]])}`: {args.repeats} repeats "
        f"(round-robin) of "
        f"{args.steps:,} steps per row after {args.warmup:,} warm-up steps; median and min-max over the "
        "repeats; ratios of medians against the MPE2 row of the same run.",
        "",
        table(cases, baseline),
        "",
        *verdict(cases, baseline),
        "",
        "Episode lengths (resets are timed): "
        + "; ".join(f"{env} N={N}: {ep} steps" for env, N, ep in episodes)
        + ". The random policy's sampling (one draw per step for all agents) is inside every loop alike.",
        "",
        f"{versions(VERSIONS)}.",
    ]
    if skipped:
        lines += ["", f"Skipped: {skipped}"]
    return "\n".join(lines) + "\n"


def profile(steps: int, seed: int, top: int) -> str:
    """cProfile of the lagav circle N = 12 loops: the functions with the most own time."""
    out = []
    for case in lagav_cases([BASELINE_N]):
        case.setup(seed)
        run_steps(case.env, case.policy, 200, seed)
        profiler = cProfile.Profile()
        profiler.enable()
        run_steps(case.env, case.policy, steps, seed)
        profiler.disable()
        stream = io.StringIO()
        stats = pstats.Stats(profiler, stream=stream)
        total = stats.total_tt
        rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
        out += [f"## cProfile: {case.label}, {steps:,} steps, {total:.2f} s under the profiler", ""]
        out += ["| own time % | cumulative % | calls | function |", "|---:|---:|---:|---|"]
        for (filename, line, name), (_, ncalls, tottime, cumtime, _) in rows:
            where = f"{Path(filename).name}:{line}" if line else filename
            out.append(f"| {100 * tottime / total:.1f} | {100 * cumtime / total:.1f} | {ncalls:,} | "
                       f"`{name}` ({where}) |")  # fmt: skip
        out.append("")
    return "\n".join(out)


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per row (default 5)")
    parser.add_argument("--steps", type=int, default=2000, help="env steps per repeat (default 2000)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[12, 50, 200], help="lagav N (12 50 200)")
    parser.add_argument(
        "--mpe-sizes", type=int, nargs="+", default=[BASELINE_N], help="MPE2 N (12 is always included)"
    )
    parser.add_argument("--mpe-max-cycles", type=int, default=25, help="MPE2 episode length (default 25)")
    parser.add_argument("--warmup", type=int, default=200, help="untimed steps per row first (default 200)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/bench_env.md", help="Markdown report (out/bench_env.md)")
    parser.add_argument("--profile", action="store_true", help="also cProfile the lagav N = 12 loops")
    args = parser.parse_args()
    if args.repeats < 1 or args.steps < 1 or args.warmup < 1:
        parser.error("--repeats, --steps and --warmup must be positive")

    mpe_sizes = sorted({BASELINE_N, *args.mpe_sizes})
    baseline_cases, skipped = mpe2_cases(mpe_sizes, args.mpe_max_cycles)
    if skipped:
        print(f"NOTE: {skipped}", file=sys.stderr)
    cases = baseline_cases + lagav_cases(args.sizes)
    measure(cases, args.repeats, args.steps, args.warmup, args.seed)
    text = report(cases, args, skipped)
    if args.profile:
        text += "\n" + profile(args.steps, args.seed, top=20)
    publish(text, args.out)


if __name__ == "__main__":
    main()
