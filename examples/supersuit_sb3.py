"""PPO from Stable-Baselines3 on lagav_env through SuperSuit's vector-env wrappers (parameter sharing).

SuperSuit turns the parallel env into a vector env with one slot per agent
(``pettingzoo_env_to_vec_env_v1``) and stacks copies of it for SB3 (``concat_vec_envs_v1``);
one PPO policy then acts for every agent of every copy. With SuperSuit 3.11 and SB3 2.9 two
things do not work, and this script works around the first and documents the second:

* ``PPO(..., seed=s)`` raises ``AttributeError``: SB3 calls ``env.seed(s)``, and SuperSuit's
  ``ConcatVecEnv`` has no ``seed``. Seed SB3's generators with ``set_random_seed(s)`` and the
  environments with one seeded ``reset`` of the wrapped ``ConcatVecEnv`` before ``learn``.
* an episode cut at ``max_cycles`` is reported as a plain ``done``, without
  ``info["TimeLimit.truncated"]``, so SB3 treats the time limit as a terminal state and does not
  bootstrap the value there. Every episode of this environment that does not end in arrival ends
  so; ``lagav train`` (``lagav_env.training.vec_env``) is the adapter without this bias.

    pip install torch==2.13.0 && pip install -e ".[supersuit]"
    python examples/supersuit_sb3.py --iterations 5 --N 8 --shield tank
"""

from __future__ import annotations

import argparse

import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecMonitor

import lagav_env

SHIELDS = ("none", "setpoint", "tank", "additive", "cbf")


def make_vec_env(N: int, shield: str = "none", copies: int = 1, max_cycles: int = 200):
    """``copies`` copies of ``circle`` with N agents (optionally shielded) as one SB3 VecEnv of
    ``copies * N`` slots."""
    if shield not in SHIELDS:
        raise ValueError(f"shield must be one of {', '.join(SHIELDS)}; got {shield!r}")
    env = lagav_env.parallel_env("circle", N=N, max_cycles=max_cycles)
    if shield != "none":
        env = lagav_env.shield(env, mode=shield)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10, help="PPO rollouts (updates)")
    parser.add_argument("--N", type=int, default=8, help="agents on the circle")
    parser.add_argument("--shield", choices=SHIELDS, default="none")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--copies", type=int, default=1, help="environment copies side by side")
    parser.add_argument("--n-steps", type=int, default=64, help="steps per slot per rollout")
    parser.add_argument("--max-cycles", type=int, default=200, help="episode length in steps")
    args = parser.parse_args(argv)
    if min(args.iterations, args.N - 1, args.copies, args.n_steps, args.max_cycles) < 1:
        parser.error("--iterations, --copies, --n-steps, --max-cycles must be >= 1 and --N >= 2")
    return args


def main(argv=None) -> PPO:
    """Train PPO for ``--iterations`` rollouts of ``--n-steps`` steps in every slot; return the model."""
    args = parse_args(argv)
    set_random_seed(args.seed)  # not PPO(seed=...): see the module docstring
    venv = make_vec_env(args.N, args.shield, args.copies, args.max_cycles)
    venv.venv.reset(seed=args.seed)  # the ConcatVecEnv: copy i is seeded with seed + i
    venv = VecMonitor(venv)  # episode returns per slot in SB3's log
    slots = venv.num_envs
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=args.n_steps * slots // 4, verbose=1)
    model.learn(total_timesteps=args.iterations * args.n_steps * slots)
    venv.close()
    return model


if __name__ == "__main__":
    main()
