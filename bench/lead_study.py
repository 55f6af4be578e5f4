"""Where the set-point goes: the banked rule's lead, crowd lead, turn and keep_right on five tasks.

    python bench/lead_study.py                                    # the grid behind the defaults
    python bench/lead_study.py --lead 1.5 3 --crowd-lead 6 --turn 90 --keep-right 0.3 1 --out out/lead_study

Each (lead, crowd_lead, turn, keep_right) runs the certified law (the kernel, step 0.01 s) on:
Section VI certified (``lagav reproduce --variant certified``) for 400 s; ``circle`` N = 8 with
1 m jitter for 60 s, seeds 0-9 (the training task's episodes); ``circle`` N = 12 and N = 24 and
``random`` N = 20 (seeds 0-4) for 200 s. Columns: agents within 0.5 m of their goals at the end
(paper12: by 400 s, with the last arrival; circle8: also the episodes with every agent home), the
smallest pair distance over all runs, and the largest rise of ``W`` over ``W(0)``. Runs in
parallel over the cores; prints a Markdown table and writes ``study.json``.
"""

from __future__ import annotations

import argparse
import itertools
import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from lagav_env.reproduce import VARIANTS, arrival_times
from lagav_env.rollout import simulate
from lagav_env.scenarios import make_scenario

#: (label, preset, overrides, seeds, duration); "paper12" is the certified variant.
TASKS = (
    ("paper12 certified", "paper12", {}, (0,), 400.0),
    ("circle8 jitter, 60 s", "circle", {"N": 8, "jitter": 1.0}, tuple(range(10)), 60.0),
    ("circle12", "circle", {"N": 12}, (0,), 200.0),
    ("circle24", "circle", {"N": 24}, (0,), 200.0),
    ("random20", "random", {"N": 20}, tuple(range(5)), 200.0),
)
RULE = ("lead", "crowd_lead", "turn", "keep_right")


def run(job: tuple) -> dict:
    *values, label, name, overrides, seed, duration = job
    rule = dict(zip(RULE, values, strict=True))
    if name == "paper12":
        base = VARIANTS["certified"].scenario()
        scenario = replace(base, params=base.params.with_agents(**rule))
    else:
        scenario = make_scenario(name, np.random.default_rng(seed), **overrides, **rule)
    traj = simulate(scenario, duration, record_every=1.0)
    arrivals = [a for a in arrival_times(traj) if a is not None]
    d = traj.diagnostics
    return {
        **rule,
        "task": label,
        "seed": seed,
        "home": int(np.sum(traj.distance_to_goal(duration) <= 0.5)),
        "N": scenario.params.N,
        "last_arrival": max(arrivals) if len(arrivals) == scenario.params.N else None,
        "min_pair_distance": d.min_pair_distance,
        "max_w_rise": d.max_energy_excess,
    }


def table(rows: list[dict], grid: list[tuple[float, ...]]) -> str:
    head = "| lead | crowd lead | turn (deg) | keep_right | " + " | ".join(t[0] for t in TASKS)
    lines = [head + " | min pair (m) | max W rise |", "|" + "---|" * (6 + len(TASKS))]
    for values in grid:
        mine = [r for r in rows if tuple(r[k] for k in RULE) == values]
        cells = []
        for label, *_ in TASKS:
            group = [r for r in mine if r["task"] == label]
            cell = f"{sum(r['home'] for r in group)}/{sum(r['N'] for r in group)}"
            if label.startswith("paper12") and group[0]["last_arrival"] is not None:
                cell += f" (last {group[0]['last_arrival']:.0f} s)"
            if label.startswith("circle8"):
                cell += f" ({sum(r['home'] == r['N'] for r in group)}/{len(group)} episodes)"
            cells.append(cell)
        lines.append(
            "| " + " | ".join(f"{v:g}" for v in values) + " | "
            + " | ".join(cells)
            + f" | {min(r['min_pair_distance'] for r in mine):.2f}"
            + f" | {max(r['max_w_rise'] for r in mine):.1e} |"
        )  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--lead", type=float, nargs="+", default=[1.5, 2.0, 3.0])
    parser.add_argument("--crowd-lead", type=float, nargs="+", default=[6.0])
    parser.add_argument("--turn", type=float, nargs="+", default=[0.0, 90.0])
    parser.add_argument("--keep-right", type=float, nargs="+", default=[0.2, 0.3, 1.0])
    parser.add_argument("--out", default="out/lead_study")
    args = parser.parse_args(argv)
    grid = [
        g
        for g in itertools.product(args.lead, args.crowd_lead, args.turn, args.keep_right)
        if g[1] >= g[0] and (g[2] > 0 or g[3] == 1.0)  # without a turn its side does not matter
    ]
    jobs = [
        (*g, label, name, overrides, seed, duration)
        for g in grid
        for label, name, overrides, seeds, duration in TASKS
        for seed in seeds
    ]
    with ProcessPoolExecutor() as pool:
        rows = list(pool.map(run, jobs))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(table(rows, grid))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
