"""The paper's controller as a decentralized policy that reads only observations."""

from __future__ import annotations

from typing import Any

import numpy as np

from lagav_env.baselines.common import (
    ActionDict,
    Baseline,
    ObsDict,
    Unsupported,
    read_observations,
    to_action,
)
from lagav_env.control.law import local_law
from lagav_env.control.setpoint import deadlock_rotate, dissipation_budget, near_deadlock, setpoint_step
from lagav_env.sim import MODE_LAW, kernel_config


class AnalyticPolicy(Baseline):
    """Eq. (3) with the set-point progression (6), (7) and the deadlock escape (22), per agent.

    Agent i uses its own parameters (``mubar_i``, ``alpha_i``, ...) and its observation only:
    goal offset, velocity and the sensed neighbours, read through the environment's named
    layout. It keeps its set-point ``q^o_i`` relative to its goal, so it refuses scenarios with
    moving goals (raising :class:`~lagav_env.baselines.common.Unsupported`). It starts a new
    episode by itself when the environment has just been reset. The law is evaluated once per
    environment step and held (a sampled-data controller, like the ``explicit`` method of the
    simulator); with one kernel step per environment step it reproduces
    :func:`lagav_env.rollout.simulate` with ``method="explicit"``
    (``tests/behaviour/test_analytic_policy.py``).

    What it outputs depends on the environment's ``shield_mode``:

    * ``None`` (plain env): the whole law ``u = u^o + u^a - kappa q'`` of eq. (3).
    * ``"tank"``, ``"additive"``: the objective force ``u^o`` of eq. (8) only, with its own
      set-point progression; the shield adds the avoidance and the damping.
    * ``"setpoint"``: the waypoint at the goal (offset ``q*_i - q_i``, moved to the shield's range
      if farther); the shield runs the law and the set-point of eq. (6) itself, so moving goals
      are fine there.

    ``seed`` is unused: the policy is deterministic.
    """

    def __init__(self, env: Any, seed: int | np.random.Generator | None = None):
        super().__init__(env, seed)
        if env.shield_mode != "setpoint" and env.scenario.moving_goals:
            raise Unsupported(
                f"AnalyticPolicy keeps each set-point relative to a static goal; scenario "
                f"{env.scenario.name!r} moves its goals, which would carry the set-points along without "
                "the rate limit of eq. (6)"
            )
        params = env.scenario.params
        self.ag = params.kernel
        self.cfg = kernel_config(params, "explicit", MODE_LAW)
        self.deadlock_escape = params.deadlock_escape
        self.a = params.column("a")
        self.b = params.column("b")
        self.dt = env.dt
        self.n = env.n
        self.qo_offset: np.ndarray | None = None

    def reset(self, observations: ObsDict) -> None:
        """Start an episode: eq. (7), ``q^o - q* = a / (a + b) (q(0) - q*)``."""
        goal = read_observations(self.env, observations)["goal"]
        self.qo_offset = -(self.a / (self.a + self.b))[:, None] * goal
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def __call__(self, observations: ObsDict) -> ActionDict:
        obs = read_observations(self.env, observations)
        if self.env.shield_mode == "setpoint":
            return to_action(self.env, waypoint=obs["goal"])
        if self.qo_offset is None or self.env.num_steps == 0:  # a new episode
            self.reset(observations)
        goal, vel = obs["goal"], obs["velocity"]
        if self._last is not None:
            self._advance_setpoints(goal, *self._last)
        N = goal.shape[0]
        uo, ua, u = (np.empty((N, self.n)) for _ in range(3))
        local_law(goal, vel, self.qo_offset, obs["neighbors_pos"], obs["neighbors_mask"], self.ag, self.cfg,
                  uo, ua, u)  # fmt: skip
        speed = np.linalg.norm(vel, axis=1)
        uo_norm, ua_norm = np.linalg.norm(uo, axis=1), np.linalg.norm(ua, axis=1)
        uoa_norm = np.linalg.norm(uo + ua, axis=1)
        escape = np.array(
            [
                self.deadlock_escape
                and near_deadlock(
                    speed[i], uo_norm[i], ua_norm[i], uoa_norm[i], self.ag.delta[i], self.ag.upsilon[i]
                )
                for i in range(N)
            ]
        )
        self._last = (speed**2, escape)
        return to_action(self.env, force=u if self.env.shield_mode is None else uo)

    def _advance_setpoints(self, goal: np.ndarray, speed_sq: np.ndarray, escape: np.ndarray) -> None:
        """Eq. (6) or (22) over the step just taken, in goal-relative coordinates (q* = 0)."""
        q_rel = -goal
        zero = np.zeros(self.n)
        scratch = np.empty((2, self.n))
        ag = self.ag
        for i in range(goal.shape[0]):
            if escape[i]:
                deadlock_rotate(q_rel, self.qo_offset, i, ag.kappa_o[i], self.dt, scratch)
            else:
                budget = dissipation_budget(
                    speed_sq[i], ag.mubar[i], ag.kappa[i], ag.eps_setpoint[i], self.dt
                )
                setpoint_step(
                    q_rel, self.qo_offset, i, zero, budget, ag.kappa_o[i], ag.alpha[i], ag.beta[i], self.dt
                )
