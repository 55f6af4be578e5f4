"""The certified analytic law (banked set-point rule) on every preset, for the README's table.

    python bench/banked_presets.py                 # every preset + circle N = 12, 24, random N = 20, 50
    python bench/banked_presets.py --seeds 5 --out out/banked_presets

Each case runs the kernel's law (``lagav_env.rollout.simulate``, the presets' step 0.01 s) for the
preset's episode (``max_cycles * dt``), seeded episodes ``0 .. seeds - 1`` for the random presets
and formation.
Columns: the fraction of agents within 0.5 m of their goals at the episode's end, the time at
which every agent was home (when it happened), the agents left out at the end, how many of them
are stuck (moved < 1 m over the last 50 s) and starved (stuck with a bank below 1 % of alpha),
episodes with a pair closer than r, the smallest
pair distance, and the largest rise of ``W = V + banks`` over ``W(0)`` against the certificate's
margin (``barrier - W(0)``). Runs in parallel over the cores; prints a Markdown table and writes
``presets.json``.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from lagav_env.certificate import certify
from lagav_env.rollout import simulate
from lagav_env.scenarios import PRESETS, make_scenario

#: (label, preset, overrides); paper12 runs its certified variant (lagav reproduce --variant certified).
CASES = (
    ("paper12 (certified variant)", "paper12", {}),
    ("circle N = 12", "circle", {"N": 12}),
    ("circle N = 24", "circle", {"N": 24}),
    ("random N = 20", "random", {"N": 20}),
    ("random N = 50", "random", {"N": 50}),
    ("crossing N = 12", "crossing", {}),
    ("formation N = 9", "formation", {}),
    ("sphere3d N = 12", "sphere3d", {}),
)
TOLERANCE = 0.5
#: An agent left out is stuck if it moved less than STUCK_DISTANCE (m) over the last STUCK_WINDOW (s),
#: and starved if, stuck, its bank holds less than EMPTY of its alpha.
STUCK_WINDOW, STUCK_DISTANCE, EMPTY = 50.0, 1.0, 0.01


def run(job: tuple[str, str, dict, int]) -> dict:
    label, name, overrides, seed = job
    if name == "paper12":
        from lagav_env.reproduce import VARIANTS

        scenario, duration = VARIANTS["certified"].scenario(), 400.0
    else:
        scenario = make_scenario(name, np.random.default_rng(seed), **overrides)
        env = PRESETS[name].env_defaults
        duration = env["max_cycles"] * env["dt"]
    cert = certify(scenario)
    traj = simulate(scenario, duration, record_every=0.5)
    home = np.linalg.norm(traj.q - traj.goals, axis=-1) <= TOLERANCE
    all_home = np.flatnonzero(home.all(axis=1))
    out = ~home[-1]
    earlier = np.searchsorted(traj.t, traj.t[-1] - STUCK_WINDOW)
    stuck = out & (np.linalg.norm(traj.q[-1] - traj.q[earlier], axis=-1) < STUCK_DISTANCE)
    starved = stuck & (traj.bank[-1] < EMPTY * scenario.params.column("alpha"))
    d = traj.diagnostics
    return {
        "case": label,
        "seed": seed,
        "duration": duration,
        "certified": cert.collision_free,
        "home": float(home[-1].mean()),
        "left_out": int(out.sum()),
        "stuck": int(stuck.sum()),
        "starved": int(starved.sum()),
        "all_home_time": float(traj.t[all_home[0]]) if all_home.size else None,
        "collision": d.min_pair_distance <= scenario.params.r,
        "min_pair_distance": d.min_pair_distance,
        "r": scenario.params.r,
        "max_w_rise": d.max_energy_excess,
        "margin": cert.sharp.margin,
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| case | episode (s) | certified | agents home | all home at (s) | left out / stuck / starved "
        "| collision episodes | min pair distance (m) | max rise of W / margin |",
        "|---|---:|---|---:|---|---:|---:|---:|---:|",
    ]
    for label, *_ in CASES:
        group = [r for r in rows if r["case"] == label]
        times = [r["all_home_time"] for r in group if r["all_home_time"] is not None]
        when = f"{np.median(times):.0f} (median of {len(times)}/{len(group)})" if times else "never"
        lines.append(
            f"| {label} | {group[0]['duration']:.0f} | {all(r['certified'] for r in group)} "
            f"| {100 * np.mean([r['home'] for r in group]):.0f} % | {when} "
            f"| {' / '.join(str(sum(r[k] for r in group)) for k in ('left_out', 'stuck', 'starved'))} "
            f"| {sum(r['collision'] for r in group)} / {len(group)} "
            f"| {min(r['min_pair_distance'] for r in group):.2f} (r = {group[0]['r']:g}) "
            f"| {max(r['max_w_rise'] for r in group):.1e} / {min(r['margin'] for r in group):.3f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="episodes of the random presets (3)")
    parser.add_argument("--out", default="out/banked_presets")
    args = parser.parse_args(argv)
    jobs = []
    for label, name, overrides in CASES:
        seeds = range(args.seeds) if name in ("random", "formation") else range(1)
        jobs += [(label, name, overrides, seed) for seed in seeds]
    with ProcessPoolExecutor() as pool:
        rows = list(pool.map(run, jobs))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "presets.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
