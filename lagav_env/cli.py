"""lagav: the paper's Section VI example, its certificate, policy evaluations, videos and training.

Every error a user can cause is one line on stderr, found before the work starts, with exit code 2;
Ctrl-C stops a command with exit code 130 and one line saying what it kept.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import lagav_env
from lagav_env import paper
from lagav_env._cli_checks import (
    Interrupted,
    Parser,
    UsageError,
    add_video_options,
    out_file,
    out_folder,
    override,
    plain,
    require,
    run,
    seconds,
)
from lagav_env.state import DEFAULT_DT, DEFAULT_METHOD, METHODS

#: What ``lagav reproduce`` writes into ``--out``.
REPRODUCE_OUTPUTS = ("summary.json", "trajectories.npz", "fig3.png", "diagnostics.png")


def _alpha(text: str) -> float | str:
    if text in ("table", "certified", "certified-sharp"):
        return text
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(
            f"alpha must be a finite number > 0, 'table', 'certified' or 'certified-sharp', got {text!r}"
        )
    return value


def _add_variant(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--variant",
        choices=("paper", "certified"),
        default=None,
        help="'paper': Table I and eq. (6) as printed (the default); 'certified': the valid packing bound, "
        "alpha sized so that eq. (17) holds (5 %% margin) and the banked set-point rule. Overrides the "
        "options below",
    )
    p.add_argument(
        "--setpoint",
        choices=("paper", "banked"),
        default="paper",
        help="set-point rule: 'paper' = eq. (6) as printed (default), 'banked' = the package's banked rule",
    )
    p.add_argument(
        "--alpha",
        type=_alpha,
        default="table",
        help="'table' (0.688 as printed, default), 'certified' / 'certified-sharp' (sized so that "
        "eq. (17) / its sharp form holds), or a number",
    )
    p.add_argument(
        "--packing",
        choices=("paper", "valid"),
        default="paper",
        help="neighbour bound for mubar (eq. 16): 'paper' = eq. (15) as printed, as Table I (default); "
        "'valid' = the corrected bound that Prop. 4.3(ii) needs",
    )
    p.add_argument("--margin", type=float, default=0.1, help="relative margin for --alpha certified*")
    p.add_argument("--no-deadlock-escape", action="store_true", help="disable eq. (22)")
    p.add_argument(
        "--layout",
        metavar="FILE.json",
        help="your own swarm instead of Section VI: a JSON object with 'starts' and 'goals' ((N, 2) or "
        "(N, 3) lists), optionally 'velocities' and any override of the custom preset (mu, kappa, ...)",
    )


def _scenario(args: argparse.Namespace):
    """The scenario the options ask for: a ``--layout`` file, a named ``--variant`` or Section VI
    with the individual options."""
    if args.layout is not None:
        import numpy as np

        from lagav_env.scenarios import make_scenario

        try:
            layout = json.loads(Path(args.layout).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"--layout {args.layout}: {getattr(err, 'strerror', None) or err}") from None
        if not isinstance(layout, dict):
            raise ValueError(f"--layout {args.layout}: a JSON object with 'starts' and 'goals' expected")
        return make_scenario("custom", np.random.default_rng(0), **layout)
    from lagav_env.reproduce import VARIANTS, Variant

    if args.variant is not None:
        return VARIANTS[args.variant].scenario()
    return Variant(
        setpoint=args.setpoint,
        alpha=args.alpha,
        packing=args.packing,
        margin=args.margin,
        deadlock_escape=not args.no_deadlock_escape,
    ).scenario()


def _reproduce(args: argparse.Namespace) -> int:
    out = out_folder(args.out)
    if not args.no_figures:
        require("render", "matplotlib", needs="the figures need", hint=", or pass --no-figures")
    scenario = _scenario(args)
    from lagav_env.reproduce import reproduce, table

    existed, start = out.exists(), time.time()
    try:
        summary = reproduce(
            out,
            scenario,
            duration=args.duration,
            dt=args.dt,
            record_every=args.record_every,
            figures=not args.no_figures,
            progress=not args.quiet,
            method=args.method,
            compare="paper" if args.variant == "certified" else None,
        )
    except KeyboardInterrupt:
        written = [n for n in REPRODUCE_OUTPUTS if (out / n).exists() and (out / n).stat().st_mtime >= start]
        if not existed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # the empty folder this run made
        raise Interrupted(
            f"wrote only {', '.join(written)} in {out}" if written else "nothing was written"
        ) from None
    print(table(summary))
    print(
        f"wrote {args.out}/summary.json, trajectories.npz"
        + ("" if args.no_figures else ", fig3.png, diagnostics.png")
    )
    return 0


def _certify(args: argparse.Namespace) -> int:
    from lagav_env.certificate import certify

    cert = certify(_scenario(args))
    print(json.dumps(cert.as_dict(), indent=2) if args.json else cert.report())
    return 0 if cert.collision_free else 1


def _video(args: argparse.Namespace) -> int:
    from lagav_env.baselines.evaluate import start_episode
    from lagav_env.baselines.registry import check_policy_name, require_policy
    from lagav_env.render import VIDEO_SUFFIXES, record_episode

    out = out_file(args.out, VIDEO_SUFFIXES)
    require("render", needs="lagav video needs")
    if out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UsageError(
                f"--out {out}: writing .mp4 needs imageio-ffmpeg, which is not installed: "
                "pip install imageio-ffmpeg, or write a .gif"
            ) from None
    check_policy_name(args.policy)
    require_policy(args.policy)
    env = lagav_env.parallel_env(args.scenario, render_mode="rgb_array", **dict(args.set))
    policy, obs, _ = start_episode(env, args.policy, args.seed)
    try:
        path, steps, collisions = record_episode(env, policy, obs, out, args.every, args.steps, args.fps)
    finally:
        env.close()
    print(f"wrote {path}: {steps} steps ({steps * env.dt:g} s); {collisions} collision agent-steps")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from lagav_env.baselines import campaign, evaluate
    from lagav_env.baselines.registry import MODEL_PREFIX, POLICIES
    from lagav_env.scenarios import PRESETS

    parser = Parser(prog="lagav", description=plain(__doc__))
    parser.add_argument("--version", action="version", version=f"lagav_env {lagav_env.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser("reproduce", help="run the paper's Section VI example (Table I) and summarise it")
    rep.add_argument("--out", default="out/paper12", help="output folder (default: out/paper12)")
    rep.add_argument("--duration", type=seconds, default=paper.DURATION, help="simulated seconds (20000)")
    rep.add_argument("--dt", type=seconds, default=DEFAULT_DT, help=f"integration step, s ({DEFAULT_DT})")
    rep.add_argument(
        "--method",
        choices=sorted(METHODS),
        default=DEFAULT_METHOD,
        help="integrator: "
        + "; ".join(f"{k} = {v}" for k, v in METHODS.items())
        + f" (default {DEFAULT_METHOD})",
    )
    rep.add_argument("--record-every", type=seconds, default=1.0, help="recording interval, s (1.0)")
    rep.add_argument(
        "--no-figures", action="store_true", help="skip the figures (no matplotlib, the render extra, needed)"
    )
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_variant(rep)
    rep.set_defaults(func=_reproduce)

    vid = sub.add_parser("video", help="write a GIF (or MP4) of one episode of an environment preset")
    vid.add_argument(
        "--scenario",
        choices=sorted(PRESETS),
        default="circle",
        metavar="PRESET",
        help=f"preset: {', '.join(sorted(PRESETS))} (default circle)",
    )
    vid.add_argument(
        "--policy",
        default="analytic",
        metavar="NAME",
        help=f"one of {', '.join(POLICIES)}, or {MODEL_PREFIX}PATH (default analytic)",
    )
    add_video_options(vid, "out/episode.gif")
    vid.add_argument(
        "--set", type=override, action="append", default=[], metavar="KEY=VALUE",
        help="scenario override or environment option, e.g. --set N=8 --set mu=5000 (repeatable)",
    )  # fmt: skip
    vid.set_defaults(func=_video)

    ev = sub.add_parser(
        "evaluate",
        help="compare policies under shields on presets over seeded episodes (Markdown, CSV, PNG)",
        description=plain(evaluate.__doc__.split("\n")[0]),
    )
    evaluate.add_arguments(ev)
    ev.set_defaults(func=evaluate.run)

    cam = sub.add_parser(
        "campaign",
        help="adversaries against the certified shields on thousands of starts (exit 1 on a violation)",
        description=plain(campaign.__doc__.split("\n")[0]),
    )
    campaign.add_arguments(cam)
    cam.set_defaults(func=campaign.run)

    tr = sub.add_parser(
        "train",
        help="train PPO with parameter sharing from a TOML config (the train extra); lagav train -h",
        add_help=False,
    )
    tr.add_argument("rest", nargs=argparse.REMAINDER)
    tr.set_defaults(func=_train)

    trr = sub.add_parser(
        "train-rllib",
        help="PPO with RLlib on a local or remote Ray cluster (the rllib extra); lagav train-rllib -h",
        add_help=False,
    )
    trr.add_argument("rest", nargs=argparse.REMAINDER)
    trr.set_defaults(func=_train_rllib)

    cer = sub.add_parser(
        "certify",
        help="evaluate Prop. 4.3's certificate for the Section VI example (exit 1 if NOT covered)",
        epilog="exit status: 0 if the certificate covers the start (collision-free by Prop. 4.3), 1 if it "
        "does not, 2 for a usage error",
    )
    cer.add_argument("--json", action="store_true", help="print the report as JSON")
    _add_variant(cer)
    cer.set_defaults(func=_certify)
    return parser


def _train(args: argparse.Namespace) -> int:
    require("train", needs="lagav train needs")  # before training.train imports them
    from lagav_env.training.train import main as train_main

    return train_main(args.rest)


def _train_rllib(args: argparse.Namespace) -> int:
    require("rllib", needs="lagav train-rllib needs")  # before training.rllib_train imports them
    from lagav_env.training.rllib_train import main as rllib_main

    return rllib_main(args.rest)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["train"]:  # its own parser, options and help included
        return run("lagav train", lambda: _train(argparse.Namespace(rest=argv[1:])))
    if argv[:1] == ["train-rllib"]:
        return run("lagav train-rllib", lambda: _train_rllib(argparse.Namespace(rest=argv[1:])))
    args = build_parser().parse_args(argv)
    return run(f"lagav {args.command}", lambda: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
