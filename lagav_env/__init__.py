"""lagav_env: a swarm of Lagrangian vehicles with limited actuation and bounded sensing.

``lagav_env.parallel_env(scenario, **overrides)`` and ``lagav_env.env(...)`` build the PettingZoo
environments; importing the package registers every scenario preset as ``lagav/<Name>-v0`` in
PettingZoo's registry (parallel and AEC) and, as a centralized single-agent view, in Gymnasium's.
``lagav_env.batched_env(scenario, num_envs, **overrides)`` steps many swarms at once, arrays in
and out (:mod:`lagav_env.batch`). ``lagav_env.shield(env, mode)`` wraps an environment so that
learned policies keep the collision guarantee (:mod:`lagav_env.shield`).
"""

from lagav_env.batch import SwarmBatch
from lagav_env.env import LagavParallelEnv
from lagav_env.make import batched_env, env, parallel_env
from lagav_env.params import AgentParams, SwarmParams
from lagav_env.registration import env_id, register_all
from lagav_env.scenario import Scenario
from lagav_env.shield import ShieldedEnv, shield
from lagav_env.vehicles import DoubleIntegrator, TerrainVehicle

__all__ = [
    "AgentParams",
    "DoubleIntegrator",
    "LagavParallelEnv",
    "Scenario",
    "ShieldedEnv",
    "SwarmBatch",
    "SwarmParams",
    "TerrainVehicle",
    "batched_env",
    "env",
    "env_id",
    "parallel_env",
    "register_all",
    "shield",
]
__version__ = "0.1.0"

register_all()
