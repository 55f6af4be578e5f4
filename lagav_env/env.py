"""The PettingZoo ``ParallelEnv`` shell around the simulation kernel."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from lagav_env.control.law import avoidance_sum
from lagav_env.episode import cap_actions, episode_spec, goal_distances, observations, rewards, store_levels
from lagav_env.scenario import Scenario
from lagav_env.sensing import BASE_FIELDS, ObservationLayout, base_layout, observe_swarms, sense_neighbors
from lagav_env.sim import agent_threads, run_steps
from lagav_env.state import (
    MAX_CLOSE,
    MAX_RATIO,
    MODE_FORCE,
    NEAREST,
    Diagnostics,
    SwarmState,
    kernel_config,
)

#: The swarm index of :func:`~lagav_env.sensing.observe_swarms` for the one swarm an env steps.
_ONE_SWARM = np.zeros(1, dtype=np.int64)


class LagavParallelEnv(ParallelEnv):
    """A swarm of Lagrangian vehicles with saturated forces and a bounded sensing radius.

    ## Description

    N vehicles (eq. 1 of the paper: double integrators or the configuration-dependent terrain
    vehicle) move toward their goals. Each is driven by a force that the policy chooses, limited
    to ``||u_i|| <= mu_i``, and senses only the agents within its sensing radius ``R``. Agents
    closer than the avoidance radius ``r`` have collided. Without a shield nothing keeps them
    apart but the policy; :func:`lagav_env.shield` adds the paper's guarantee.

    ## Action Space

    ``Box(-1, 1, (n,), float32)`` per agent, mapped to the force ``u_i = mu_i a`` if
    ``||a|| <= 1`` and ``mu_i a / ||a||`` otherwise (norm saturation: the direction is kept; no
    per-axis clipping). With ``action_mode="newton"`` the action is the force itself,
    ``Box(-mu_i, mu_i, (n,))``, saturated the same way to ``||u_i|| <= mu_i``. The force is held
    over the environment step ``dt`` and integrated in ``substeps`` kernel steps. Actions with
    NaN or infinite entries, the wrong shape, a non-numeric dtype, missing or unknown agents are
    rejected with a ``ValueError``; finite actions of any size keep their direction (one whose
    largest entry exceeds ``lagav_env.episode.ACTION_CAP`` is first shrunk to it, so nothing overflows).
    ``info[agent]["saturated"]`` says when the norm saturation binds. ``reset`` defines no
    ``options`` and ignores a mapping's keys (PettingZoo's checkers pass some); it warns about
    keys that belong to the constructor (``N``, ``dt``, ...).

    ## Observation Space

    ``Box(low, high, (size,), float32)`` per agent, laid out by :meth:`observation_layout`
    (read it by name, never by index); the bounds are finite where the physics gives them
    (``observation_bounds``), infinite where nothing does:

    | field | shape | meaning | bounds |
    |---|---|---|---|
    | ``goal`` | (n,) | goal offset ``q*_i - q_i`` (m) | none: goals may be anywhere |
    | ``velocity`` | (n,) | ``q_i'`` (m/s) | none: a policy may accelerate for the whole episode |
    | ``neighbors_pos`` | (K, n) | ``q_j - q_i`` of the K nearest within R, nearest first (m) | ``[-R, R]`` |
    | ``neighbors_vel`` | (K, n) | ``q_j' - q_i'`` for the same agents (m/s) | none (as ``velocity``) |
    | ``neighbors_mask`` | (K,) | 1 for a filled slot, 0 for an empty one | ``[0, 1]`` |

    The certified shields bound the speeds too (:mod:`lagav_env.shield`).

    ``K = min(nbar_valid, N - 1)``: the valid packing bound (not the paper's eq. (15)) on how
    many agents can be within R while all stay more than r apart. If a policy crowds more than K
    into range, the nearest K are kept. Optional sensing imperfections (seeded): ``obs_noise``,
    the standard deviation (m, m/s) of Gaussian noise on filled neighbour slots; ``obs_dropout``,
    the probability that a filled slot is dropped (its mask and values set to 0). Noisy positions
    are clipped to ``[-R, R]``: a sensor reports within its range.
    ``state()`` is the global state ``[q, q', q*]`` of all agents, flattened, float32.

    ## Rewards

    Per agent and step, with the weights ``reward_weights`` (defaults in
    ``lagav_env.episode.REWARD_WEIGHTS``):
    ``progress * (d_prev - d) + arrival * [first arrival this step] - collision * cost
    - effort * (||u_i|| / mu_i)^2 * dt - time * [not within arrival_tolerance now] * dt
    + store * (f - f_prev) + energy * (e - e_prev)``, where ``d`` is the distance to the goal, ``f``
    the fill ``T_i / Tbar_i`` of the agent's tank or bank under a shield that has one and ``e`` its
    energy ``(T_i + KE_i / mubar_i) / Tbar_i`` (both 0 without one); the arrival bonus is paid once
    per episode and agent. The time cost (default weight 0) makes the whole swarm's arrival, which
    ends the episode, worth hurrying to and staying at: without it an agent that has been paid its
    bonus may drift. The store term (default weight 0) telescopes to ``store * (f_end - f_0)``: it
    charges the energy an agent spends or gives away when it happens. The energy term (default
    weight 0) telescopes likewise, but it does not charge speeding up, which only moves energy from
    the tank into the motion. Under the tank shield it charges what an agent loses to its neighbours
    through the avoidance forces, what its tank throws away at the cap and, with ``refill < 1``,
    the damping's share that does not come back; under the banks of the set-point shield also what
    the bank pays to move the set-point.

    ## Costs

    ``info[agent]["cost"]`` (Safety-Gymnasium style): the most other agents that were inside
    agent i's avoidance region (within r) at once, over the kernel steps of this environment step
    (the states after each kernel step; the state the step starts from belongs to the step before).

    ## Info

    ``cost``; ``min_distance``, the smallest distance to any other agent over the states of
    every kernel step of this environment step, its end included (not just at its end; a distance
    of ``max(R, r)`` or more, where no pair term acts, is taken at the step's end only);
    ``arrived`` (now within ``arrival_tolerance`` of the goal); ``control_ratio`` (the force's
    norm before the actuator limit, in units of mu, the largest over the kernel steps: here the
    action's norm, under a shield the force it applied) and ``saturated`` (``control_ratio > 1``);
    ``neighbors_in_range`` (may exceed K). ``reset`` returns the same keys with the same types
    (trainers such as TorchRL build their info specs from it): ``cost`` and ``min_distance``
    then describe the initial state alone, ``control_ratio`` is 0.0 and ``saturated`` False (no
    force has acted yet).

    ## Starting State

    The scenario preset's (``scenario=`` name, see :mod:`lagav_env.scenarios`, or a
    :class:`lagav_env.scenario.Scenario`); random presets draw from the seed given to ``reset``.

    ## Episode End

    Truncation after ``max_cycles`` steps. Termination when every agent is within
    ``arrival_tolerance`` of its goal at the same time, or, with
    ``terminate_on_collision=True``, at the first collision. Agents stay in the episode until it
    ends (vectorising wrappers need a fixed agent set).

    ## Arguments

    ``scenario`` (preset name or Scenario), ``render_mode`` ("rgb_array", "human" or None),
    ``dt`` (environment step, s), ``substeps`` (kernel steps per environment step; default: steps
    of at most 0.01 s), ``max_cycles``, ``action_mode`` ("unit" or "newton"), ``reward_weights``
    (a mapping with keys from ``REWARD_WEIGHTS``), ``arrival_tolerance`` (m),
    ``terminate_on_collision``, ``obs_noise``, ``obs_dropout``, ``method`` ("imex" or "explicit",
    the kernel's integration method), and any override the scenario preset accepts (``N``,
    ``R``, ``r``, ``h``, ``mass``, ``mu``, ...). Unknown keys are rejected.

    ## Version History

    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "lagav_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
    }

    def __init__(self, scenario: str | Scenario = "circle", render_mode: str | None = None, **kwargs: Any):
        spec = episode_spec(scenario, kwargs)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self._episode = spec
        self.dt, self.substeps, self.max_cycles = spec.dt, spec.substeps, spec.max_cycles
        self.action_mode, self.reward_weights = spec.action_mode, dict(spec.reward_weights)
        self.arrival_tolerance = spec.arrival_tolerance
        self.terminate_on_collision = spec.terminate_on_collision
        self.obs_noise, self.obs_dropout, self.method = spec.obs_noise, spec.obs_dropout, spec.method

        self.np_random, self._seed = seeding.np_random(None)
        self.scenario = self._build_scenario()
        params = self.scenario.params
        self._cfg = kernel_config(params, self.method, MODE_FORCE)
        self.N, self.n, self.K = params.N, params.n, params.neighbor_slots
        self._slots = (
            np.empty((self.N, self.K, self.n)),
            np.empty((self.N, self.K, self.n)),
            np.empty((self.N, self.K)),
        )
        self.mu = params.column("mu")
        #: No shield. Per agent: newtons per unit of action, and the largest force an action can
        #: ask for (the action is the whole force; the kernel limits it to mu).
        self.shield_mode: str | None = None
        #: What an action sets (the whole force), and whether the kernel adds avoidance to it (no).
        self.action_kind, self.adds_avoidance = "force", False
        self.force_scale = self.mu.copy() if self.action_mode == "unit" else np.ones(self.N)
        self.force_limit = self.mu.copy()
        self.possible_agents = [f"agent_{i}" for i in range(self.N)]
        self.agent_name_mapping = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.num_steps = 0
        self._layout = base_layout(self.n, self.K)
        self._starts = self._layout.starts(BASE_FIELDS)
        R = params.R
        #: Field -> (low, high) of every entry, where the physics bounds it (the rest is unbounded).
        self.observation_bounds = {"neighbors_pos": (-R, R), "neighbors_mask": (0.0, 1.0)}
        self._obs_space = spaces.Box(*self._layout.bounds(self.observation_bounds), dtype=np.float32)
        if self.action_mode == "unit":
            self._act_spaces = {a: spaces.Box(-1.0, 1.0, (self.n,), np.float32) for a in self.possible_agents}
        else:
            self._act_spaces = {
                a: spaces.Box(-float(self.mu[i]), float(self.mu[i]), (self.n,), np.float32)
                for i, a in enumerate(self.possible_agents)
            }
        self.state_space = spaces.Box(-np.inf, np.inf, (3 * self.N * self.n,), np.float32)
        self._state: SwarmState | None = None
        self._renderer = None
        self._warned_no_display = False

    # -- spaces and layout ------------------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Box:
        """The same space object on every call (all agents share one)."""
        self._index(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        """The same space object on every call."""
        return self._act_spaces[self.possible_agents[self._index(agent)]]

    def observation_layout(self, agent: str | None = None) -> dict[str, slice]:
        """Field name -> slice of an agent's observation vector (the same for every agent)."""
        if agent is not None:
            self._index(agent)
        return self._layout.slices()

    @property
    def layout(self) -> ObservationLayout:
        """The :class:`ObservationLayout` of every agent's observation."""
        return self._layout

    # -- episode ------------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: Mapping | None = None):
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"reset() options must be a mapping or None, got {options!r}")
        misplaced = self._episode.misplaced_reset_options(options)
        if misplaced:
            warnings.warn(
                f"reset() ignores options {misplaced}: environment options and scenario overrides go to "
                "the constructor (parallel_env(..., N=5))",
                stacklevel=2,
            )
        if seed is not None:
            self.np_random, self._seed = seeding.np_random(seed)
        self.scenario = self._build_scenario()
        self._state = self.scenario.initial_state()
        self._diag = Diagnostics(self.N)
        self.agents = list(self.possible_agents)
        self.num_steps = 0
        self._goal_dist = self._goal_distances()
        self._reached = self._goal_dist <= self.arrival_tolerance  # ever within tolerance (for the bonus)
        if self._renderer is not None:
            self._renderer.reset()
        observations = self._observe()
        nearest, close = np.empty(self.N), np.empty(self.N, dtype=np.int64)
        avoidance_sum(self._state.q, self.scenario.params.R, self.scenario.params.h, self.scenario.params.r,
                      np.empty((self.N, self.n)), nearest, close)  # fmt: skip
        return observations, self._infos(close, nearest, np.zeros(self.N), self._reached)

    def step(self, actions: Mapping[str, Any]):
        raw = self._stack_actions(actions)
        u = raw * self.mu[:, None] if self.action_mode == "unit" else raw
        self._advance(self._cfg, u_ext=u)  # the kernel applies the norm saturation
        return self._conclude()

    def _advance(self, cfg, **inputs: np.ndarray) -> None:
        """One environment step of the kernel in ``cfg``'s mode (``inputs``: see :func:`run_steps`)."""
        self._diag.reset_window()
        before = self._store_levels(cfg)
        run_steps(self.scenario.params, self._state, self.dt / self.substeps, self.substeps, self._diag,
                  cfg, **inputs)  # fmt: skip
        if not (np.all(np.isfinite(self._state.q)) and np.all(np.isfinite(self._state.v))):
            raise FloatingPointError(f"the state stopped being finite at t = {self._state.t} s")
        self._level_change = self._store_levels(cfg) - before  # what the store and energy rewards pay
        self.num_steps += 1

    def _conclude(self):
        """Observations, rewards, terminations, truncations and infos of the step just advanced."""
        window = self._diag.window
        requested = window[:, MAX_RATIO]  # ||u_i|| / mu_i before the actuator limit, max over substeps
        cost = window[:, MAX_CLOSE].astype(int)
        dist = self._goal_distances()
        arrived = dist <= self.arrival_tolerance
        newly = arrived & ~self._reached
        self._reached |= arrived
        reward = rewards(
            self.reward_weights, self.dt, self._goal_dist, dist, newly, arrived, cost, requested,
            self._level_change,
        )  # fmt: skip
        self._goal_dist = dist
        collided = bool(np.any(cost > 0))
        done = bool(np.all(arrived)) or (self.terminate_on_collision and collided)
        truncate = self.num_steps >= self.max_cycles
        observations = self._observe()
        agents = self.agents
        step_rewards = {a: float(reward[i]) for i, a in enumerate(agents)}
        terminations = {a: done for a in agents}
        truncations = {a: truncate and not done for a in agents}
        infos = self._infos(cost, window[:, NEAREST], requested, arrived)
        if done or truncate:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, step_rewards, terminations, truncations, infos

    def _infos(self, cost, nearest, requested, arrived) -> dict[str, dict[str, Any]]:
        """The per-agent infos (see the class docstring) from per-agent arrays; the same keys and
        types at reset, where ``cost`` and ``min_distance`` describe the initial state alone."""
        in_range = self._in_range
        return {
            a: {
                "cost": int(cost[i]),
                "min_distance": float(nearest[i]),
                "arrived": bool(arrived[i]),
                "saturated": bool(requested[i] > 1.0),
                "control_ratio": float(requested[i]),
                "neighbors_in_range": int(in_range[i]),
            }
            for i, a in enumerate(self.agents)
        }

    def state(self) -> np.ndarray:
        if self._state is None:
            raise RuntimeError("state() called before reset()")
        goals = self.scenario.goal(self._state.t)
        return np.concatenate([self._state.q.ravel(), self._state.v.ravel(), goals.ravel()]).astype(
            np.float32
        )

    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._state is None:
            raise RuntimeError("render() called before reset()")
        if self._renderer is None:
            from lagav_env.render import SwarmRenderer

            params = self.scenario.params
            self._renderer = SwarmRenderer(params.R, params.r, params.n)
        collided = self._diag.window[:, MAX_CLOSE] > 0 if self.num_steps else None
        frame = self._renderer.frame(
            self._state.q, self.scenario.goal(self._state.t), self._state.t, collided
        )
        if self.render_mode == "human":
            try:
                self._renderer.show(frame)
            except RuntimeError as err:  # no display: say so once, keep the episode running
                if not self._warned_no_display:
                    import gymnasium

                    gymnasium.logger.warn(f"render_mode='human': {err}")
                    self._warned_no_display = True
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- internals ----------------------------------------------------------------------------------

    def _build_scenario(self) -> Scenario:
        return self._episode.build_scenario(self.np_random)

    def _index(self, agent: str) -> int:
        try:
            return self.agent_name_mapping[agent]
        except (KeyError, TypeError):  # TypeError: an unhashable name
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    def _goal_distances(self) -> np.ndarray:
        return goal_distances(self.scenario.goal(self._state.t), self._state.q)

    def _store_levels(self, cfg) -> np.ndarray:
        state = self._state
        return store_levels(
            state.q, state.v, state.store, state.store_cap, self.scenario.params.kernel, cfg,
            self.reward_weights["energy"] != 0,
        )  # fmt: skip

    def _stack_actions(self, actions: Mapping[str, Any]) -> np.ndarray:
        """The live episode's action dict as an (N, n) array, every entry checked (see Action Space)."""
        if self._state is None:
            raise RuntimeError("step() called before reset(); call reset() first")
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if not isinstance(actions, Mapping):
            raise ValueError(
                f"actions must be a mapping from agent name to action, got {type(actions).__name__}"
            )
        missing = sorted(set(self.agents) - set(actions), key=self._index)
        unknown = sorted(set(actions) - set(self.agents), key=repr)
        if missing or unknown:
            raise ValueError(
                f"actions must name exactly the live agents; missing {missing}, unknown {unknown}"
            )
        raw = np.empty((self.N, self.n))
        for agent, action in actions.items():
            try:
                a = np.asarray(action)
            except (ValueError, TypeError):  # ragged nesting
                raise ValueError(
                    f"action of {agent} must be a numeric array of shape ({self.n},), got {action!r}"
                ) from None
            if a.dtype.kind not in "fiu":
                raise ValueError(f"action of {agent} must be numeric, got dtype {a.dtype}")
            if a.shape != (self.n,):
                raise ValueError(f"action of {agent} must have shape ({self.n},), got {a.shape}")
            raw[self.agent_name_mapping[agent]] = a
        capped, bad = cap_actions(raw)
        if bad >= 0:
            agent = self.possible_agents[bad]
            raise ValueError(f"action of {agent} must be finite, got {actions[agent]!r}")
        return capped

    def _observe(self) -> dict[str, np.ndarray]:
        q, v = self._state.q, self._state.v
        goal, R = self.scenario.goal(self._state.t), self.scenario.params.R
        if self.obs_noise == 0 and self.obs_dropout == 0:  # nothing drawn: straight into the vectors
            obs = np.empty((1, self.N, self._layout.size), dtype=np.float32)
            in_range = np.empty((1, self.N), dtype=np.int64)
            observe_swarms(  # a writable goal, as the batched core's: a read-only one compiles the pass again
                np.array(goal)[None], q[None], v[None], R, self.K, _ONE_SWARM, self._starts, obs, in_range,
                agent_threads(self.N, self.n),
            )  # fmt: skip
            obs, self._in_range = obs[0], in_range[0]
        else:
            rel_pos, rel_vel, mask = self._slots  # rewritten by every observation (see SwarmBatch._slots)
            self._in_range = sense_neighbors(q, v, R, rel_pos, rel_vel, mask)
            obs = observations(
                self._layout, goal - q, v, rel_pos, rel_vel, mask, self.np_random, R, self.obs_noise,
                self.obs_dropout,
            )  # fmt: skip
        return {a: obs[self.agent_name_mapping[a]] for a in self.agents}
