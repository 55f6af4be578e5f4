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
from lagav_env.control.objective import objective_value
from lagav_env.control.setpoint import (
    bank_step,
    deadlock_rotate,
    dissipation_budget,
    lead_target,
    near_deadlock,
    setpoint_step,
)
from lagav_env.state import MODE_LAW, kernel_config


class AnalyticPolicy(Baseline):
    """Eq. (3) with the swarm's set-point rule (banked, or eq. (6) as printed), eq. (7) and the
    deadlock escape (22), per agent.

    Agent i uses its own parameters (``mubar_i``, ``alpha_i``, ...) and its observation only:
    goal offset, velocity and the sensed neighbours, read through the environment's named
    layout. It keeps its set-point ``q^o_i`` relative to its goal, so it refuses scenarios with
    moving goals (raising :class:`~lagav_env.baselines.common.Unsupported`). It starts a new
    episode by itself when the environment has just been reset. The law is evaluated once per
    environment step and held (a sampled-data controller, like the ``explicit`` method of the
    simulator); with one kernel step per environment step it reproduces
    :func:`lagav_env.rollout.simulate` with ``method="explicit"``
    (``tests/behaviour/test_analytic_policy.py``).

    Under the banked rule the policy keeps each agent's bank itself, as the kernel does, with one
    difference: a sampled-data policy cannot measure the energy its agent dissipated within a step,
    so the bank is credited with the damping's dissipation over the step by the trapezoidal rule,
    ``kappa_i dt (||q_i'||^2 + ||q_i'^+||^2) / (2 mubar_i)``, and capped at
    ``alpha_i + lam_hi_i ||q_i'(0)||^2 / (2 mubar_i)``. In the plain environment nothing is
    certified anyway (the force is held over the environment step); under the set-point shield the
    kernel's own exact bank runs the law.

    What it outputs depends on the environment's ``shield_mode``:

    * ``None`` (plain env) and ``"cbf"``: the whole law ``u = u^o + u^a - kappa q'`` of eq. (3) (the
      CBF filter then changes it as little as its barrier constraints require).
    * ``"tank"``, ``"additive"``: the objective force ``u^o`` of eq. (8) only, with its own
      set-point progression; the shield adds the avoidance and the damping.
    * ``"setpoint"``: the waypoint at the goal (offset ``q*_i - q_i``, moved to the shield's range
      if farther); the shield runs the law and the set-point of eq. (6) itself, so moving goals
      are fine there.

    ``seed`` is unused: the policy is deterministic.
    """

    def __init__(self, env: Any, seed: int | np.random.Generator | None = None):
        super().__init__(env, seed)
        if env.action_kind != "waypoint" and env.scenario.moving_goals:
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
        self.banked = params.setpoint == "banked"
        self.lam_hi = np.array([a.vehicle.lam_hi for a in params.agents])
        self.qo_offset: np.ndarray | None = None

    def reset(self, observations: ObsDict) -> None:
        """Start an episode: eq. (7), ``q^o - q* = a / (a + b) (q(0) - q*)``."""
        obs = read_observations(self.env, observations)
        goal = obs["goal"]
        self.qo_offset = -(self.a / (self.a + self.b))[:, None] * goal
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        ag = self.ag
        gap = np.linalg.norm(goal + self.qo_offset, axis=1)
        self.bank = ag.alpha - np.array(
            [objective_value(gap[i], ag.alpha[i], ag.beta[i]) for i in range(len(gap))]
        )
        speed_sq = np.sum(obs["velocity"] ** 2, axis=1)
        self.bank_cap = ag.alpha + self.lam_hi * speed_sq / (2 * ag.mubar)

    def __call__(self, observations: ObsDict) -> ActionDict:
        obs = read_observations(self.env, observations)
        if self.env.action_kind == "waypoint":
            return to_action(self.env, waypoint=obs["goal"])
        if self.qo_offset is None or self.env.num_steps == 0:  # a new episode
            self.reset(observations)
        goal, vel = obs["goal"], obs["velocity"]
        if self._last is not None:
            self._advance_setpoints(goal, vel, *self._last)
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
        self._last = (speed**2, escape, ua)
        return to_action(self.env, force=uo if self.env.adds_avoidance else u)

    def _advance_setpoints(
        self, goal: np.ndarray, vel: np.ndarray, speed_sq: np.ndarray, escape: np.ndarray, push: np.ndarray
    ) -> None:
        """The set-point rule or eq. (22) over the step just taken, in goal-relative coordinates
        (q* = 0): ``goal``, ``vel`` at its end; ``speed_sq``, ``escape`` and the avoidance force
        ``push`` at its start."""
        q_rel = -goal
        zero = np.zeros(self.n)
        target = np.empty(self.n)
        scratch = np.empty((2, self.n))
        ag = self.ag
        speed_sq_now = np.sum(vel**2, axis=1)
        for i in range(goal.shape[0]):
            if self.banked:
                credit = ag.kappa[i] * self.dt * (speed_sq[i] + speed_sq_now[i]) / (2 * ag.mubar[i])
                self.bank[i] += credit
            if escape[i]:
                deadlock_rotate(q_rel, self.qo_offset, i, ag.kappa_o[i], self.dt, scratch)
            elif self.banked:
                lead_target(
                    q_rel, zero, i, push[i], ag.lead[i], ag.crowd_lead[i], ag.turn[i], ag.keep_right[i],
                    ag.mubar[i] * ag.beta[i], target, scratch[0],
                )  # fmt: skip
                vo = objective_value(np.linalg.norm(q_rel[i] - self.qo_offset[i]), ag.alpha[i], ag.beta[i])
                self.bank[i], _, _ = bank_step(
                    q_rel, self.qo_offset, i, target, self.bank[i], vo, ag.kappa_o[i], ag.alpha[i],
                    ag.beta[i], self.dt,
                )  # fmt: skip
            else:
                budget = dissipation_budget(
                    speed_sq[i], ag.mubar[i], ag.kappa[i], ag.eps_setpoint[i], self.dt
                )
                setpoint_step(
                    q_rel, self.qo_offset, i, zero, budget, ag.kappa_o[i], ag.alpha[i], ag.beta[i], self.dt
                )
        if self.banked:
            np.minimum(self.bank, self.bank_cap, out=self.bank)
