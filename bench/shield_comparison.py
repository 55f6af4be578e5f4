"""The field's standard safety filter beside the package's shields: cbf against setpoint, tank, additive.

    python bench/shield_comparison.py --episodes 3 --max-cycles 300 --out out/shield_comparison
    python bench/shield_comparison.py --case "circle N=12" --policy adv-centroid --episodes 10

Cases: ``circle`` N = 8, 12 and 24 (N = 12 and 24 with 1 m of seeded jitter), ``random`` N = 20
and ``crossing`` N = 12; policies ``naive`` and the adversaries ``adv-nearest``,
``adv-centroid``, ``adv-random``; shields ``setpoint``, ``tank``, ``cbf`` (its default gain
gamma = 1e-3), ``cbf`` with the reference's gamma = 1 (``--cbf-gamma`` changes it) and
``additive``.

Every row is one :func:`lagav_env.baselines.evaluate.evaluate` call, run in this process
(``workers=1``) and timed: "wall ms / env step" is its wall time over its environment steps,
policy, resets and the environments' construction included. Its columns: success rate,
collision episodes, the smallest pair distance, the certified share, the intervention (the mean
of ``info["shield_delta"]``, in the shield's own unit: metres of set-point held back for
``setpoint``, ``(1 - s) ||u^L|| / mu`` for ``tank``, ``||u - u^L|| / mu`` for ``cbf`` and
``additive``), and for ``cbf`` the share of agent kernel steps whose QP was infeasible and the
collision agent-steps that no infeasible QP announced (0 is the claim the filter can honestly
make). Nothing is asserted: a table of what happens.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from lagav_env.baselines.evaluate import evaluate

CASES = {
    "circle N=8": ("circle", {"N": 8}),
    "circle N=12": ("circle", {"N": 12, "jitter": 1.0}),
    "circle N=24": ("circle", {"N": 24, "jitter": 1.0}),
    "random N=20": ("random", {"N": 20}),
    "crossing N=12": ("crossing", {"N": 12}),
}
POLICIES = ["naive", "adv-nearest", "adv-centroid", "adv-random"]
#: Row label -> (shield mode, its options); "cbf-reference" takes ``--cbf-gamma``.
SHIELDS = {
    "setpoint": ("setpoint", {}),
    "tank": ("tank", {}),
    "cbf": ("cbf", {}),
    "cbf-reference": ("cbf", None),
    "additive": ("additive", {}),
}


def run_row(
    case: str, shield: str, policy: str, episodes: int, seed: int, max_cycles: int, gamma: float
) -> dict:
    scenario, overrides = CASES[case]
    mode, options = SHIELDS[shield]
    options = {"cbf_gamma": gamma} if options is None else options
    start = time.perf_counter()
    rows, eps = evaluate([policy], [mode], [scenario], episodes, seed, overrides, max_cycles,
                         workers=1, progress=False, shield_options=options)  # fmt: skip
    wall = time.perf_counter() - start
    label = f"cbf (gamma {gamma:g})" if shield == "cbf-reference" else shield
    return {**rows[0], "label": label, "ms_per_step": 1e3 * wall / sum(e["steps"] for e in eps)}


def fmt(value, spec: str = ".3g") -> str:
    if value is None:
        return "—"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return format(value, spec)


def table(rows: list[dict]) -> str:
    head = ("| case | shield | policy | episodes | success | collision episodes | min distance (m) | "
            "infeasible QPs | unannounced collision agent-steps | intervention | certified | "
            "wall ms / env step |")  # fmt: skip
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['label']} | {r['policy']} | {r['episodes']} "
            f"| {fmt(r['success_rate'], '.2f')} "
            f"| {r['collision_episodes']} | {fmt(r['min_distance'])} | {fmt(r['infeasible_rate'], '.2%')} "
            f"| {fmt(r['silent_collisions'], 'd')} | {fmt(r['intervention'])} | {fmt(r['certified'], '.2f')} "
            f"| {fmt(r['ms_per_step'], '.2f')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=3, help="episodes per row")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-cycles", type=int, default=300, help="episode length in env steps")
    parser.add_argument("--case", action="append", choices=sorted(CASES), help="default: all")
    parser.add_argument("--policy", action="append", choices=POLICIES, help="default: all")
    parser.add_argument("--shield", action="append", choices=list(SHIELDS), help="default: all")
    parser.add_argument("--cbf-gamma", type=float, default=1.0, help="gain of the 'cbf-reference' rows")
    parser.add_argument("--out", default=None, help="folder for shield_comparison.md (default: print only)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    for shield in args.shield or SHIELDS:  # warm-up, untimed: numba compiles or loads the kernel
        run_row("circle N=8", shield, "naive", 1, 0, 2, args.cbf_gamma)
    rows = []
    for case in args.case or CASES:
        for shield in args.shield or SHIELDS:
            for policy in args.policy or POLICIES:
                row = run_row(case, shield, policy, args.episodes, args.seed, args.max_cycles, args.cbf_gamma)
                rows.append({**row, "case": case})
                print(table(rows[-1:]).splitlines()[-1], flush=True)
    text = (
        f"{args.episodes} episodes per row (seeds {args.seed}..{args.seed + args.episodes - 1}), "
        f"max_cycles {args.max_cycles}; r = {rows[0]['r']} m; intervention in the shield's own unit\n\n"
        + table(rows)
        + f"\n\nwall time {time.perf_counter() - start:.0f} s\n"
    )
    print("\n" + text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "shield_comparison.md").write_text("# Shield comparison\n\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
