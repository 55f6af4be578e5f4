"""ORCA (optimal reciprocal collision avoidance, van den Berg et al. 2011) via ``pyrvo`` (RVO2)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lagav_env import checks
from lagav_env.baselines.common import (
    ActionDict,
    Baseline,
    ObsDict,
    Unsupported,
    read_observations,
    to_action,
    unit,
)
from lagav_env.saturation import saturate

#: Where empty neighbour slots wait, far outside any sensing radius (m).
PARK = 1e6


class ORCAPolicy(Baseline):
    """ORCA velocities tracked by a saturated force: the classical reactive baseline.

    **Decentralized.** Agent i's ORCA velocity depends only on its own position, velocity and
    preferred velocity and on the positions and velocities of the neighbours it considers, so it
    is computed from agent i's observation alone: for each agent and step, an RVO2 simulator
    holds agent i at the origin with its velocity, and its sensed neighbours at ``neighbors_pos``
    with velocities ``v_i + neighbors_vel`` (where ``neighbors_mask`` is set); one ORCA step gives
    agent i's new velocity. The neighbours' own ORCA results are not used (they get no neighbours
    of their own, so they cost nothing). This equals a centralized ORCA over ``env.state()`` with
    neighbour distance ``R`` and at most ``K`` neighbours, at about 12 us per agent and step (N = 12): a
    centralized version would be no faster and would read what the agents cannot sense.

    **ORCA's parameters.** Radius ``(1 + margin) r / 2`` (two agents' disks touch at
    ``(1 + margin) r``, ``r`` the avoidance radius), neighbour distance ``R`` (the sensing
    radius), at most ``K`` neighbours (the observation's slots), time step ``env.dt``, time
    horizon ``time_horizon``, default ``2 R / max_speed`` (6 s for the presets): of
    ``R / (2 max_speed)``, ``R / max_speed`` and ``2 R / max_speed``, the only one with which
    the twelve-agent ``circle`` swap does not jam into a ring. Preferred velocity: toward the
    goal at ``max_speed``, slowing linearly within ``max_speed * slow_time`` of it,
    ``v_pref = g min(max_speed / ||g||, 1 / slow_time)``, plus a random vector of norm at most
    ``perturb`` (m/s, from ``seed``) that breaks the perfect symmetries (antipodal swaps, equal
    streams) in which ORCA deadlocks, as RVO2's own examples do.

    **From velocity to action.** Force modes: ``u_i = sat_F(k_i (v_orca - v_i))`` with
    ``k_i = lam_lo_i / dt``, which removes the tracking error in one step when it does not
    saturate (deadbeat for a double integrator; a heavier direction of ``M(q)`` is merely
    slower), ``sat_F`` the norm saturation at the mode's force budget
    (``env.force_limit``). In ``"tank"`` / ``"additive"`` mode
    this is the objective force the shield adds its avoidance and damping to. Set-point mode:
    the waypoint ``waypoint_range v_orca / max_speed`` (full range at full speed).

    Only planar scenarios (n = 2): RVO2 is 2-D; other dimensions raise
    :class:`~lagav_env.baselines.common.Unsupported`.
    """

    def __init__(
        self,
        env: Any,
        seed: int | np.random.Generator | None = None,
        *,
        max_speed: float = 2.0,
        time_horizon: float | None = None,
        margin: float = 0.2,
        slow_time: float = 1.0,
        perturb: float = 0.05,
    ):
        super().__init__(env, seed)
        if env.n != 2:
            raise Unsupported(
                f"ORCA (pyrvo / RVO2) is planar; scenario {env.scenario.name!r} has n = {env.n}. "
                "Use a 2-D scenario."
            )
        try:
            import pyrvo
        except ImportError as err:
            raise ImportError(
                'ORCAPolicy needs pyrvo, the RVO2 bindings: pip install "lagav_env[baselines]"'
            ) from err
        params = env.scenario.params
        self.max_speed = checks.positive("max_speed", max_speed, note="(m/s)")
        self.slow_time = checks.positive("slow_time", slow_time, note="(s)")
        margin = checks.nonnegative("margin", margin)
        self.perturb = checks.nonnegative("perturb", perturb, note="(m/s)")
        self.time_horizon = (
            2.0 * params.R / self.max_speed
            if time_horizon is None
            else checks.positive("time_horizon", time_horizon, note="(s)")
        )
        self.radius = (1.0 + margin) * params.r / 2.0
        self.gain = np.array([a.vehicle.lam_lo for a in params.agents]) / env.dt
        # One simulator for all agents and steps: agent 0 is the one deciding, 1..K its neighbour
        # slots; empty slots are parked far outside R. The agent count stays fixed because after
        # clear_agents() RVO2's k-d tree still returns the removed agents as neighbours.
        self._sim = sim = pyrvo.RVOSimulator(
            env.dt, params.R, env.K, self.time_horizon, self.time_horizon, self.radius, max_speed
        )
        sim.add_agent((0.0, 0.0))
        tau = self.time_horizon
        self._parked = [(PARK * (k + 1), PARK) for k in range(env.K)]
        for spot in self._parked:
            sim.add_agent(spot, params.R, 0, tau, tau, self.radius, max_speed, (0.0, 0.0))

    def preferred_velocity(self, goal: np.ndarray) -> np.ndarray:
        """Toward the goal offsets ``goal`` (N, n) at ``max_speed``, slower within ``max_speed slow_time``."""
        return saturate(goal / self.slow_time, self.max_speed)

    def orca_velocity(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Each agent's ORCA velocity (N, 2) from its own named observation fields (see the class)."""
        sim = self._sim
        pref = self.preferred_velocity(obs["goal"])
        pref += self.perturb * self.rng.uniform(0, 1, (len(pref), 1)) * unit(self.rng.normal(size=pref.shape))
        out = np.empty_like(pref)
        vel, pos, rel_vel, mask = (
            obs[f] for f in ("velocity", "neighbors_pos", "neighbors_vel", "neighbors_mask")
        )
        for i in range(len(pref)):
            sim.set_agent_position(0, (0.0, 0.0))
            sim.set_agent_velocity(0, tuple(vel[i]))
            sim.set_agent_pref_velocity(0, tuple(pref[i]))
            for k in range(self.env.K):
                sensed = mask[i, k] > 0
                sim.set_agent_position(k + 1, tuple(pos[i, k]) if sensed else self._parked[k])
                sim.set_agent_velocity(k + 1, tuple(vel[i] + rel_vel[i, k]) if sensed else (0.0, 0.0))
            sim.do_step()
            out[i] = sim.get_agent_velocity(0).to_tuple()
        return out

    def __call__(self, observations: ObsDict) -> ActionDict:
        obs = read_observations(self.env, observations)
        v_orca = self.orca_velocity(obs)
        if self.env.action_kind == "waypoint":
            return to_action(self.env, waypoint=self.env.waypoint_range / self.max_speed * v_orca)
        return to_action(self.env, force=self.gain[:, None] * (v_orca - obs["velocity"]))
