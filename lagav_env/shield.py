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

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils import BaseParallelWrapper

from lagav_env import checks
from lagav_env.certificate import (
    Certificate,
    certify,
    size_tanks,
    tank_certificate,
    tank_sizes,
    with_sensing,
)
from lagav_env.control.cbf import DEFAULT_GAMMA, cbf_forces, qp_scratch
from lagav_env.control.faults import is_perfect, sensor_faults
from lagav_env.env import LagavParallelEnv
from lagav_env.robust import fault_premises, fault_reserve
from lagav_env.saturation import saturate
from lagav_env.sensing import ObservationLayout
from lagav_env.shield_modes import MODE_ONLY_OPTIONS, SHIELD_MODES, SHIELD_MODES_BY_NAME
from lagav_env.state import (
    CBF_INFEASIBLE,
    MAX_DV,
    MAX_EXCESS,
    SHIELD_ACTIVE,
    SHIELD_DELTA,
    W_START,
    WINDOW_COLUMNS,
    kernel_config,
)

#: What the ``cbf`` shield's report says first: its guarantee is conditional.
CBF_CAVEAT = "CBF: safe only while every QP is feasible; feasibility under ||u|| <= mu is not guaranteed"
#: Default share of the damping's dissipation that refills a tank (rho, docs/design.md#tank-sizing).
#: With 1, W is constant in continuous time (still W(t) <= W(0)): a tank gets back what the damping takes
#: from the motion it paid for, so agents can travel any distance on a fixed budget; below 1 every
#: metre drains it. Measured (one agent, the tank of the N = 8 circle, mu = 200 N, kappa = 1, 40 m
#: to go): 0.5 stalls after 18 m, 0.9 arrives with a third of its tank left, 1 with all of it.
DEFAULT_REFILL = 1.0
#: Default relative margin of the certificate (covers the discrete increase of W).
DEFAULT_MARGIN = 0.1


class CertificateWarning(UserWarning):
    """The shield's certificate does not hold for an initial state: the episode runs unproved."""


@dataclass(frozen=True)
class ConditionalGuarantee:
    """The ``cbf`` shield's account of an initial state: no certificate, a condition.

    The pairwise barriers ``h_ij`` stay non-negative, so no pair comes within r, in continuous
    time, provided every agent's QP is feasible at every instant and ``h_ij >= 0`` whenever a
    neighbour enters the sensing radius; nothing bounds the force needed under ``||u|| <= mu``, so
    nothing can be certified at a reset. ``min_barrier`` is the smallest ``h_ij(0)`` over the
    pairs within R (``inf``: none; ``-inf``: a pair already within r).
    """

    min_barrier: float
    gamma: float
    name: str = "CBF-QP (Wang, Ames, Egerstedt 2017)"

    @property
    def collision_free(self) -> bool:
        """Never proved: feasibility of the QPs is not guaranteed."""
        return False

    @property
    def failed_premises(self) -> tuple[str, ...]:
        return ("every QP feasible (not guaranteed under ||u|| <= mu)",)

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "min_barrier": self.min_barrier,
            "gamma": self.gamma,
            "collision_free": False,
            "failed_premises": list(self.failed_premises),
        }

    def report(self) -> str:
        """A short human-readable account."""
        return "\n".join(
            [
                CBF_CAVEAT,
                f"h_ij(0) >= 0 for every pair within R ? {self.min_barrier >= 0} "
                f"(smallest h_ij(0) = {self.min_barrier:.4g} m/s; gamma = {self.gamma:g})",
                f"verdict: NOT certified by {self.name}",
            ]
        )


#: The keys of the ``sensing`` option: :func:`lagav_env.control.faults.sensor_faults`'s bounds.
SENSING_KEYS = frozenset({"noise", "vel_noise", "delay", "dropout"})
#: Why a mode without a certificate cannot be strict.
NO_CERTIFICATE = {
    "additive": "no guarantee: it bounds the force, not the energy that brings agents together",
    "cbf": CBF_CAVEAT,
}


