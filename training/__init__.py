"""Training with Stable-Baselines3 or RLlib on the lagav swarm, shielded or not.

``lagav train CONFIG.toml`` trains PPO with one network shared by all agents
(:func:`lagav_env.training.train.train` from Python); :func:`load_policy` turns a saved model into a
policy on PettingZoo observation dicts; ``python -m lagav_env.training.video MODEL --out x.gif`` films one
episode of it. ``lagav train-rllib`` (:mod:`lagav_env.training.rllib_train`) trains with RLlib on Ray.
The names below import Stable-Baselines3 on first use only, so that the RLlib backend does not need it.
"""

__all__ = ["TrainedPolicy", "load_policy"]


def __getattr__(name: str):
    if name in __all__:
        from . import policy

        return getattr(policy, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
