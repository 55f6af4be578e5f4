"""IPPO from AgileRL on lagav_env: its on-policy multi-agent trainer, then one evaluation episode.

AgileRL groups agents by name prefix, so ``agent_0`` ... ``agent_{N-1}`` share one actor and
one critic. ``train_multi_agent_on_policy`` drives a vectorised env (a bare ``ParallelEnv`` is
wrapped in AgileRL's ``PzDummyVecEnv``; ``--copies`` > 1 uses its subprocess
``AsyncPettingZooVecEnv``); with one agent in the population and neither tournament nor
mutation it is plain IPPO. AgileRL's GAE treats truncation like termination (``done = terminated
or truncated``), so the value is not bootstrapped at ``max_cycles``. AgileRL 2.58 pins
``pettingzoo<1.27``: install it in its own environment.

    pip install torch==2.13.0 && pip install -e ".[agilerl]"
    python examples/agilerl_ippo.py --iterations 5 --N 4 --shield tank
"""

from __future__ import annotations

import argparse
from functools import partial

import torch
from agilerl.algorithms import IPPO
from agilerl.training.train_multi_agent_on_policy import train_multi_agent_on_policy
from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

import lagav_env

SHIELDS = ("none", "setpoint", "tank", "additive", "cbf")


def make_env(N: int, shield: str = "none", max_cycles: int = 50):
    """``circle`` with N agents, optionally under ``lagav_env.shield(env, shield)``."""
    if shield not in SHIELDS:
        raise ValueError(f"shield must be one of {', '.join(SHIELDS)}; got {shield!r}")
    env = lagav_env.parallel_env("circle", N=N, max_cycles=max_cycles)
    return env if shield == "none" else lagav_env.shield(env, mode=shield)


def evaluate(agent: IPPO, env, seed: int) -> dict[str, float]:
    """One episode of the trained policy: its return (summed over agents), the total cost and the
    smallest distance between any two agents."""
    agent.set_training_mode(False)
    obs, infos = env.reset(seed=seed)
    total, cost, nearest = 0.0, 0, float("inf")
    while env.agents:
        actions, _, _, _ = agent.get_action(obs=obs, infos=infos)
        obs, rewards, _, _, infos = env.step({a: act[0] for a, act in actions.items()})
        total += sum(rewards.values())
        cost += sum(info["cost"] for info in infos.values())
        nearest = min(nearest, *(info["min_distance"] for info in infos.values()))
    return {"return": total, "cost": cost, "min_distance": nearest}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10, help="rollouts of --learn-step steps (updates)")
    parser.add_argument("--N", type=int, default=4, help="agents on the circle")
    parser.add_argument("--shield", choices=SHIELDS, default="none")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--copies", type=int, default=1, help="environment copies (> 1: subprocesses)")
    parser.add_argument("--learn-step", type=int, default=128, help="environment steps per update")
    parser.add_argument("--max-cycles", type=int, default=50, help="episode length in steps")
    args = parser.parse_args(argv)
    if min(args.iterations, args.N - 1, args.copies, args.learn_step, args.max_cycles) < 1:
        parser.error("--iterations, --copies, --learn-step, --max-cycles must be >= 1 and --N >= 2")
    return args


def main(argv=None) -> tuple[IPPO, dict[str, float]]:
    """Train for ``--iterations`` updates; return the agent and its evaluation episode's figures."""
    args = parse_args(argv)
    torch.manual_seed(args.seed)
    make = partial(make_env, args.N, args.shield, args.max_cycles)
    env = make()
    env.reset(seed=args.seed)
    vec_env = env if args.copies == 1 else AsyncPettingZooVecEnv([make] * args.copies)
    agents = env.possible_agents
    agent = IPPO(
        observation_spaces=[env.observation_space(a) for a in agents],
        action_spaces=[env.action_space(a) for a in agents],
        agent_ids=agents,
        net_config={"encoder_config": {"hidden_size": [64, 64]}},
        learn_step=args.learn_step,
        batch_size=args.learn_step // 2,
        lr=3e-4,
    )
    steps = args.iterations * args.learn_step
    (agent,), _ = train_multi_agent_on_policy(
        vec_env, "lagav circle", "IPPO", [agent], max_steps=steps, evo_steps=steps, eval_loop=1, verbose=False
    )
    figures = evaluate(agent, make(), args.seed)
    print(", ".join(f"{k} {v:.3f}" for k, v in figures.items()))
    vec_env.close()
    return agent, figures


if __name__ == "__main__":
    main()
