"""The adversarial campaign of the shields: every adversary against every shield on every case.

    python bench/adversarial_campaign.py --episodes 28 --out out/campaign
    python bench/adversarial_campaign.py --shield setpoint --episodes 56 --max-cycles 600  # 1,008

Cases: ``circle`` N = 12 and 24 (seeded jitter of 1 m, so that episodes differ), ``random`` N = 20,
``crossing`` N = 12, ``sphere3d`` N = 12, and ``circle`` N = 12 with mu = 1000; adversaries
``adv-nearest``, ``adv-centroid``, ``adv-random``; shields ``setpoint``, ``tank`` and ``additive``.
With 28 episodes per combination that is 1,008 episodes under the two certified shields (and 504
under ``additive``), each the preset's full length unless ``--max-cycles`` cuts it. ``--shield``
(repeatable) runs only the shields named. The claim:
in every certified episode under ``setpoint`` and ``tank`` no pair comes closer than r and
``||u_i|| <= mu_i`` at every kernel step (``min_distance`` and ``max_control_ratio`` are extremes
over the kernel steps). Prints the table of :mod:`lagav_env.baselines.evaluate` per case and a
verdict, and writes them to ``--out``; exits 1 if a certified episode violates the claim.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lagav_env.baselines.evaluate import evaluate, markdown_table, write_csv

CASES = {
    "circle N=12": ("circle", {"N": 12, "jitter": 1.0}),
    "circle N=24": ("circle", {"N": 24, "jitter": 1.0}),
    "random N=20": ("random", {"N": 20}),
    "crossing N=12": ("crossing", {"N": 12}),
    "sphere3d N=12": ("sphere3d", {"N": 12}),
    # actuation to spare (mu = 1000 N for 1 kg): large forces, where a careless discrete tank leaks
    "circle N=12, mu=1000": ("circle", {"N": 12, "jitter": 1.0, "mu": 1000.0, "kappa": 1.0}),
}
ADVERSARIES = ["adv-nearest", "adv-centroid", "adv-random"]
SHIELDS = ["setpoint", "tank", "additive"]
GUARANTEED = {"setpoint", "tank"}


def violations(episodes: list[dict], r: float) -> list[dict]:
    """The certified episodes under a guaranteed shield where a pair reached r or ||u|| exceeded mu."""
    return [
        e
        for e in episodes
        if e["shield"] in GUARANTEED
        and e["certified"]
        and (e["min_distance"] <= r or e["max_control_ratio"] > 1.0 + 1e-12)
    ]


def max_w(rows: list[dict], shield: str) -> str:
    """The largest ``W(t) - W(0)`` over the rows of ``shield`` ("-" if none ran)."""
    values = [row["max_w_increase"] for row in rows if row["shield"] == shield and row["episodes"]]
    return f"{max(values):.3g}" if values else "-"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=28, help="episodes per (case, shield, adversary)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--shield", action="append", choices=SHIELDS, help="shields to run (default: all)")
    parser.add_argument("--max-cycles", type=int, default=None, help="episode length (default: the preset's)")
    parser.add_argument("--out", default="out/campaign")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report, all_rows, guaranteed, uncertified, bad = [], [], 0, 0, []
    for label, (scenario, overrides) in CASES.items():
        rows, episodes = evaluate(
            ADVERSARIES, args.shield or SHIELDS, [scenario], args.episodes, args.seed, overrides,
            max_cycles=args.max_cycles, workers=args.workers,
        )  # fmt: skip
        r = rows[0]["r"]
        shielded = [e for e in episodes if e["shield"] in GUARANTEED]
        guaranteed += sum(bool(e["certified"]) for e in shielded)
        uncertified += sum(not e["certified"] for e in shielded)
        bad += violations(episodes, r)
        for row in rows:
            row["case"] = label
        all_rows += rows
        report.append(f"## {label}\n\n{markdown_table(rows)}")
        print(report[-1], flush=True)
    verdict = (
        f"{guaranteed} certified episodes under {'/'.join(sorted(GUARANTEED & set(args.shield or SHIELDS)))} "
        f"({uncertified} uncertified, not counted): {len(bad)} with a pair closer than r or ||u|| > mu; "
        f"largest W(t) - W(0) under set-point {max_w(all_rows, 'setpoint')}, tank {max_w(all_rows, 'tank')}"
    )
    print(verdict)
    (out / "campaign.md").write_text("# Adversarial campaign\n\n" + "\n\n".join(report) + f"\n\n{verdict}\n")
    write_csv(all_rows, out / "campaign.csv")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
