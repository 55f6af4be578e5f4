"""``python -m lagav_env.training.video MODEL --out x.gif``: a GIF (or MP4) of a trained policy.

MODEL is a run folder or a model zip of :mod:`lagav_env.training.train`. The environment is the one the
model was trained on (its saved ``[env]`` section; a centralized model acts in the parallel env
of the same scenario), drawn by :func:`lagav_env.render.write_video`.
"""

from __future__ import annotations

import sys

from lagav_env._cli_checks import Parser, add_video_options, out_file, plain, require, run
from lagav_env.render import VIDEO_SUFFIXES, record_episode

from .envs import make_parallel_env
from .policy import load_policy, saved_spec

PROG = "python -m lagav_env.training.video"


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog=PROG, description=plain(__doc__.split("\n")[0]))
    parser.add_argument("model", help="run folder or model .zip")
    add_video_options(parser, "out/policy.gif")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    return run(PROG, lambda: _video(args))


def _video(args) -> int:
    out = out_file(args.out, VIDEO_SUFFIXES)
    require("render", needs="the video needs")
    env = make_parallel_env(saved_spec(args.model)["config"]["env"], render_mode="rgb_array")
    policy = load_policy(args.model, env, deterministic=not args.stochastic)
    obs, _ = env.reset(seed=args.seed)
    policy.reset(obs)
    try:
        path, steps, collisions = record_episode(
            env, policy, obs, out, args.every, args.steps, args.fps, progress=not args.quiet
        )
    finally:
        env.close()
    print(f"wrote {path}: {steps} steps ({steps * env.dt:g} s); {collisions} collision agent-steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
