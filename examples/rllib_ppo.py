"""PPO with RLlib on lagav_env: one policy shared by all eight agents of the circle, under the tank shield.

    pip install torch "ray[rllib]>=2.40,<3" -e .      # torch first: see the README's Install
    python examples/rllib_ppo.py                     # a new local Ray
    RAY_ADDRESS=auto python examples/rllib_ppo.py    # the cluster `ray start --head` started

RLlib's new API stack: the PettingZoo ParallelEnv is wrapped in RLlib's ParallelPettingZooEnv, and
the policy mapping sends every agent to the one RLModule "shared". After training, the saved module
drives one episode directly, without RLlib's env runners. ``lagav train-rllib`` is the same
with options, throughput figures and a summary.
"""

import argparse
import os
from pathlib import Path

import numpy as np
import ray
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

import lagav_env


def make_env(config):
    """The shielded swarm; ``config`` is the ``env_config`` below."""
    env = lagav_env.parallel_env("circle", N=config["N"], max_cycles=config["max_cycles"])
    return lagav_env.shield(env, mode="tank")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--batch", type=int, default=2000, help="env steps per iteration")
    parser.add_argument("--max-cycles", type=int, default=200)
    parser.add_argument("--out", default="runs/rllib_example")
    args = parser.parse_args(argv)

    # a new local Ray; RAY_ADDRESS=auto (or HOST:6379) joins a running cluster instead
    ray.init(address=os.environ.get("RAY_ADDRESS", "local"), include_dashboard=False)
    register_env("lagav_circle_tank", lambda config: ParallelPettingZooEnv(make_env(config)))
    env_config = {"N": 8, "max_cycles": args.max_cycles}
    config = (
        PPOConfig()
        .environment("lagav_circle_tank", env_config=env_config)
        .env_runners(num_env_runners=1)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kwargs: "shared")
        .training(train_batch_size_per_learner=args.batch, minibatch_size=min(512, args.batch), num_epochs=5)
    )
    algo = config.build_algo()
    for i in range(args.iterations):
        runners = algo.train()["env_runners"]
        print(f"iteration {i + 1}: return {runners['episode_return_mean']:.2f} (sum over agents)")
    checkpoint = Path(algo.save_to_path(str(Path(args.out).resolve())))
    algo.stop()
    ray.shutdown()

    # One episode with the trained policy: its mean action, no exploration noise.
    module = RLModule.from_checkpoint(checkpoint / "learner_group" / "learner" / "rl_module" / "shared")
    dist_cls = module.get_inference_action_dist_cls()
    env = make_env(env_config)
    obs, infos = env.reset(seed=0)
    collisions = 0
    while env.agents:
        batch = torch.as_tensor(np.stack([obs[a] for a in env.agents]))
        logits = module.forward_inference({"obs": batch})["action_dist_inputs"]
        forces = dist_cls.from_logits(logits).to_deterministic().sample().numpy()
        actions = dict(zip(env.agents, np.clip(forces, -1, 1), strict=True))
        obs, _, _, _, infos = env.step(actions)
        collisions += sum(info["cost"] > 0 for info in infos.values())
    arrived = sum(info["arrived"] for info in infos.values())
    print(f"one episode: {arrived}/8 arrived, {collisions} collision agent-steps")
    return {"arrived": arrived, "collision_agent_steps": collisions, "checkpoint": checkpoint}


if __name__ == "__main__":
    main()
