"""Step-size study of the Section VI example: each step and method against a 10x smaller step.

    python bench/step_study.py                       # imex and explicit, dt = 0.01 and 0.001
    python bench/step_study.py --dts 0.02 0.01 0.005 0.001 --duration 20000 --out out/step_study

Runs in parallel over the cores. Prints a Markdown table and writes ``study.json``.
Columns: the smallest pair distance (and when), the largest one-step increase of V, V at the
end, how many agents end more than 1 m from their goals, and, against the smallest step of the
same method, how long the trajectories agree (every agent within 0.1 m) and the largest
difference in V(t) over that stretch.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from lagav_env import paper
from lagav_env.rollout import simulate
from lagav_env.state import METHODS


def run(job: tuple[str, float, float]) -> dict:
    method, dt, duration = job
    start = time.perf_counter()
    traj = simulate(paper.section_vi(), duration, dt=dt, record_every=1.0, method=method)
    final = np.linalg.norm(traj.q[-1] - traj.goals[-1], axis=1)
    d = traj.diagnostics
    return {
        "method": method,
        "dt": dt,
        "wall_seconds": time.perf_counter() - start,
        "min_pair_distance": d.min_pair_distance,
        "min_pair_distance_time": d.min_pair_distance_time,
        "max_lyapunov_increase": d.max_lyapunov_increase,
        "V0": float(traj.V[0]),
        "V_final": float(traj.V[-1]),
        "final_distance": final.tolist(),
        "stuck": int(np.sum(final > 1.0)),
        "V": traj.V.tolist(),
        "q": traj.q.tolist(),
    }


def main() -> None:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=raw)
    parser.add_argument("--dts", type=float, nargs="+", default=[0.01, 0.001])
    parser.add_argument("--methods", nargs="+", default=sorted(METHODS), choices=sorted(METHODS))
    parser.add_argument("--duration", type=float, default=paper.DURATION)
    parser.add_argument("--out", default="out/step_study")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(m, dt, args.duration) for m in args.methods for dt in sorted(args.dts, reverse=True)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    rows = [
        "| method | dt (s) | min pair distance (m) at t (s) | max increase of V | V(end) | agents > 1 m "
        "from goal | agrees with finest until (s) | max diff. of V(t) until then | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for method in args.methods:
        mine = [r for r in results if r["method"] == method]
        ref = min(mine, key=lambda r: r["dt"])
        for r in mine:
            gap = np.linalg.norm(np.array(r["q"]) - np.array(ref["q"]), axis=-1).max(axis=-1)
            apart = np.flatnonzero(gap > 0.1)
            until = len(gap) if apart.size == 0 else int(apart[0])
            dq = float(until)  # samples are 1 s apart
            dV = np.abs(np.array(r["V"][:until]) - np.array(ref["V"][:until])).max()
            rows.append(
                f"| {method} | {r['dt']:g} | {r['min_pair_distance']:.3f} at "
                f"{r['min_pair_distance_time']:.0f} | {r['max_lyapunov_increase']:.2e} | {r['V_final']:.3f} "
                f"| {r['stuck']} | {dq:.0f} | {dV:.2e} | {r['wall_seconds']:.0f} |"
            )
    table = "\n".join(rows)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    slim = [{k: v for k, v in r.items() if k not in ("V", "q")} for r in results]
    (out / "study.json").write_text(json.dumps({"table": table, "runs": slim}, indent=2) + "\n")


if __name__ == "__main__":
    main()
