"""The batched core: B swarms of one scenario, stepped by one compiled call, arrays in and out.

``SwarmBatch(scenario, num_envs=B, **options)`` takes the options and scenario overrides of
:func:`lagav_env.parallel_env` and runs B independent episodes of that environment side by side:

* ``reset(seed)`` -> ``(obs, infos)``, ``obs`` (B, N, D) float32;
* ``step(actions)`` with ``actions`` (B, N, n) -> ``(obs, rewards, terminations, truncations,
  infos)``, each (B, N) but ``obs``; ``infos`` maps each of the PettingZoo env's info keys
  (``cost``, ``min_distance``, ``arrived``, ``saturated``, ``control_ratio``,
  ``neighbors_in_range``) to a (B, N) array.

Swarm b is, step for step and bit for bit, the PettingZoo env reset with seed ``seed + b`` and
given the actions ``actions[b]``: both call the same kernel (:func:`lagav_env.sim.advance`, here
through :func:`~lagav_env.sim.advance_batch`, which spreads the swarms over numba's threads), the
same sensing and the same observation, action and reward functions (:mod:`lagav_env.episode`).

Automatic reset, as Gymnasium's ``SAME_STEP`` mode: when swarm b's episode ends (all agents
arrived, a collision under ``terminate_on_collision``, or ``max_cycles`` steps), ``step`` returns
that step's rewards, flags and infos, puts the last observation in ``infos["final_obs"][b]``
(``infos["_final_obs"][b]`` is True; the other rows of that buffer are stale, and the next step
reuses it) and ``obs[b]`` is the first observation of swarm b's next
episode, drawn from its own generator. Each swarm's generator is seeded once, by ``reset(seed)``
(``seed + b``, or ``seed[b]`` for a sequence), and continues across its episodes and across
resets given no seed for it.

Shields: ``shield`` (a mode of :func:`lagav_env.shield`), ``strict`` and ``shield_options`` (that
function's options, but ``sensing``) run every swarm under the shield, as :func:`lagav_env.parallel_env`
does: the same kernel mode, action mapping, observation fields, certificate at each episode's start
and info keys (:mod:`lagav_env.shielding`), each key a (B, N) array. The sensing faults of the
shields' pair terms run on the PettingZoo shield only. Under ``strict``, a swarm whose new
episode is not certified raises, from ``reset`` or from the ``step`` that restarted it; otherwise
the batch warns once and ``infos["certified"]`` tells. :meth:`certificate` gives swarm b's.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from lagav_env import checks
from lagav_env.control.faults import PERFECT, is_perfect
from lagav_env.control.law import avoidance_sum
from lagav_env.episode import cap_actions, episode_spec, goal_distances, observations, rewards, store_levels
from lagav_env.scenario import Scenario
from lagav_env.sensing import BASE_FIELDS, ObservationLayout, base_layout, observe_swarms, sense_swarms
from lagav_env.shield_modes import SHIELD_MODES
from lagav_env.shielding import (
    CertificateWarning,
    ShieldConfig,
    checked_options,
    clip_into,
    clipped_message,
    extra_observation,
    kernel_inputs,
    lost_certificate,
    observation_bounds,
    reached_barrier,
    robust_reserve,
    shield_config,
    shield_infos,
    start_certificate,
)
from lagav_env.sim import advance_batch, agent_threads
from lagav_env.state import (
    CBF_INFEASIBLE,
    MAX_CLOSE,
    MAX_DV,
    MAX_EXCESS,
    MAX_RATIO,
    MODE_FORCE,
    NEAREST,
    WINDOW_COLUMNS,
    Diagnostics,
    kernel_config,
)

Seed = int | Sequence[int | None] | None
#: The per-agent info keys, each a (B, N) array in ``infos``.
INFO_KEYS = ("cost", "min_distance", "arrived", "saturated", "control_ratio", "neighbors_in_range")


class SwarmBatch:
    """B independent swarms of one scenario, stepped together (see the module docstring).

    The state, read-only for users: ``q``, ``v``, ``qo`` (B, N, n), ``goals`` (B, N, n), ``t`` and
    ``num_steps`` (B,) of each swarm's episode; :meth:`scenario` gives swarm b's scenario.
    """

    def __init__(
        self,
        scenario: str | Scenario = "circle",
        num_envs: int = 1,
        *,
        shield: str | None = None,
        strict: bool = False,
        shield_options: Mapping[str, Any] | None = None,
        **options: Any,
    ):
        self._episode = spec = episode_spec(scenario, options)
        self.num_envs = B = checks.integer("num_envs", num_envs, 1)
        self.dt, self.substeps, self.max_cycles = spec.dt, spec.substeps, spec.max_cycles
        self._rngs = [seeding.np_random(None)[0] for _ in range(B)]
        self._scenarios = [spec.build_scenario(self._rngs[0])] * B
        params = self.params = self._scenarios[0].params
        self.N, self.n, self.K = N, n, K = params.N, params.n, params.neighbor_slots
        self.mu = params.column("mu")
        #: The shield's checked options (:class:`lagav_env.shielding.ShieldConfig`), or None.
        self.shielding = self._check_shield(shield, strict, shield_options, spec)
        #: The shield mode (None: the plain environment, as the PettingZoo env's ``shield_mode``).
        self.shield_mode = shield
        self._cfg = kernel_config(params, spec.method, MODE_FORCE) if shield is None else self.shielding.cfg
        self.force_scale = self.mu if spec.action_mode == "unit" else np.ones(N)
        self._base_layout = base = base_layout(n, K)
        bounds = {"neighbors_pos": (-params.R, params.R), "neighbors_mask": (0.0, 1.0)}
        if shield is None:
            self.layout: ObservationLayout = base
        else:
            self.layout = ObservationLayout(base.fields + self.shielding.extra_fields)
            bounds = observation_bounds(self.shielding, bounds, params)
        #: The observation bounds by field (as the PettingZoo env's ``observation_bounds``).
        self.observation_bounds = bounds
        self._obs_low, self._obs_high = self.layout.bounds(bounds)
        self.single_observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        if spec.action_mode == "unit":
            agent_spaces = [spaces.Box(-1.0, 1.0, (n,), np.float32)] * N
        else:
            agent_spaces = [spaces.Box(-float(m), float(m), (n,), np.float32) for m in self.mu]
        self.possible_agents = [f"agent_{i}" for i in range(N)]
        self._agent_spaces = dict(zip(self.possible_agents, agent_spaces, strict=True))
        #: The action space every agent shares; None when they differ (newton actions, unequal mu).
        self.single_action_space = (
            agent_spaces[0] if all(a == agent_spaces[0] for a in agent_spaces) else None
        )
        #: The core does not render (render the PettingZoo env of a swarm's seed instead).
        self.render_mode = None
        self.q, self.v, self.qo = (np.zeros((B, N, n)) for _ in range(3))
        self.store, self.store_cap = np.zeros((B, N)), np.zeros((B, N))
        self.qh, self.vh = np.zeros((B, 1, N, n)), np.zeros((B, 1, N, n))
        self.clock = np.zeros((B, 1), dtype=np.int64)
        self.t = np.zeros(B)
        self.num_steps = np.zeros(B, dtype=np.int64)
        blank = Diagnostics(N)
        self._diag0, self._window0 = blank.diag, blank.window
        self.diag = np.repeat(blank.diag[None], B, axis=0)
        self.counts = np.zeros((B, N, 2), dtype=np.int64)
        self.window = np.repeat(blank.window[None], B, axis=0)
        self.goals = np.zeros((B, N, n))
        self._goal_dist = np.zeros((B, N))
        self._reached = np.zeros((B, N), dtype=bool)
        self._in_range = np.zeros((B, N), dtype=np.int64)
        self._every_swarm = np.arange(B)
        self._starts = self.layout.starts(BASE_FIELDS)  # where observe_swarms writes the base fields
        # an imperfect sensor's slots of every swarm, rewritten by each observation of them all: fresh
        # arrays of this size each step cost page faults, several times the sensing itself at N = 5,000
        if spec.obs_noise or spec.obs_dropout:
            self._slots = np.empty((B, N, K, n)), np.empty((B, N, K, n)), np.empty((B, N, K))
        self._zeros = np.zeros((B, N, n))
        self._final_obs = np.zeros((B, N, self.layout.size), dtype=np.float32)
        self._moving = np.zeros(B, dtype=bool)
        self._certificates: list = [None] * B
        self.certified = np.zeros(B, dtype=bool)
        self._barrier = np.full(B, np.inf)  # each certified swarm's W barrier (R + h)/2 - r
        self._infeasible_total = np.zeros((B, N), dtype=np.int64)
        self._warned = self._warned_clip = False
        self._started = False

    # -- episodes -----------------------------------------------------------------------------------

    def reset(self, seed: Seed = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start every swarm's episode and return ``(obs (B, N, D), infos)``: the infos of the initial
        states (``cost`` and ``min_distance`` of the initial state alone, no force yet). ``seed``
        seeds swarm b's generator with ``seed + b`` (an int) or ``seed[b]`` (a sequence of B ints or
        None); where no seed is given the swarm's generator continues (from fresh entropy at first)."""
        for b, s in enumerate(self._seeds(seed)):
            if s is not None:
                self._rngs[b] = seeding.np_random(s)[0]
        for b in range(self.num_envs):
            self._start(b)
        self._started = True
        obs = self._observe()
        nearest, close = np.empty((self.num_envs, self.N)), np.empty((self.num_envs, self.N), dtype=np.int64)
        R, h, r = self.params.R, self.params.h, self.params.r
        for b in range(self.num_envs):
            avoidance_sum(self.q[b], R, h, r, np.empty((self.N, self.n)), nearest[b], close[b])
        zero = np.zeros((self.num_envs, self.N))
        infos = self._infos(close, nearest, zero, self._reached)
        if self.shielding is not None:
            window, w0 = np.zeros((self.num_envs, self.N, WINDOW_COLUMNS)), np.zeros(self.num_envs)
            infos.update(
                shield_infos(
                    self.shielding, window, self.certified, self._infeasible_total, w0, w0, self.store
                )
            )
        return obs, infos

    def step(self, actions: Any):
        """One environment step of every swarm (see the module docstring)."""
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        a = self._check_actions(actions)
        if self.shielding is None:
            goal, u = self._zeros, a * self.force_scale[:, None]
        else:
            inputs = kernel_inputs(self.shielding, self.q, a)
            goal, u = inputs.get("goal", self._zeros), inputs.get("u_ext", self._zeros)
        window = self.window
        window[:] = self._window0
        dt = self.dt / self.substeps
        levels = self._store_levels()
        advance_batch(
            self.q, self.v, self.qo, self.store, goal, self._zeros, u, self.t, dt, self.substeps,
            self.params.kernel, self._cfg, self.store_cap, self.diag, self.counts, window, PERFECT,
            self.qh, self.vh, self.clock, agent_threads(self.N, self.n),
        )  # fmt: skip
        if not (np.isfinite(self.q).all() and np.isfinite(self.v).all()):
            b = int(np.argwhere(~(np.isfinite(self.q) & np.isfinite(self.v)))[0, 0])
            raise FloatingPointError(f"swarm {b}'s state stopped being finite at t = {self.t[b]} s")
        self.t += self.substeps * dt
        self.num_steps += 1
        self._update_goals()
        requested = window[..., MAX_RATIO].copy()
        cost = window[..., MAX_CLOSE].astype(np.int64)
        dist = goal_distances(self.goals, self.q)
        arrived = dist <= self._episode.arrival_tolerance
        newly = arrived & ~self._reached
        self._reached |= arrived
        reward = rewards(
            self._episode.reward_weights, self.dt, self._goal_dist, dist, newly, arrived, cost, requested,
            self._store_levels() - levels,
        )  # fmt: skip
        self._goal_dist = dist
        done = arrived.all(axis=1)
        if self._episode.terminate_on_collision:
            done |= (cost > 0).any(axis=1)
        truncate = (self.num_steps >= self.max_cycles) & ~done
        obs = self._observe()
        infos = self._infos(cost, window[..., NEAREST].copy(), requested, arrived)
        if self.shielding is not None:
            infos.update(self._shield_step(window))
        terminations = np.repeat(done[:, None], self.N, axis=1)
        truncations = np.repeat(truncate[:, None], self.N, axis=1)
        ended = done | truncate
        self._final_obs[ended] = obs[ended]
        infos["final_obs"], infos["_final_obs"] = self._final_obs, ended
        restart = np.flatnonzero(ended)
        for b in restart:
            self._start(b)
        if restart.size:
            obs[restart] = self._observe(restart)
        return obs, reward, terminations, truncations, infos

    def observation_space(self, agent: str) -> spaces.Box:
        """Agent ``agent``'s observation space (all share :attr:`single_observation_space`)."""
        self.action_space(agent)
        return self.single_observation_space

    def action_space(self, agent: str) -> spaces.Box:
        """Agent ``agent``'s action space (``[-1, 1]^n``, or ``[-mu_i, mu_i]^n`` for newton actions)."""
        try:
            return self._agent_spaces[agent]
        except (KeyError, TypeError):  # TypeError: an unhashable name
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    def scenario(self, b: int) -> Scenario:
        """Swarm b's current scenario."""
        return self._scenarios[checks.integer("b", b, 0, self.num_envs - 1)]

    def certificate(self, b: int):
        """The shield's certificate of swarm b's current episode (None without a shield, or under
        ``additive``; a :class:`~lagav_env.shielding.ConditionalGuarantee` under ``cbf``)."""
        return self._certificates[checks.integer("b", b, 0, self.num_envs - 1)]

    # -- internals ----------------------------------------------------------------------------------

    def _seeds(self, seed: Seed) -> list[int | None]:
        B = self.num_envs
        if seed is None:
            return [None] * B
        if isinstance(seed, Sequence) and not isinstance(seed, str):
            if len(seed) != B:
                raise ValueError(
                    f"seed must be an int, None or a sequence of {B} seeds (one per swarm), got {seed!r}"
                )
            return [None if s is None else checks.integer(f"seed[{b}]", s, 0) for b, s in enumerate(seed)]
        return [checks.integer("seed", seed, 0) + b for b in range(B)]

    def _start(self, b: int) -> None:
        """A new episode for swarm b, its scenario drawn from its own generator."""
        scenario = self._episode.build_scenario(self._rngs[b])
        if scenario.params != self.params:
            raise ValueError(
                f"swarm {b}'s scenario has other parameters than swarm 0's: a batch shares one set of agents"
            )
        self._scenarios[b] = scenario
        state = scenario.initial_state()
        self.q[b], self.v[b], self.qo[b] = state.q, state.v, state.qo
        self.store[b], self.store_cap[b] = state.store, state.store_cap
        self.qh[b], self.vh[b], self.clock[b] = state.qh, state.vh, state.clock
        self.t[b], self.num_steps[b] = 0.0, 0
        self.diag[b], self.counts[b], self.window[b] = self._diag0, 0, self._window0
        self.goals[b] = scenario.goal(0.0)
        self._moving[b] = scenario.moving_goals
        self._goal_dist[b] = goal_distances(self.goals[b], self.q[b])
        self._reached[b] = self._goal_dist[b] <= self._episode.arrival_tolerance
        if self.shielding is not None:
            self._certify(b, scenario)

    def _check_shield(self, mode, strict, options, spec) -> ShieldConfig | None:
        """The shield's checked options (as :func:`lagav_env.parallel_env` checks them), or None."""
        if mode is None:
            if strict or options:
                raise ValueError(
                    "strict and shield_options need a shield mode (shield='setpoint', 'tank', ...)"
                )
            return None
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"shield_options must be a mapping of shield options, got {options!r}")
        if mode in SHIELD_MODES and spec.action_mode != "unit":
            raise ValueError(
                "the shield defines its own actions in [-1, 1]^n; use action_mode='unit', not "
                f"{spec.action_mode!r}"
            )
        config = shield_config(self.params, spec.method, mode, strict, **checked_options(options or {}))
        if not is_perfect(config.sensor):
            raise ValueError(
                "the batched core's shields read their neighbours perfectly; run sensing faults on the "
                "PettingZoo shield (lagav_env.parallel_env(..., shield=..., shield_options={'sensing': ...}))"
            )
        return config

    def _certify(self, b: int, scenario: Scenario) -> None:
        """Swarm b's certificate for its new episode (the tank mode fills its tanks first)."""
        reserve = robust_reserve(
            self.shielding, self.params, self.dt / self.substeps, self.max_cycles * self.dt
        )
        certificate, problems = start_certificate(
            self.shielding, scenario, self.q[b], self.v[b], self.store[b], self.store_cap[b], reserve
        )
        self._certificates[b] = certificate
        self.certified[b] = certificate is not None and certificate.collision_free
        self._barrier[b] = certificate.sharp.rhs if self.certified[b] else np.inf
        self._infeasible_total[b] = 0
        for why in problems:
            self._report_uncertified(b, why)

    def _shield_step(self, window: np.ndarray) -> dict[str, np.ndarray]:
        """The shield's per-step work after the kernel: the certificates' check, and its infos."""
        diag = self.diag
        reached = self.certified & reached_barrier(diag, self._barrier)
        for b in np.flatnonzero(reached):  # the discrete increase of W used up the margin
            self.certified[b] = False
            self._report_uncertified(b, lost_certificate(self._certificates[b], diag[b], float(self.t[b])))
        self._infeasible_total += window[..., CBF_INFEASIBLE].astype(np.int64)
        return shield_infos(
            self.shielding, window, self.certified, self._infeasible_total, diag[:, MAX_EXCESS],
            diag[:, MAX_DV], self.store,
        )  # fmt: skip

    def _report_uncertified(self, b: int, why: str) -> None:
        """``strict``: raise; otherwise warn once for the batch (``infos["certified"]`` tells)."""
        message = f"{self.shield_mode} shield, swarm {b}: {why}; the episode runs without a proof"
        if self.shielding.strict:
            raise ValueError(message)
        if not self._warned:
            warnings.warn(
                message + " (warned once; see infos['certified'])", CertificateWarning, stacklevel=4
            )
            self._warned = True

    def _store_levels(self) -> np.ndarray:
        return store_levels(
            self.q, self.v, self.store, self.store_cap, self.params.kernel, self._cfg,
            self._episode.reward_weights["energy"] != 0,
        )  # fmt: skip

    def _update_goals(self) -> None:
        for b in np.flatnonzero(self._moving):
            self.goals[b] = self._scenarios[b].goal(float(self.t[b]))

    def _check_actions(self, actions: Any) -> np.ndarray:
        """``actions`` as a float (B, N, n) array, every entry checked (as the PettingZoo env's)."""
        shape = (self.num_envs, self.N, self.n)
        try:
            a = np.asarray(actions)
        except (ValueError, TypeError):  # ragged nesting
            raise ValueError(f"actions must be a numeric array of shape {shape}, got {actions!r}") from None
        if a.dtype.kind not in "fiu":
            raise ValueError(f"actions must be numeric, got dtype {a.dtype}")
        if a.shape != shape:
            raise ValueError(f"actions must have shape {shape} (swarms, agents, dimensions), got {a.shape}")
        capped, bad = cap_actions(a)
        if bad >= 0:
            b, i = divmod(bad, self.N)
            raise ValueError(f"action of agent {i} in swarm {b} must be finite, got {a[b, i]!r}")
        return capped

    def _observe(self, swarms: np.ndarray | None = None) -> np.ndarray:
        """Observations (len(swarms), N, D) of the swarms indexed by ``swarms`` (default all); each
        swarm's sensor imperfections are drawn from its own generator."""
        rows = self._every_swarm if swarms is None else np.asarray(swarms, dtype=np.int64)
        m = rows.shape[0]
        out = np.empty((m, self.N, self.layout.size), dtype=np.float32)
        R, noise, dropout = self.params.R, self._episode.obs_noise, self._episode.obs_dropout
        if noise == 0 and dropout == 0:  # nothing drawn: straight into the vectors
            observe_swarms(
                self.goals, self.q, self.v, R, self.K, rows, self._starts, out, self._in_range,
                agent_threads(self.N, self.n),
            )  # fmt: skip
        else:
            base = self._base_layout.size
            rel_pos, rel_vel, mask = (x[:m] for x in self._slots)
            in_range = np.empty((m, self.N), dtype=np.int64)
            sense_swarms(self.q[rows], self.v[rows], R, rel_pos, rel_vel, mask, in_range)
            self._in_range[rows] = in_range
            for k, b in enumerate(rows):
                parts = self.goals[b] - self.q[b], self.v[b], rel_pos[k], rel_vel[k], mask[k]
                out[k, :, :base] = observations(self._base_layout, *parts, self._rngs[b], R, noise, dropout)
        if self.shielding is None or not self.shielding.extra_fields:
            return out
        q, v = self.q[rows], self.v[rows]
        extra = extra_observation(self.shielding, q, self.qo[rows], self.store[rows], self.store_cap[rows])
        out[..., self._base_layout.size :] = extra
        if self.shielding.spec.certified:  # only these bound the speeds
            fast = np.abs(v).max(initial=0.0) > self.observation_bounds["velocity"][1]
            if fast or noise > 0:
                field = clip_into(out, self._obs_low, self._obs_high, self.layout)
                if field is not None and not self._warned_clip:
                    self._warned_clip = True
                    warnings.warn(
                        clipped_message(field, self.observation_bounds), CertificateWarning, stacklevel=3
                    )
        return out

    def _infos(self, cost, nearest, requested, arrived) -> dict[str, np.ndarray]:
        return {
            "cost": cost,
            "min_distance": nearest,
            "arrived": arrived.copy(),
            "saturated": requested > 1.0,
            "control_ratio": requested,
            "neighbors_in_range": self._in_range.copy(),
        }