class ShieldedEnv(BaseParallelWrapper):
    """A :class:`~lagav_env.env.LagavParallelEnv` whose actions pass through a shield (see module)."""

    def __init__(
        self,
        env: LagavParallelEnv,
        mode: str,
        strict: bool = False,
        waypoint_range: float | None = None,
        tank_size: float | np.ndarray | None = None,
        margin: float = DEFAULT_MARGIN,
        refill: float = DEFAULT_REFILL,
        cbf_gamma: float | None = None,
        sensing: Mapping | None = None,
        robust: bool | None = None,
    ):
        if not isinstance(env, LagavParallelEnv):
            raise TypeError(
                f"shield() wraps a lagav_env.LagavParallelEnv itself (not another wrapper), got "
                f"{type(env).__name__}; apply other wrappers around the shielded env"
            )
        if mode not in SHIELD_MODES:
            raise ValueError(f"unknown shield mode {mode!r}; modes: {sorted(SHIELD_MODES)}")
        if env.action_mode != "unit":
            raise ValueError(
                f"the shield defines its own actions in [-1, 1]^n; create the env with action_mode='unit', "
                f"not {env.action_mode!r}"
            )
        spec = SHIELD_MODES_BY_NAME[mode]
        strict = checks.flag("strict", strict)
        if strict and not spec.certified:
            raise ValueError(
                f"the {mode} shield has no certificate ({NO_CERTIFICATE[mode]}), so strict=True cannot hold; "
                "use 'setpoint' or 'tank'"
            )
        margin = checks.in_range(
            "margin",
            margin,
            0,
            1,
            low_open=True,
            high_open=True,
            note="(it covers the discrete increase of W)",
        )
        refill = checks.in_range(
            "refill", refill, 0, 1, note="(the share of dissipation that refills a tank or bank)"
        )
        given = {
            "waypoint_range": waypoint_range,
            "tank_size": tank_size,
            "cbf_gamma": cbf_gamma,
            "robust": robust,
        }
        for option, modes in MODE_ONLY_OPTIONS.items():
            if mode not in modes and given[option] is not None:
                raise ValueError(f"{option} applies to the {' and '.join(map(repr, modes))} shield only")
        if sensing is not None and not isinstance(sensing, Mapping):
            raise ValueError(
                f"sensing must be a mapping with keys from {sorted(SENSING_KEYS)}, got {sensing!r}"
            )
        unknown = sorted(set(sensing or ()) - SENSING_KEYS, key=str)
        if unknown:
            raise ValueError(f"unknown sensing option(s) {unknown}; allowed: {sorted(SENSING_KEYS)}")
        robust = robust is not None and checks.flag("robust", robust)
        super().__init__(env)
        #: What the shield's pair terms read (:func:`lagav_env.control.faults.sensor_faults`); its
        #: seed is drawn per episode from the env's generator.
        self.sensor = sensor_faults(**(sensing or {}))
        #: Whether the certificate carries the robust margin for ``sensor`` (:mod:`lagav_env.robust`).
        self.robust = robust
        self._sensor = self.sensor
        #: The mode's description (:class:`lagav_env.shield_modes.ShieldMode`).
        self.spec = spec
        self.shield_mode = mode
        #: What an action sets: ``"waypoint"`` or ``"force"``; whether the kernel adds the
        #: avoidance term and the damping to the policy's force.
        self.action_kind, self.adds_avoidance = spec.action_kind, spec.adds_avoidance
        self.strict = strict
        self.margin = margin
        self.refill = refill
        params = env.scenario.params
        self.waypoint_range = None
        if mode == "setpoint":
            self.waypoint_range = checks.positive(
                "waypoint_range", params.R if waypoint_range is None else waypoint_range, note="(m)"
            )
        self._tank_size = None if tank_size is None else tank_sizes(params, tank_size)
        #: The gain of the CBF-QP's class-K function ``gamma h^3`` (cbf only, else None).
        self.cbf_gamma = None
        if mode == "cbf":
            self.cbf_gamma = checks.positive("cbf_gamma", DEFAULT_GAMMA if cbf_gamma is None else cbf_gamma)
        gamma = DEFAULT_GAMMA if self.cbf_gamma is None else self.cbf_gamma
        self._cfg = kernel_config(params, env.method, spec.kernel_mode, self.refill, gamma)
        #: Newtons per unit of action, per agent, in the force modes (None for setpoint); the
        #: actions are norm-saturated to the unit ball, so this is also the largest force asked for.
        self.force_scale = None if spec.force_scale is None else spec.force_scale(params)
        self.force_limit = self.force_scale
        #: The energy store the observation and info report (``"bank"``, ``"tank"`` or None).
        self.store = spec.store_for(params)
        self.banked = self.store == "bank"
        extra = (("setpoint", (env.n,)),) if spec.action_kind == "waypoint" else ()
        extra += ((self.store, (1,)),) if self.store else ()
        #: Whether the observation gains fields beyond the plain env's (the set-point offset, a store's fill).
        self._extends_observation = bool(extra)
        self.layout = ObservationLayout(env.layout.fields + extra)
        self.observation_bounds = dict(env.observation_bounds)
        if spec.certified:
            eta = max(agent.eta for agent in params.agents)  # Prop. 4.4: ||q_i'|| <= eta_i
            self.observation_bounds.update(velocity=(-eta, eta), neighbors_vel=(-2 * eta, 2 * eta))
        if self.store:
            self.observation_bounds[self.store] = (0.0, 1.0)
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
        scenario = env.scenario
        perfect = is_perfect(self.sensor)
        self._sensor = (
            self.sensor if perfect else self.sensor._replace(seed=int(env.np_random.integers(2**63)))
        )
        env._state.start_sensing(self.sensor.delay)
        self.certificate = self._certificate(scenario, self._fault_reserve())
        if self.spec.certified and not perfect:
            self.certificate = with_sensing(self.certificate, self._sensing_premises())
        self._infeasible_total[:] = 0
        self.certified = self.certificate is not None and self.certificate.collision_free
        if self.spec.certified and not self.certified:
            self._report_uncertified(
                f"the certificate does not hold for this initial state (failed: "
                f"{', '.join(self.certificate.failed_premises) or 'the barrier inequality'}; W(0) = "
                f"{self.certificate.V0:.4f} against the barrier {self.certificate.sharp.rhs:.4f})"
            )
        self._add_infos(infos, np.zeros((env.N, WINDOW_COLUMNS)), 0.0, 0.0)
        return self._observe(observations), infos

    def step(self, actions: Mapping[str, Any]):
        env = self.env
        a = env._stack_actions(actions)
        a = saturate(a)  # into the unit ball, the direction kept
        if self.action_kind == "waypoint":
            env._advance(self._cfg, goal=env._state.q + self.waypoint_range * a, sensor=self._sensor)
        else:
            env._advance(self._cfg, u_ext=self.force_scale[:, None] * a, sensor=self._sensor)
        observations, rewards, terminations, truncations, infos = env._conclude()
        window, diag = env._diag.window, env._diag.diag
        if self.certified and diag[W_START] + diag[MAX_EXCESS] >= self.certificate.sharp.rhs:
            self.certified = False  # the discrete increase of W used up the margin
            self._report_uncertified(
                f"W(0) = {diag[W_START]:.4f} plus its discrete increase {diag[MAX_EXCESS]:.4g} reached "
                f"the barrier {self.certificate.sharp.rhs:.4f} at t = {env._state.t:.2f} s; enlarge margin "
                "or shorten dt"
            )
        self._infeasible_total += window[:, CBF_INFEASIBLE].astype(np.int64)
        self._add_infos(infos, window, diag[MAX_EXCESS], diag[MAX_DV])
        return self._observe(observations), rewards, terminations, truncations, infos

    # -- internals ----------------------------------------------------------------------------------

    def _certificate(self, scenario, reserve: float) -> Certificate | ConditionalGuarantee | None:
        """The mode's certificate for the reset's start (the tank mode fills its tanks first)."""
        if self.shield_mode == "setpoint":
            return certify(scenario, reserve=reserve)
        if self.shield_mode == "tank":
            state = self.env._state
            self.tank_cap = self._size_tanks(scenario, reserve)
            state.store[:] = self.tank_cap
            state.store_cap[:] = self.tank_cap
            return tank_certificate(scenario, self.tank_cap, reserve)
        if self.shield_mode == "cbf":
            return ConditionalGuarantee(self._initial_barrier(), self.cbf_gamma)
        return None

    def _add_infos(self, infos: dict[str, dict], window: np.ndarray, w_increase: float, w_step: float):
        """Add the shield's keys to each agent's info from the step's per-agent ``window`` (zeros at
        reset, so the keys and their types are the same at reset and at every step)."""
        env = self.env
        for agent, info in infos.items():
            i = env.agent_name_mapping[agent]
            info["shield_active"] = bool(window[i, SHIELD_ACTIVE] > 0)
            info["shield_delta"] = float(window[i, SHIELD_DELTA])
            info["certified"] = self.certified
            if not self.spec.tracks_energy:  # no energy to report (cbf); the QPs that failed instead
                info["cbf_infeasible"] = int(window[i, CBF_INFEASIBLE])
                info["cbf_infeasible_total"] = int(self._infeasible_total[i])
                continue
            info["w_increase"] = float(w_increase)
            info["w_step_increase"] = float(w_step)
            if self.store:
                info[self.store] = float(env._state.store[i])

    def _initial_barrier(self) -> float:
        """The smallest ``h_ij`` over the pairs within R at the current state (the CBF-QP's own)."""
        state, params = self.env._state, self.env.scenario.params
        N, n = state.q.shape
        keep, sub, work = qp_scratch(N)
        ag, status, forces = params.kernel, np.empty(N, dtype=np.int64), np.empty((N, n))
        h_min = cbf_forces(
            state.q, state.v, np.zeros((N, n)), ag.mu, ag.vp[:, 0], params.R, params.r, self.cbf_gamma, 1.0,
            forces, status, np.empty((N, n)), np.empty(N), keep, sub, work, np.empty(n), np.empty(n),
        )  # fmt: skip
        return float(h_min)

    def _fault_reserve(self) -> float:
        """The robust margin for the episode's horizon (0 without ``robust`` or with a margin-free
        fault, whose premise then fails instead)."""
        env = self.env
        if not self.robust:
            return 0.0
        reserve = fault_reserve(
            env.scenario.params, self.sensor, env.dt / env.substeps, self.refill, env.max_cycles * env.dt
        )
        return reserve if math.isfinite(reserve) else 0.0

    def _sensing_premises(self) -> dict[str, bool]:
        """Imperfect sensing: the robust margin's premises, or the plain fact that there is none."""
        if not self.robust:
            return {"perfect sensing (or robust=True, with bounded faults)": False}
        env = self.env
        return fault_premises(env.scenario.params, self.sensor, env.dt / env.substeps)

    def _size_tanks(self, scenario, reserve: float) -> np.ndarray:
        if self._tank_size is not None:
            return self._tank_size.copy()
        try:
            return size_tanks(scenario, self.margin, reserve)
        except ValueError as err:
            self._report_uncertified(f"{err}; tanks left empty")
            return np.zeros(scenario.params.N)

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
        if not self._extends_observation:
            return observations
        state = env._state
        parts = [state.qo - state.q] if self.action_kind == "waypoint" else []
        if self.store:  # the store's fill
            fill = np.divide(state.store, state.store_cap, out=np.zeros(env.N), where=state.store_cap > 0)
            parts.append(fill[:, None])
        extra = np.concatenate(parts, axis=1)
        joined = {
            a: np.concatenate([obs, extra[env.agent_name_mapping[a]].astype(np.float32)])
            for a, obs in observations.items()
        }
        if self.spec.certified:  # only these bound the speeds
            fast = np.abs(env._state.v).max(initial=0.0) > self.observation_bounds["velocity"][1]
            if fast or env.obs_noise > 0:  # else every entry is within its bounds: no per-agent check
                for obs in joined.values():
                    outside = (obs < self._obs_low) | (obs > self._obs_high)
                    if outside.any():
                        self._clip(obs, outside)
        return joined

    def _clip(self, obs: np.ndarray, outside: np.ndarray) -> None:
        """Clip ``obs`` into the space; only a start that Prop. 4.4 does not cover (a speed above
        eta: the reset reported it uncertified) gets here. Warns once."""
        if not self._warned_clip:
            self._warned_clip = True
            field = next(name for name, s in self.layout.slices().items() if outside[s].any())
            warnings.warn(
                f"observation field {field!r} left its bounds {self.observation_bounds[field]} (a speed "
                "above Prop. 4.4's eta, from an uncertified start); clipped into the observation space "
                "(warned once)",
                CertificateWarning,
                stacklevel=4,
            )
        np.clip(obs, self._obs_low, self._obs_high, out=obs)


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
    allowed = {"waypoint_range", "tank_size", "margin", "refill", "cbf_gamma", "sensing", "robust"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(f"unknown shield option(s) {unknown}; allowed: {sorted(allowed)}")
    return ShieldedEnv(env, mode, strict, **options)
