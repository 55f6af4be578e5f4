"""The fault table: what noisy, late and lossy sensing inside the shields does to the swarm.

    python bench/fault_table.py --out out/faults                  # the table of docs/faults.md (~20 min)
    python bench/fault_table.py --out out/faults --robust 1000    # + 1,000 episodes at the robust bound
    python bench/fault_table.py --out out/faults --quick          # 2 episodes per cell (smoke)

Each cell runs seeded episodes of the ``circle`` preset (N = 8, agents on a circle whose goals are
the antipodes, so every agent meets every other in the middle; 20 s episodes) and of the
``random`` preset (N = 8) with one sensing fault (:mod:`lagav_env.control.faults`) applied to what
the shield's pair terms read: bounded position noise (m), a delay (kernel steps of 0.01 s) or a
dropout probability. Rows: **the paper's law** (the set-point shield with every waypoint on the
agent's goal: the law (3) with the banked set-point rule), and the ``setpoint``, ``tank``, ``cbf``
and ``additive`` shields driven by the nearest-neighbour adversary (every agent rams its nearest
neighbour at full force), and the tank shield with the robust margin (``robust=True``,
``refill=0.9``, ``margin=0.05``: where the margin's reserve exceeds the budget, the tanks are left
empty and the episode is not certified). Per cell: the share of certified episodes, the
collision rate (episodes with a pair closer than r), the
smallest pair distance, and the largest rise of ``W`` above ``W(0)`` (``info["w_increase"]``; the
cbf shield tracks no energy). ``--robust K`` then runs K episodes of the tank shield with the
robust margin (:mod:`lagav_env.robust`) at the largest noise it certifies, and counts
certified episodes and collisions.

Outputs: ``faults.csv`` (one row per cell), ``faults.md`` (the tables), ``faults.png`` (the plot)
and, with ``--robust``, ``robust.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import lagav_env
from lagav_env.baselines.common import read_observations, to_action
from lagav_env.baselines.registry import make_policy
from lagav_env.control.faults import sensor_faults
from lagav_env.robust import fault_reserve
from lagav_env.saturation import saturate
from lagav_env.shield import CertificateWarning, shield

PRESETS = ("circle", "random")
NOISE = (0.0, 0.0024, 0.05, 0.2, 0.5, 1.0, 2.0, 4.0)
DELAY = (2, 5, 10, 20, 50, 100)
DROPOUT = (0.05, 0.2, 0.35, 0.5, 0.8, 0.95)
ROWS = (
    ("paper's law", "setpoint", "law"),
    ("setpoint", "setpoint", "adv-nearest"),
    ("tank", "tank", "adv-nearest"),
    ("tank, robust", "tank", "adv-nearest"),
    ("cbf", "cbf", "adv-nearest"),
    ("additive", "additive", "adv-nearest"),
)
MAX_CYCLES = 200
ROBUST_REFILL = 0.9
#: The robust tank shield's options: the margin's reserve needs a refill below 1 to stay finite.
ROBUST = {"robust": True, "refill": ROBUST_REFILL, "margin": 0.05}


def law_policy(env):
    """The paper's law under the set-point shield: every waypoint on the agent's goal."""

    def act(observations):
        goal = read_observations(env, observations)["goal"]  # q*_i - q_i
        return to_action(env, waypoint=saturate(goal, env.waypoint_range))

    return act


def episode(preset: str, mode: str, policy: str, sensing: dict, seed: int, **options) -> dict:
    """One seeded episode; returns its certificate, collision, smallest distance and rise of W."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)
        env = shield(
            lagav_env.parallel_env(preset, N=8, max_cycles=MAX_CYCLES), mode, sensing=sensing, **options
        )
        observations, infos = env.reset(seed=seed)
        act = law_policy(env) if policy == "law" else make_policy(policy, env, seed=seed)
        r = env.scenario.params.r
        nearest, rise = math.inf, 0.0 if mode != "cbf" else math.nan  # cbf tracks no energy
        while env.agents:
            observations, _, _, _, infos = env.step(act(observations))
            info = next(iter(infos.values()))
            nearest = min(nearest, min(i["min_distance"] for i in infos.values()))
            rise = max(rise, info.get("w_increase", math.nan))
    return {
        "certified": bool(env.certified),
        "collided": nearest <= r,
        "min_distance": nearest,
        "w_rise": rise,
    }


