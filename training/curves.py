"""Learning curves of training runs, from their TensorBoard logs.

    python -m lagav_env.training.curves runs/circle8_tank runs/circle8_setpoint runs/circle8_unshielded

writes ``out/learning_curves.png`` (``--out`` for another file; its folder is created).

One line per run (labelled by its folder name) in three panels against agent-steps: the mean
episode return per agent (``rollout/ep_rew_mean``), the share of episodes that ended with every
agent at its goal and the share with a collision (``safety/success_rate``,
``safety/episode_collision_rate``: over the episodes that ended in each rollout).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from lagav_env._cli_checks import Parser, UsageError, integer, out_file, plain, require
from lagav_env._cli_checks import run as run_cli

#: (TensorBoard tag, panel title) of each panel.
PANELS = (
    ("rollout/ep_rew_mean", "mean episode return per agent"),
    ("safety/success_rate", "episodes with every agent at its goal"),
    ("safety/episode_collision_rate", "episodes with a collision"),
)


def read_scalars(run: Path, tag: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)`` of ``tag`` in the TensorBoard events under ``run`` (empty if absent)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    steps, values = [], []
    for events in sorted(run.glob("**/events.out.tfevents.*")):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        if tag in acc.Tags()["scalars"]:
            for event in acc.Scalars(tag):
                steps.append(event.step)
                values.append(event.value)
    order = np.argsort(steps, kind="stable")
    return np.asarray(steps)[order], np.asarray(values)[order]


def plot_runs(runs: list[Path], out: Path, smooth: int = 5) -> Path:
    """Draw :data:`PANELS` for ``runs`` into ``out`` (PNG); ``smooth``: moving-average window in rollouts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PANELS), figsize=(5 * len(PANELS), 3.6), constrained_layout=True)
    for run in runs:
        for ax, (tag, _) in zip(axes, PANELS, strict=True):
            steps, values = read_scalars(run, tag)
            if len(values) == 0:
                continue
            k = max(1, min(smooth, len(values)))
            ax.plot(steps[k - 1 :], np.convolve(values, np.ones(k) / k, mode="valid"), label=run.name)
    for ax, (_, title) in zip(axes, PANELS, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("agent-steps")
        ax.grid(alpha=0.3)
    axes[0].set_yscale("symlog", linthresh=10.0)  # collision penalties dwarf the task's returns early on
    axes[0].legend(fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m lagav_env.training.curves", description=plain(__doc__.split("\n")[0]))
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (the --out of lagav train)")
    parser.add_argument(
        "--out", type=Path, default=Path("out/learning_curves.png"), help="image (out/learning_curves.png)"
    )
    parser.add_argument(
        "--smooth", type=integer(1), default=5, help="moving average over this many rollouts (default 5)"
    )
    args = parser.parse_args(argv)
    return run_cli(parser.prog, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    missing = [str(r) for r in args.runs if not r.is_dir()]
    if missing:
        raise UsageError(f"not a run folder: {', '.join(missing)}")
    out_file(args.out, (".png", ".pdf", ".svg"))
    require("render", "matplotlib", needs="the curves need")
    require("train", "tensorboard", needs="reading the runs' logs needs")
    print(f"wrote {plot_runs(args.runs, args.out, args.smooth)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
