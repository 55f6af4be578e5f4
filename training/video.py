"""``python -m lagav_env.training.video MODEL --out x.gif``: a GIF (or MP4) of a trained policy.

MODEL is a run folder or a model zip of :mod:`lagav_env.training.train`. The environment is the one the
model was trained on (its saved ``[env]`` section; a centralized model acts in the parallel env
of the same scenario), drawn by :func:`lagav_env.render.write_video`.
"""

from __future__ import annotations

import argparse
import sys

from lagav_env.render import write_video

from .config import ConfigError
from .envs import make_parallel_env
from .policy import load_policy, saved_spec


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m lagav_env.training.video", description=__doc__.split("\n")[0]
    )
    parser.add_argument("model", help="run folder or model .zip")
    parser.add_argument("--out", default="out/policy.gif", help="output file, .gif or .mp4")
    parser.add_argument("--seed", type=int, default=0, help="reset seed (default 0)")
    parser.add_argument(
        "--steps", type=int, default=None, help="stop after this many steps (default: episode end)"
    )
    parser.add_argument("--every", type=int, default=2, help="keep every k-th frame (default 2)")
    parser.add_argument("--fps", type=int, default=20)
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    args = parser.parse_args(argv)
    try:
        env = make_parallel_env(saved_spec(args.model)["config"]["env"], render_mode="rgb_array")
        policy = load_policy(args.model, env, deterministic=not args.stochastic)
    except (ConfigError, ValueError, FileNotFoundError) as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    obs, _ = env.reset(seed=args.seed)
    policy.reset(obs)
    frames = [env.render()]
    step, collisions = 0, 0
    while env.agents and (args.steps is None or step < args.steps):
        obs, _, _, _, infos = env.step(policy(obs))
        collisions += sum(info["cost"] > 0 for info in infos.values())
        step += 1
        if step % max(1, args.every) == 0:
            frames.append(env.render())
    path = write_video(frames, args.out, fps=args.fps)
    env.close()
    print(f"wrote {path}: {len(frames)} frames of {step} steps; {collisions} collision agent-steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