def faults() -> list[tuple[str, float, dict]]:
    cells = [("noise", s, {"noise": s}) for s in NOISE]
    cells += [("delay", k, {"delay": k}) for k in DELAY]
    return cells + [("dropout", p, {"dropout": p}) for p in DROPOUT]


def run_table(episodes: int, out: Path) -> list[dict]:
    rows = []
    for preset in PRESETS:
        for label, mode, policy in ROWS:
            for kind, level, sensing in faults():
                started = time.perf_counter()
                options = ROBUST if label.endswith("robust") else {}
                results = [
                    episode(preset, mode, policy, sensing, seed, **options) for seed in range(episodes)
                ]
                rises = [x["w_rise"] for x in results]
                row = {"preset": preset, "row": label, "fault": kind, "level": level, "episodes": episodes}
                row["certified"] = float(np.mean([x["certified"] for x in results]))
                row["collision_rate"] = float(np.mean([x["collided"] for x in results]))
                row["min_distance"] = float(min(x["min_distance"] for x in results))
                row["max_w_rise"] = math.nan if all(map(math.isnan, rises)) else float(np.nanmax(rises))
                rows.append(row)
                seconds = time.perf_counter() - started
                print(
                    f"{preset:7s} {label:12s} {kind:8s} {level:6g}: collisions {row['collision_rate']:.2f} "
                    f"min d {row['min_distance']:.3f} W rise {row['max_w_rise']:.4g} ({seconds:.1f} s)",
                    flush=True,
                )
    with open(out / "faults.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return rows


def markdown(rows: list[dict]) -> str:
    """Per preset and fault kind, rows x levels: collision rate / min distance / max W rise, with
    the certified share of the robust row's episodes."""
    lines = []
    for preset in PRESETS:
        r = lagav_env.parallel_env(preset, N=8).scenario.params.r
        for kind in ("noise", "delay", "dropout"):
            levels = sorted({x["level"] for x in rows if x["fault"] == kind})
            unit = {"noise": "m", "delay": "kernel steps of 0.01 s", "dropout": "probability"}[kind]
            title = f"**{preset}, {kind}** ({unit}; r = {r:g} m): collision rate / smallest pair distance (m)"
            header = "| | " + " | ".join(f"{v:g}" for v in levels) + " |"
            lines += [title + " / largest rise of W", "", header, "|---|" + "---|" * len(levels)]
            for label, _, _ in ROWS:
                cells = []
                for level in levels:
                    key = (preset, label, kind, level)
                    x = next(c for c in rows if (c["preset"], c["row"], c["fault"], c["level"]) == key)
                    rise = "-" if math.isnan(x["max_w_rise"]) else f"{x['max_w_rise']:.3g}"
                    cell = f"{x['collision_rate']:.2f} / {x['min_distance']:.2f} / {rise}"
                    cells.append(
                        cell + (f" ({x['certified']:.0%} cert.)" if label.endswith("robust") else "")
                    )
                lines.append(f"| {label} | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def summary(rows: list[dict]) -> str:
    """Per row and fault kind, over both presets: the largest level without a collision and the
    first level with one (``-``: none in the sweep)."""
    lines = ["| | noise (m): safe up to / first collision | delay (steps) | dropout |", "|---|---|---|---|"]
    for label, _, _ in ROWS:
        cells = []
        for kind in ("noise", "delay", "dropout"):
            mine = [x for x in rows if (x["row"], x["fault"]) == (label, kind)]
            levels = sorted({x["level"] for x in mine})
            hit = sorted({x["level"] for x in mine if x["collision_rate"] > 0})
            first = hit[0] if hit else None
            safe = [lv for lv in levels if first is None or lv < first]
            cells.append(f"{safe[-1]:g}" if safe else "-")
            cells[-1] += f" / {first:g}" if first is not None else " / -"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for key in ("level", "certified", "collision_rate", "min_distance", "max_w_rise"):
            row[key] = float(row[key])
    return rows


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    r = lagav_env.parallel_env("circle", N=8).scenario.params.r
    names = {
        "noise": "position noise bound (m)",
        "delay": "delay (kernel steps of 0.01 s)",
        "dropout": "dropout",
    }
    for ax, kind in zip(axes, names, strict=True):
        for label, _, _ in ROWS:
            cells = [x for x in rows if (x["preset"], x["fault"], x["row"]) == ("circle", kind, label)]
            levels, distances = zip(*sorted((x["level"], x["min_distance"]) for x in cells), strict=True)
            ax.plot(levels, distances, marker="o", label=label)
        ax.axhline(r, color="k", ls="--", lw=1, label="r")
        ax.set_xlabel(names[kind])
        ax.set_ylabel("smallest pair distance (m)")
        ax.set_ylim(bottom=0)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "circle, N = 8: smallest pair distance under sensing faults (adversary; the law goal-seeking)"
    )
    fig.savefig(path, dpi=110)


def robust_bound() -> float:
    """The largest noise (m, to 3 significant digits) whose robust margin fits the tank budget of
    the circle start (bisection on :func:`~lagav_env.robust.fault_reserve`)."""
    env = lagav_env.parallel_env("circle", N=8, max_cycles=MAX_CYCLES)
    env.reset(seed=0)
    params, dt, horizon = env.scenario.params, env.dt / env.substeps, MAX_CYCLES * env.dt
    budget = 0.5 * (0.5 * (params.R + params.h) - params.r)  # half of the barrier for the margin
    lo, hi = 0.0, params.r
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        fits = fault_reserve(params, sensor_faults(noise=mid), dt, ROBUST_REFILL, horizon) < budget
        lo, hi = (mid, hi) if fits else (lo, mid)
    return float(f"{lo:.3g}")


def run_robust(count: int, out: Path) -> str:
    sigma = robust_bound()
    rows = []
    for seed in range(count):
        preset = PRESETS[seed % 2]
        policy = ("adv-nearest", "adv-centroid", "adv-random")[seed % 3]
        x = episode(preset, "tank", policy, {"noise": sigma}, seed, **ROBUST)
        rows.append({"seed": seed, "preset": preset, "policy": policy, **x})
    with open(out / "robust.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    certified = [x for x in rows if x["certified"]]
    collided = sum(x["collided"] for x in certified)
    nearest = min(x["min_distance"] for x in rows)
    return (
        f"robust tank (refill {ROBUST_REFILL}, margin 0.05), noise bound {sigma:g} m: {len(rows)} episodes, "
        f"{len(certified)} certified, {collided} collisions among them, smallest pair distance "
        f"{nearest:.3f} m, largest W rise {max(x['w_rise'] for x in rows):.3g}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("out/faults"))
    parser.add_argument("--episodes", type=int, default=6, help="seeded episodes per cell (default 6)")
    parser.add_argument("--quick", action="store_true", help="2 episodes per cell")
    parser.add_argument("--robust", type=int, default=0, metavar="K", help="K episodes at the robust bound")
    parser.add_argument("--skip-table", action="store_true", help="only the robust episodes")
    parser.add_argument("--from-csv", action="store_true", help="redraw the tables and plot from faults.csv")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.skip_table:
        if args.from_csv:
            rows = read_rows(args.out / "faults.csv")
        else:
            rows = run_table(2 if args.quick else args.episodes, args.out)
        text = summary(rows) + "\n\n" + markdown(rows)
        (args.out / "faults.md").write_text(text)
        plot(rows, args.out / "faults.png")
        print(text)
    if args.robust:
        print(run_robust(args.robust, args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
