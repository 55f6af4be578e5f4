"""Training with Stable-Baselines3 on the lagav swarm, shielded or not.

``lagav train CONFIG.toml`` trains PPO with one network shared by all agents
(:func:`lagav_env.training.train.train` from Python); :func:`load_policy` turns a saved model into a
policy on PettingZoo observation dicts; ``python -m lagav_env.training.video MODEL --out x.gif`` films one
episode of it.
"""

from .policy import TrainedPolicy, load_policy

__all__ = ["TrainedPolicy", "load_policy"]
