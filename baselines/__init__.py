"""Reference policies for the lagav environments, installed as ``lagav_env.baselines``.

Each policy is a callable ``policy(observations) -> actions`` on PettingZoo observation dicts,
with ``reset(observations)`` at the start of an episode (:class:`~.common.Baseline`). They run on
the plain environment and on every shield mode; :func:`~.common.to_action` turns what a policy
wants (a force, or a waypoint) into the action of the mode. :func:`make_policy` builds one by name
(:data:`POLICIES`, or ``"model:PATH"``); ``lagav evaluate`` (:mod:`.evaluate`) compares them.
"""

from lagav_env.baselines.adversarial import CentroidAdversary, NearestNeighbourAdversary, RandomAdversary
from lagav_env.baselines.analytic import AnalyticPolicy
from lagav_env.baselines.common import Baseline, Unsupported, read_observations, to_action
from lagav_env.baselines.orca import ORCAPolicy
from lagav_env.baselines.registry import POLICIES, make_policy
from lagav_env.baselines.simple import NaiveGoalSeeker, RandomPolicy

__all__ = [
    "POLICIES",
    "AnalyticPolicy",
    "Baseline",
    "CentroidAdversary",
    "NaiveGoalSeeker",
    "NearestNeighbourAdversary",
    "ORCAPolicy",
    "RandomAdversary",
    "RandomPolicy",
    "Unsupported",
    "make_policy",
    "read_observations",
    "to_action",
]
