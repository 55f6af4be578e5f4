"""lagav_env: a swarm of Lagrangian vehicles with limited actuation and bounded sensing."""

from lagav_env.params import AgentParams, SwarmParams
from lagav_env.scenario import Scenario
from lagav_env.vehicles import DoubleIntegrator, TerrainVehicle

__all__ = ["AgentParams", "DoubleIntegrator", "Scenario", "SwarmParams", "TerrainVehicle"]
__version__ = "0.1.0"
