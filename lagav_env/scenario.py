"""A scenario: swarm parameters, initial state and goals, validated once."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lagav_env.control.objective import objective_value
from lagav_env.control.setpoint import setpoint_initial
from lagav_env.params import SwarmParams
from lagav_env.state import SwarmState
from lagav_env.vehicles import kinetic_energy

GoalPath = Callable[[float], np.ndarray]


def check_array(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float64 copy of ``value``, of exactly ``shape`` with finite entries, or a ValueError."""
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0].tolist()
        raise ValueError(f"{name} must be finite; entry {bad} is {arr[tuple(bad)]}")
    arr.setflags(write=False)
    return arr


def pair_distances(q: np.ndarray) -> np.ndarray:
    """Distances between all agents, shape ``(N, N)`` (``inf`` on the diagonal)."""
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d


@dataclass(frozen=True)
class Scenario:
    """Parameters, initial positions ``q0``, velocities ``v0`` and goals of a swarm.

    ``goal_path(t)``, if given, returns the goals ``q*(t)`` (N, n) for slowly moving goals
    (Remark 3.1); ``goals`` must equal ``goal_path(0)``. Coincident initial agents are rejected:
    eq. (11) is undefined at ``d = 0``.
    """

    name: str
    params: SwarmParams
    q0: np.ndarray
    v0: np.ndarray
    goals: np.ndarray
    goal_path: GoalPath | None = None

    def __post_init__(self) -> None:
        shape = (self.params.N, self.params.n)
        object.__setattr__(self, "q0", check_array("q0", self.q0, shape))
        object.__setattr__(self, "v0", check_array("v0", self.v0, shape))
        object.__setattr__(self, "goals", check_array("goals", self.goals, shape))
        if self.goal_path is not None:
            start = check_array("goal_path(0)", self.goal_path(0.0), shape)
            if not np.allclose(start, self.goals):
                raise ValueError("goals must equal goal_path(0)")
        if self.params.N > 1:
            d = pair_distances(self.q0)
            i, j = np.unravel_index(np.argmin(d), d.shape)
            if d[i, j] == 0.0:
                raise ValueError(
                    f"agents {i} and {j} start at the same position {self.q0[i].tolist()}: "
                    "eq. (11) is undefined for coincident agents"
                )

    @property
    def moving_goals(self) -> bool:
        return self.goal_path is not None

    def goal(self, t: float) -> np.ndarray:
        """Goals ``q*(t)``, shape (N, n)."""
        if self.goal_path is None:
            return self.goals
        return check_array(f"goal_path({t})", self.goal_path(t), self.goals.shape)

    def initial_state(self) -> SwarmState:
        """State at t = 0 with the set-points of eq. (7) and, under the banked set-point rule, the
        banks: ``B_i(0) = alpha_i - V^o_i(0)``, so that agent i's share of ``W(0)`` is
        ``alpha_i + KE_i(0) / mubar_i`` (the term of eq. (17)), and each bank's capacity is that
        share: an agent may keep all the energy it started with, and no more."""
        params = self.params
        qo = setpoint_initial(self.q0, self.goals, params.column("a"), params.column("b"))
        state = SwarmState(self.q0.copy(), self.v0.copy(), qo)
        if params.setpoint == "banked":
            ag = params.kernel
            d = np.linalg.norm(self.q0 - qo, axis=1)
            for i in range(params.N):
                state.store[i] = ag.alpha[i] - objective_value(d[i], ag.alpha[i], ag.beta[i])
                kinetic = kinetic_energy(ag.kind[i], ag.vp, state.q, state.v, i) / ag.mubar[i]
                state.store_cap[i] = ag.alpha[i] + kinetic
        return state
