"""IPPO with TorchRL on lagav_env: PettingZooWrapper, a collector, GAE and the clipped PPO loss.

Every agent is in one TorchRL group, ``"agent"`` (the names are ``agent_0`` ... ``agent_{N-1}``),
so each TensorDict holds ``("agent", "observation")`` of shape ``[N, obs]``, ``("agent",
"action")``, ``("agent", "reward")`` and the environment's infos under ``("agent", "info",
key)``: ``cost`` and ``min_distance`` at every step, and the shield's keys under a shield.
One shared actor and one shared critic see their own agent's observation only (IPPO;
``centralised=True`` in the critic makes it MAPPO).

    pip install torch==2.13.0 && pip install -e ".[torchrl]"
    python examples/torchrl_ippo.py --iterations 5 --N 8 --shield tank
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import PettingZooWrapper
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

import lagav_env

SHIELDS = ("none", "setpoint", "tank", "additive", "cbf")
GROUP = "agent"


def make_env(N: int, shield: str = "none", seed: int = 0, max_cycles: int = 200) -> PettingZooWrapper:
    """``circle`` with N agents, optionally under ``lagav_env.shield(env, shield)``, as a TorchRL env."""
    if shield not in SHIELDS:
        raise ValueError(f"shield must be one of {', '.join(SHIELDS)}; got {shield!r}")
    env = lagav_env.parallel_env("circle", N=N, max_cycles=max_cycles)
    if shield != "none":
        env = lagav_env.shield(env, mode=shield)
    # the episode ends for every agent at once, so no mask is needed; the wrapper resets with seed
    return PettingZooWrapper(env=env, use_mask=False, seed=seed)


def shared_mlp(env: PettingZooWrapper, n_outputs: int, hidden: int = 64) -> MultiAgentMLP:
    """One MLP for all agents (shared parameters), each on its own observation only."""
    n_agents, obs_dim = env.observation_spec[GROUP, "observation"].shape
    return MultiAgentMLP(
        obs_dim, n_outputs, n_agents, centralised=False, share_params=True, depth=2, num_cells=hidden,
        activation_class=nn.Tanh,
    )  # fmt: skip


def make_actor_critic(env: PettingZooWrapper) -> tuple[ProbabilisticActor, TensorDictModule]:
    """A tanh-Gaussian actor (loc and scale from the MLP) in the action box [-1, 1]^n, and a critic."""
    action_spec = env.full_action_spec[GROUP, "action"]
    loc_scale = [(GROUP, "loc"), (GROUP, "scale")]
    policy = nn.Sequential(shared_mlp(env, 2 * action_spec.shape[-1]), NormalParamExtractor())
    actor = ProbabilisticActor(
        TensorDictModule(policy, in_keys=[(GROUP, "observation")], out_keys=loc_scale),
        spec=action_spec,
        in_keys=loc_scale,
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,  # PPO's importance ratio needs the behaviour policy's log-probability
    )
    critic = TensorDictModule(
        shared_mlp(env, 1), in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "state_value")]
    )
    return actor, critic


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10, help="collector batches (PPO updates)")
    parser.add_argument("--N", type=int, default=8, help="agents on the circle")
    parser.add_argument("--shield", choices=SHIELDS, default="none")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=200, help="environment steps per batch")
    parser.add_argument("--max-cycles", type=int, default=200, help="episode length in steps")
    parser.add_argument("--epochs", type=int, default=4, help="passes over each batch")
    parser.add_argument("--minibatch", type=int, default=50)
    parser.add_argument("--lr", type=float, default=3e-4)
    args = parser.parse_args(argv)
    if min(args.iterations, args.N - 1, args.frames, args.max_cycles, args.epochs, args.minibatch) < 1:
        parser.error("--iterations, --frames, --max-cycles, --epochs, --minibatch must be >= 1 and --N >= 2")
    return args


def main(argv=None) -> list[dict[str, float]]:
    """Train for ``--iterations`` batches; print and return each one's mean reward, cost, min distance."""
    args = parse_args(argv)
    torch.manual_seed(args.seed)
    env = make_env(args.N, args.shield, args.seed, args.max_cycles)
    actor, critic = make_actor_critic(env)
    collector = Collector(  # a feed-forward policy: no recurrent-state transforms to register
        env, actor, frames_per_batch=args.frames, total_frames=args.frames * args.iterations,
        auto_register_policy_transforms=False,
    )  # fmt: skip
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(args.frames), sampler=SamplerWithoutReplacement(), batch_size=args.minibatch
    )
    loss = ClipPPOLoss(
        actor_network=actor, critic_network=critic, entropy_coeff=1e-3, normalize_advantage=True,
        normalize_advantage_exclude_dims=(-2,),  # each agent's advantages normalised on their own
    )  # fmt: skip
    loss.set_keys(
        reward=(GROUP, "reward"),
        action=(GROUP, "action"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optimizer = torch.optim.Adam(loss.parameters(), lr=args.lr)
    history = []
    for iteration, batch in enumerate(collector):
        with torch.no_grad():  # advantages over whole trajectories, before they are shuffled
            loss.value_estimator(
                batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params
            )
        buffer.extend(batch.reshape(-1))
        for _ in range(args.epochs * (args.frames // args.minibatch)):
            terms = loss(buffer.sample())
            total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
            optimizer.zero_grad()
            total.backward()
            nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
            optimizer.step()
        collector.update_policy_weights_()
        info = batch["next", GROUP, "info"]
        stats = {
            "reward": batch["next", GROUP, "reward"].mean().item(),
            "cost": info["cost"].float().sum().item(),
            "min_distance": info["min_distance"].min().item(),
        }
        history.append(stats)
        print(f"iteration {iteration}: " + ", ".join(f"{k} {v:.3f}" for k, v in stats.items()))
    collector.shutdown()
    return history


if __name__ == "__main__":
    main()
