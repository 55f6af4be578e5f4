"""Reference policies for the lagav environments, installed as ``lagav_env.baselines``.

Each policy is a callable ``policy(observations) -> actions`` on PettingZoo observation dicts,
with ``reset(observations)`` at the start of an episode.
"""

from lagav_env.baselines.analytic import AnalyticPolicy

__all__ = ["AnalyticPolicy"]
