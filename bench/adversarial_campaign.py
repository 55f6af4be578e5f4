"""The adversarial campaign of the shields: every adversary against every shield on every case.

    python bench/adversarial_campaign.py --episodes 28 --out out/campaign

Cases: ``circle`` N = 12 and 24 (seeded jitter of 1 m, so that episodes differ), ``random`` N = 20,
``crossing`` N = 12, ``sphere3d`` N = 12, and ``circle`` N = 12 with mu = 1000; adversaries
``adv-nearest``, ``adv-centroid``, ``adv-random``; shields ``setpoint``, ``tank`` and ``additive``.
With 28 episodes per combination that is 1,008 episodes under the two certified shields (and 504
under ``additive``), each the preset's full length. The claim:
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=28, help="episodes per (case, shield, adversary)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="out/campaign")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report, all_rows, guaranteed, uncertified, bad = [], [], 0, 0, []
    for label, (scenario, overrides) in CASES.items():
        rows, episodes = evaluate(
            ADVERSARIES, SHIELDS, [scenario], args.episodes, args.seed, overrides, workers=args.workers
        )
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
        f"{guaranteed} certified episodes under setpoint/tank ({uncertified} uncertified, not counted): "
        f"{len(bad)} with a pair closer than r or ||u|| > mu"
    )
    print(verdict)
    (out / "campaign.md").write_text("# Adversarial campaign\n\n" + "\n\n".join(report) + f"\n\n{verdict}\n")
    write_csv(all_rows, out / "campaign.csv")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
