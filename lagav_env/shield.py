"""Shields: wrap a policy's actions so that the swarm keeps the collision guarantee.

``shield(env, mode)`` returns a PettingZoo ``ParallelEnv`` whose actions a learned policy chooses
and whose physics is one mode of the simulation kernel (:func:`lagav_env.sim.advance`), so the
avoidance term, the damping and the tank are evaluated at every kernel step, not once per
environment step. Each agent's shield uses only its own state and the agents within R: the
shields are as decentralized as the paper's law. The pair terms read the neighbours through the
``sensing`` faults (:mod:`lagav_env.control.faults`; perfect by default); imperfect sensing is
certified only with ``robust=True``, which adds the robust margin of
:mod:`lagav_env.robust` to the certificate and its premises (no dropout, bounded error).

========== ========================================= ============================================
mode       the policy chooses (action in [-1, 1]^n)  guarantee
========== ========================================= ============================================
setpoint   a waypoint ``q_i + L a_i`` (``L`` =       Prop. 4.3 unchanged: the paper's law (3)
           ``waypoint_range``, default R); the law   drives the agent, and its set-point moves
           and the swarm's set-point rule move the   toward the waypoint only as far as the
           set-point toward it                       agent's bank (banked rule) or eq. (6) pays,
                                                     so ``W = V + banks`` does not rise whatever
                                                     the policy does
tank       an objective force ``u^L_i = mubar_i      the tank certificate:
           beta_i a_i``, paid from a per-agent       ``W(0) < (R + h)/2 - r`` keeps every pair
           energy tank; ``u = s u^L + u^a - kappa    apart; ``||u_i|| <= mu_i`` by Prop. 4.4
           q'`` with ``s`` in [0, 1] the scale the
           tank can pay for over the step
additive   a force ``u^L_i = mu_i a_i``;             NONE: it bounds the force, not the energy
           ``clip_mu(u^L + u^a - kappa q')``         that brings agents together. For comparison.
cbf        a force ``u^L_i = mu_i a_i``; the applied NOT CERTIFIED: the pairwise barriers of Wang,
           force is the CBF-QP's ``argmin ||u -   Ames and Egerstedt (2017) keep every pair
           u^L||`` s.t. the pairwise barrier rows of  more than r apart only while every QP is
           the neighbours within R and ``||u|| <=  feasible (and ``h_ij >= 0`` when j comes
           mu``, or maximum braking                  within R); feasibility under ``||u|| <= mu``
           ``-mu v/||v||`` (not past rest) when it   is not guaranteed, so infeasible QPs are
           is infeasible; double integrators only    counted. The field's standard, for comparison
========== ========================================= ============================================

Actions are norm-saturated into the unit ball (the direction is kept). The proof sketches are in
docs/design.md#shields. Discrete time: the tank is debited with the work its force does in the
integrator's own step and credited with the share ``refill`` of the damping's dissipation in that
step; the whole ``u^L`` is scaled by the largest ``s`` the tank can pay for
(:func:`lagav_env.sim.tank_scale`; a braking ``u^L`` refills it). What remains, the O(dt) error
of the avoidance term and the rare step in which the damping's discrete work is positive (the
velocity reverses within the step) with an empty tank, floored at 0, shows in the measured
``W``: the sizing margin must cover it, ``info["w_increase"]`` reports it, and ``certified``
turns False if ``W(0)`` plus it ever reaches the barrier. The set-point shield uses the
kernel's budgeted eq. (6) and its implicit objective term (``max_lyapunov_increase`` is 0 in the
paper's run).

What the shield cannot prove it says: on every reset it evaluates its mode's certificate for
the actual initial state (:func:`lagav_env.certificate.certify` for ``setpoint``,
:func:`~lagav_env.certificate.tank_certificate` for ``tank``), with ``mubar`` from the valid
packing bound. ``strict=True`` raises with the failing conditions; otherwise it warns once and
reports ``info[agent]["certified"] = False``. ``additive`` and ``cbf`` are never certified (and
refuse ``strict=True``); ``cbf``'s ``certificate`` is a :class:`ConditionalGuarantee` that says
so and reports the smallest initial barrier value. The CBF-QP's formulation, the exact small-QP
routine and the fallback are in :mod:`lagav_env.control.cbf`.

Under ``setpoint`` and ``tank`` the observation space bounds the speeds too: every entry of
``velocity`` lies in ``[-eta, eta]`` and of ``neighbors_vel`` in ``[-2 eta, 2 eta]`` (Prop. 4.4,
``eta`` the largest ``AgentParams.eta``), and the fills in ``[0, 1]`` (``observation_bounds``).
A start faster than ``eta`` is not certified; should its speeds leave the bounds, the
observation is clipped into the space, with a warning. ``additive`` and ``cbf`` keep the plain
env's bounds: nothing in them bounds the speed.

Observations gain, at the end of the base layout: ``setpoint`` (n,), ``q^o_i - q_i``, and under
the banked set-point rule ``bank`` (1,), the bank's fill ``B_i / capacity_i``, in set-point mode;
``tank`` (1,), the tank's fill ``T_i / Tbar_i``, in tank mode. ``info[agent]`` gains
``shield_active`` (the shield overrode the policy at some kernel step: the set-point rule held the
set-point back from its target, which is its normal operation; the tank scaled a non-zero
``u^L`` back; the additive filter's avoidance term acted or its clip bound),
``shield_delta`` (the largest override: metres of set-point held back; ``(1 - s) ||u^L|| / mu``;
``||u - u^L|| / mu``), ``certified`` (the reset's certificate, and ``W`` has kept below the barrier
since), ``w_increase`` (the largest ``W(t) - W(0)`` so far in the episode, ``W = V + banks`` of
eq. (18) for the set-point shield: the discrete error the margin must cover),
``w_step_increase`` (the largest one-step increase) and ``tank`` (tank mode) or ``bank``
(set-point mode, banked rule), the level. ``cbf`` tracks no energy, so it reports no
``w_increase``/``w_step_increase``; its ``shield_active`` means the QP moved ``u^L`` (a barrier row
or the ball bound) or was infeasible, ``shield_delta`` is ``||u - u^L|| / mu`` (the fallback's
included), and it adds ``cbf_infeasible`` (the number of this environment step's kernel steps in
which the agent's QP was infeasible, or a neighbour was already within r, so that it braked
instead) and ``cbf_infeasible_total`` (the same, summed over the episode so far). ``reset``
returns every one of these keys too, with the values of "nothing yet": no override (False, 0.0),
no increase of ``W`` (0.0), no infeasible QP (0), the reset's ``certified`` and the initial tank
or bank level.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils import BaseParallelWrapper

from lagav_env.certificate import Certificate
from lagav_env.control.faults import is_perfect
from lagav_env.env import LagavParallelEnv
from lagav_env.sensing import ObservationLayout
from lagav_env.shield_modes import MODE_ONLY_OPTIONS, SHIELD_MODES
from lagav_env.shielding import (
    CBF_CAVEAT,
    DEFAULT_MARGIN,
    DEFAULT_REFILL,
    NO_CERTIFICATE,
    SENSING_KEYS,
    CertificateWarning,
    ConditionalGuarantee,
    checked_options,
    clip_into,
    clipped_message,
    extra_observation,
    kernel_inputs,
    lost_certificate,
    observation_bounds,
    robust_reserve,
    sensing_premises,
    shield_config,
    shield_infos,
    start_certificate,
)
from lagav_env.state import CBF_INFEASIBLE, MAX_DV, MAX_EXCESS, WINDOW_COLUMNS

__all__ = [
    "CBF_CAVEAT",
    "DEFAULT_MARGIN",
    "DEFAULT_REFILL",
    "MODE_ONLY_OPTIONS",
    "NO_CERTIFICATE",
    "SENSING_KEYS",
    "SHIELD_MODES",
    "CertificateWarning",
    "ConditionalGuarantee",
    "ShieldedEnv",
    "shield",
]


class ShieldedEnv(BaseParallelWrapper):
    """A :class:`~lagav_env.env.LagavParallelEnv` whose actions pass through a shield (see module)."""

    def __init__(self, env: LagavParallelEnv, mode: str, strict: bool = False, **options: Any):
        """``options``: those of :func:`shield` (:func:`lagav_env.shielding.shield_config` checks them)."""
        if not isinstance(env, LagavParallelEnv):
            raise TypeError(
                f"shield() wraps a lagav_env.LagavParallelEnv itself (not another wrapper), got "
                f"{type(env).__name__}; apply other wrappers around the shielded env"
            )
        if mode in SHIELD_MODES and env.action_mode != "unit":
            raise ValueError(
                f"the shield defines its own actions in [-1, 1]^n; create the env with action_mode='unit', "
                f"not {env.action_mode!r}"
            )
        params = env.scenario.params
        config = shield_config(params, env.method, mode, strict, **checked_options(options))
        super().__init__(env)
        #: The checked options and what follows from them (:class:`lagav_env.shielding.ShieldConfig`).
        self.config = config
        #: What the shield's pair terms read (:func:`lagav_env.control.faults.sensor_faults`); its
        #: seed is drawn per episode from the env's generator.
        self.sensor = config.sensor
        #: Whether the certificate carries the robust margin for ``sensor`` (:mod:`lagav_env.robust`).
        self.robust = config.robust
        self._sensor = self.sensor
        #: The mode's description (:class:`lagav_env.shield_modes.ShieldMode`).
        self.spec = config.spec
        self.shield_mode = mode
        #: What an action sets: ``"waypoint"`` or ``"force"``; whether the kernel adds the
        #: avoidance term and the damping to the policy's force.
        self.action_kind, self.adds_avoidance = config.spec.action_kind, config.spec.adds_avoidance
        self.strict, self.margin, self.refill = config.strict, config.margin, config.refill
        self.waypoint_range = config.waypoint_range
        #: The gain of the CBF-QP's class-K function ``gamma h^3`` (cbf only, else None).
        self.cbf_gamma = config.cbf_gamma
        #: Newtons per unit of action, per agent, in the force modes (None for setpoint); the
        #: actions are norm-saturated to the unit ball, so this is also the largest force asked for.
        self.force_scale = self.force_limit = config.force_scale
        #: The energy store the observation and info report (``"bank"``, ``"tank"`` or None).
        self.store = config.store
        self.banked = self.store == "bank"
        self.layout = ObservationLayout(env.layout.fields + config.extra_fields)
        self.observation_bounds = observation_bounds(config, env.observation_bounds, params)
        self._obs_low, self._obs_high = self.layout.bounds(self.observation_bounds)
        self._obs_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        self._warned = False
        self._warned_clip = False
        self.certificate: Certificate | ConditionalGuarantee | None = None
        self.certified = False
        self.tank_cap = np.zeros(params.N)
        self._infeasible_total = np.zeros(params.N, dtype=np.int64)

    # -- the API ----------------------------------------------------------------------------------

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @property
    def possible_agents(self) -> list[str]:
        return self.env.possible_agents

    @property
    def num_steps(self) -> int:
        return self.env.num_steps

    def observation_space(self, agent: str) -> spaces.Box:
        self.env.observation_space(agent)  # checks the name
        return self._obs_space

    def observation_layout(self, agent: str | None = None) -> dict[str, slice]:
        if agent is not None:
            self.env.observation_space(agent)
        return self.layout.slices()

    def reset(self, seed: int | None = None, options: Mapping | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        env = self.env
        state = env._state
        perfect = is_perfect(self.sensor)
        self._sensor = (
            self.sensor if perfect else self.sensor._replace(seed=int(env.np_random.integers(2**63)))
        )
        state.start_sensing(self.sensor.delay)
        params, kernel_dt = env.scenario.params, env.dt / env.substeps
        reserve = robust_reserve(self.config, params, kernel_dt, env.max_cycles * env.dt)
        premises = (
            None if perfect or not self.spec.certified else sensing_premises(self.config, params, kernel_dt)
        )
        self.certificate, problems = start_certificate(
            self.config, env.scenario, state.q, state.v, state.store, state.store_cap, reserve, premises
        )
        if self.store == "tank":
            self.tank_cap = state.store_cap.copy()
        self._infeasible_total[:] = 0
        self.certified = self.certificate is not None and self.certificate.collision_free
        for why in problems:
            self._report_uncertified(why)
        self._add_infos(infos, np.zeros((env.N, WINDOW_COLUMNS)), 0.0, 0.0)
        return self._observe(observations), infos

    def step(self, actions: Mapping[str, Any]):
        env = self.env
        a = env._stack_actions(actions)  # checks the phase and the actions first
        env._advance(self._cfg, **kernel_inputs(self.config, env._state.q, a), sensor=self._sensor)
        observations, rewards, terminations, truncations, infos = env._conclude()
        window, diag = env._diag.window, env._diag.diag
        if self.certified:
            why = lost_certificate(self.certificate, diag, env._state.t)
            if why is not None:
                self.certified = False  # the discrete increase of W used up the margin
                self._report_uncertified(why)
        self._infeasible_total += window[:, CBF_INFEASIBLE].astype(np.int64)
        self._add_infos(infos, window, diag[MAX_EXCESS], diag[MAX_DV])
        return self._observe(observations), rewards, terminations, truncations, infos

    # -- internals ----------------------------------------------------------------------------------

    @property
    def _cfg(self):
        return self.config.cfg

    def _add_infos(self, infos: dict[str, dict], window: np.ndarray, w_increase: float, w_step: float):
        """Add the shield's keys to each agent's info from the step's per-agent ``window`` (zeros at
        reset, so the keys and their types are the same at reset and at every step)."""
        env = self.env
        arrays = shield_infos(
            self.config, window, self.certified, self._infeasible_total, w_increase, w_step, env._state.store
        )
        for agent, info in infos.items():
            i = env.agent_name_mapping[agent]
            info.update({key: value[i].item() for key, value in arrays.items()})

    def _report_uncertified(self, why: str) -> None:
        """``strict``: end the episode and raise; otherwise warn once (``info["certified"]`` tells)."""
        message = f"{self.shield_mode} shield: {why}; the episode runs without a proof"
        if self.strict:
            self.env.agents = []  # no step of an unproved episode
            raise ValueError(message)
        if not self._warned:
            warnings.warn(message + " (warned once; see info['certified'])", CertificateWarning, stacklevel=3)
            self._warned = True

    def _observe(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        env = self.env
        if not self.config.extra_fields:
            return observations
        state = env._state
        extra = extra_observation(self.config, state.q, state.qo, state.store, state.store_cap)
        joined = {
            a: np.concatenate([obs, extra[env.agent_name_mapping[a]].astype(np.float32)])
            for a, obs in observations.items()
        }
        if self.spec.certified:  # only these bound the speeds
            fast = np.abs(state.v).max(initial=0.0) > self.observation_bounds["velocity"][1]
            if fast or env.obs_noise > 0:  # else every entry is within its bounds: no per-agent check
                for obs in joined.values():
                    field = clip_into(obs, self._obs_low, self._obs_high, self.layout)
                    if field is not None:
                        self._warn_clipped(field)
        return joined

    def _warn_clipped(self, field: str) -> None:
        """Only a start that Prop. 4.4 does not cover (a speed above eta: the reset reported it
        uncertified) gets an observation outside the space. Warns once."""
        if not self._warned_clip:
            self._warned_clip = True
            warnings.warn(clipped_message(field, self.observation_bounds), CertificateWarning, stacklevel=4)


def shield(env: LagavParallelEnv, mode: str = "tank", strict: bool = False, **options: Any) -> ShieldedEnv:
    """Wrap ``env`` in the shield ``mode`` (:data:`SHIELD_MODES`); see :mod:`lagav_env.shield`.

    Options: ``waypoint_range`` (m, setpoint; default R), ``tank_size`` (one number or N, tank;
    default sized at every reset by :func:`~lagav_env.certificate.size_tanks` with ``margin``),
    ``margin`` (default 0.1), ``refill`` (setpoint, tank: the share of the damping's dissipation
    that refills a bank or tank, default 1),
    ``cbf_gamma`` (cbf; the gain of the class-K function in ``h' >= -gamma h^3``, s/m^2; default
    1e-3, see :data:`lagav_env.control.cbf.DEFAULT_GAMMA`; the reference's value is 1),
    ``sensing`` (a mapping of fault bounds read by every pair term: ``noise`` m, ``vel_noise`` m/s,
    ``delay`` kernel steps, ``dropout`` probability; :mod:`lagav_env.control.faults`) and ``robust``
    (setpoint, tank: certify with the robust margin for those bounds over the episode's horizon,
    :mod:`lagav_env.robust`; without it imperfect sensing is never certified).
    """
    return ShieldedEnv(env, mode, strict, **options)
