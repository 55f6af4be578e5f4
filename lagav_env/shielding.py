"""What a shield does, whatever shell runs it: its checked options, the certificate of each
episode's start, the kernel inputs of an action, and the observation fields and info keys it adds.

:class:`lagav_env.shield.ShieldedEnv` (one swarm, PettingZoo) and :class:`lagav_env.batch.SwarmBatch`
(B swarms, arrays) both call these functions, so a shielded swarm is the same episode in either.
The modes themselves are described in :mod:`lagav_env.shield_modes`; the guarantees in
:mod:`lagav_env.shield`. Arrays may carry leading batch axes ``(..., N, ...)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lagav_env import checks
from lagav_env.certificate import Certificate, certify, size_tanks, tank_certificate, tank_sizes, with_sensing
from lagav_env.control.cbf import DEFAULT_GAMMA, cbf_forces, qp_scratch
from lagav_env.control.faults import Sensor, sensor_faults
from lagav_env.params import SwarmParams
from lagav_env.robust import fault_premises, fault_reserve
from lagav_env.saturation import saturate
from lagav_env.scenario import Scenario
from lagav_env.sensing import ObservationLayout
from lagav_env.shield_modes import MODE_ONLY_OPTIONS, SHIELD_MODES, SHIELD_MODES_BY_NAME, ShieldMode
from lagav_env.state import (
    CBF_INFEASIBLE,
    MAX_EXCESS,
    SHIELD_ACTIVE,
    SHIELD_DELTA,
    W_START,
    KernelConfig,
    kernel_config,
    store_fill,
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
#: The keys of the ``sensing`` option: :func:`lagav_env.control.faults.sensor_faults`'s bounds.
SENSING_KEYS = frozenset({"noise", "vel_noise", "delay", "dropout"})
#: Why a mode without a certificate cannot be strict.
NO_CERTIFICATE = {
    "additive": "no guarantee: it bounds the force, not the energy that brings agents together",
    "cbf": CBF_CAVEAT,
}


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


@dataclass(frozen=True)
class ShieldConfig:
    """A shield's checked options (:func:`shield_config`) and what follows from them for one set of
    agents: the kernel's configuration ``cfg``, the newtons per unit of action ``force_scale``
    (force modes; None for ``setpoint``), the ``store`` reported (``"bank"``, ``"tank"`` or None)
    and the observation fields ``extra_fields`` appended to the plain env's."""

    spec: ShieldMode
    strict: bool
    margin: float
    refill: float
    waypoint_range: float | None
    tank_size: np.ndarray | None
    cbf_gamma: float | None
    sensor: Sensor
    robust: bool
    cfg: KernelConfig
    force_scale: np.ndarray | None
    store: str | None
    extra_fields: tuple[tuple[str, tuple[int, ...]], ...]

    @property
    def mode(self) -> str:
        return self.spec.name


#: The options of :func:`lagav_env.shield` (:func:`shield_config`'s keywords), each mode's or shared.
SHIELD_OPTIONS = ("waypoint_range", "tank_size", "margin", "refill", "cbf_gamma", "sensing", "robust")


def checked_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` as a dict, or ``ValueError`` naming the keys that are not :data:`SHIELD_OPTIONS`."""
    unknown = sorted(set(options) - set(SHIELD_OPTIONS), key=str)
    if unknown:
        raise ValueError(f"unknown shield option(s) {unknown}; allowed: {sorted(SHIELD_OPTIONS)}")
    return dict(options)


def shield_config(
    params: SwarmParams,
    method: str,
    mode: str,
    strict: bool = False,
    waypoint_range: float | None = None,
    tank_size: float | np.ndarray | None = None,
    margin: float = DEFAULT_MARGIN,
    refill: float = DEFAULT_REFILL,
    cbf_gamma: float | None = None,
    sensing: Mapping | None = None,
    robust: bool | None = None,
) -> ShieldConfig:
    """Check the options of :func:`lagav_env.shield` for the agents ``params`` integrated by
    ``method``; an unknown mode, an option of another mode or a value outside its range raises
    ``ValueError`` saying what is allowed."""
    if mode not in SHIELD_MODES:
        raise ValueError(f"unknown shield mode {mode!r}; modes: {sorted(SHIELD_MODES)}")
    spec = SHIELD_MODES_BY_NAME[mode]
    strict = checks.flag("strict", strict)
    if strict and not spec.certified:
        raise ValueError(
            f"the {mode} shield has no certificate ({NO_CERTIFICATE[mode]}), so strict=True cannot hold; "
            "use 'setpoint' or 'tank'"
        )
    margin = checks.in_range(
        "margin", margin, 0, 1, low_open=True, high_open=True, note="(it covers the discrete increase of W)"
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
        raise ValueError(f"sensing must be a mapping with keys from {sorted(SENSING_KEYS)}, got {sensing!r}")
    unknown = sorted(set(sensing or ()) - SENSING_KEYS, key=str)
    if unknown:
        raise ValueError(f"unknown sensing option(s) {unknown}; allowed: {sorted(SENSING_KEYS)}")
    if mode == "setpoint":
        waypoint_range = checks.positive(
            "waypoint_range", params.R if waypoint_range is None else waypoint_range, note="(m)"
        )
    if mode == "cbf":
        cbf_gamma = checks.positive("cbf_gamma", DEFAULT_GAMMA if cbf_gamma is None else cbf_gamma)
    store = spec.store_for(params)
    extra = (("setpoint", (params.n,)),) if spec.action_kind == "waypoint" else ()
    extra += ((store, (1,)),) if store else ()
    return ShieldConfig(
        spec=spec,
        strict=strict,
        margin=margin,
        refill=refill,
        waypoint_range=waypoint_range,
        tank_size=None if tank_size is None else tank_sizes(params, tank_size),
        cbf_gamma=cbf_gamma,
        sensor=sensor_faults(**(sensing or {})),
        robust=robust is not None and checks.flag("robust", robust),
        cfg=kernel_config(
            params, method, spec.kernel_mode, refill, DEFAULT_GAMMA if cbf_gamma is None else cbf_gamma
        ),
        force_scale=None if spec.force_scale is None else spec.force_scale(params),
        store=store,
        extra_fields=extra,
    )


def observation_bounds(config: ShieldConfig, bounds: Mapping, params: SwarmParams) -> dict:
    """The plain env's ``bounds`` with the shield's: under a certified mode Prop. 4.4's speeds
    (``velocity`` in ``[-eta, eta]``, ``neighbors_vel`` in ``[-2 eta, 2 eta]``, eta the largest
    ``AgentParams.eta``), and a store's fill in [0, 1]."""
    bounds = dict(bounds)
    if config.spec.certified:
        eta = max(agent.eta for agent in params.agents)
        bounds.update(velocity=(-eta, eta), neighbors_vel=(-2 * eta, 2 * eta))
    if config.store:
        bounds[config.store] = (0.0, 1.0)
    return bounds


def robust_reserve(config: ShieldConfig, params: SwarmParams, kernel_dt: float, horizon: float) -> float:
    """The robust margin for an episode of ``horizon`` seconds (0 without ``robust`` or with a
    margin-free fault, whose premise then fails instead)."""
    if not config.robust:
        return 0.0
    reserve = fault_reserve(params, config.sensor, kernel_dt, config.refill, horizon)
    return reserve if math.isfinite(reserve) else 0.0


def sensing_premises(config: ShieldConfig, params: SwarmParams, kernel_dt: float) -> dict[str, bool]:
    """Imperfect sensing: the robust margin's premises, or the plain fact that there is none."""
    if not config.robust:
        return {"perfect sensing (or robust=True, with bounded faults)": False}
    return fault_premises(params, config.sensor, kernel_dt)


def start_certificate(
    config: ShieldConfig, scenario: Scenario, q: np.ndarray, v: np.ndarray, store: np.ndarray,
    store_cap: np.ndarray, reserve: float, premises: Mapping[str, bool] | None = None,
) -> tuple[Certificate | ConditionalGuarantee | None, list[str]]:  # fmt: skip
    """The mode's certificate for an episode's start ``q``, ``v`` (N, n) of ``scenario``, and what
    keeps it from being certified, in the order it happened (empty if certified, or if the mode has
    no certificate to fail).

    The tank mode sizes its tanks first (``config.tank_size``, or :func:`size_tanks` with the
    margin; left empty when sizing fails) and fills ``store`` and ``store_cap`` (N,) with them.
    ``premises``: the sensing premises under imperfect sensing (:func:`sensing_premises`), which a
    certified mode's certificate needs too."""
    mode, problems = config.mode, []
    if mode == "cbf":
        return ConditionalGuarantee(
            initial_barrier(q, v, scenario.params, config.cbf_gamma), config.cbf_gamma
        ), []
    if mode == "setpoint":
        certificate = certify(scenario, reserve=reserve)
    elif mode == "tank":
        if config.tank_size is not None:
            cap = config.tank_size.copy()
        else:
            try:
                cap = size_tanks(scenario, config.margin, reserve)
            except ValueError as err:
                cap = np.zeros(scenario.params.N)
                problems.append(f"{err}; tanks left empty")
        store[:] = cap
        store_cap[:] = cap
        certificate = tank_certificate(scenario, cap, reserve)
    else:
        return None, []
    if premises is not None:
        certificate = with_sensing(certificate, premises)
    if not certificate.collision_free:
        problems.append(
            f"the certificate does not hold for this initial state (failed: "
            f"{', '.join(certificate.failed_premises) or 'the barrier inequality'}; W(0) = "
            f"{certificate.V0:.4f} against the barrier {certificate.sharp.rhs:.4f})"
        )
    return certificate, problems


def initial_barrier(q: np.ndarray, v: np.ndarray, params: SwarmParams, gamma: float) -> float:
    """The smallest CBF barrier ``h_ij`` over the pairs within R at the state ``q``, ``v`` (N, n)."""
    N, n = q.shape
    keep, sub, work = qp_scratch(N)
    ag, status, forces = params.kernel, np.empty(N, dtype=np.int64), np.empty((N, n))
    h_min = cbf_forces(
        q, v, np.zeros((N, n)), ag.mu, ag.vp[:, 0], params.R, params.r, gamma, 1.0,
        forces, status, np.empty((N, n)), np.empty(N), keep, sub, work, np.empty(n), np.empty(n),
    )  # fmt: skip
    return float(h_min)


def reached_barrier(diag: np.ndarray, barrier) -> np.ndarray | bool:
    """Whether ``W(0)`` plus its discrete increase so far has reached ``barrier``, for run
    diagnostics ``diag`` (7,) or a batch of them (B, 7) against barriers (B,)."""
    return diag[..., W_START] + diag[..., MAX_EXCESS] >= barrier


def lost_certificate(certificate: Certificate, diag: np.ndarray, t: float) -> str | None:
    """Why a certified episode stops being certified after a step with the run diagnostics
    ``diag``: :func:`reached_barrier` at the certificate's barrier (else None)."""
    if not reached_barrier(diag, certificate.sharp.rhs):
        return None
    return (
        f"W(0) = {diag[W_START]:.4f} plus its discrete increase {diag[MAX_EXCESS]:.4g} reached the barrier "
        f"{certificate.sharp.rhs:.4f} at t = {t:.2f} s; enlarge margin or shorten dt"
    )


def kernel_inputs(config: ShieldConfig, q: np.ndarray, actions: np.ndarray) -> dict[str, np.ndarray]:
    """The kernel's inputs for ``actions`` (..., N, n), norm-saturated into the unit ball first:
    the set-points' target ``goal = q + L a`` (setpoint) or the held force ``u_ext = force_scale a``."""
    a = saturate(actions)
    if config.spec.action_kind == "waypoint":
        return {"goal": q + config.waypoint_range * a}
    return {"u_ext": config.force_scale[:, None] * a}


def extra_observation(
    config: ShieldConfig, q: np.ndarray, qo: np.ndarray, store: np.ndarray, store_cap: np.ndarray
) -> np.ndarray:
    """The shield's observation fields (..., N, k), in ``config.extra_fields`` order: the set-point
    offset ``q^o_i - q_i`` (setpoint) and the store's fill ``store / store_cap`` (0 for no store)."""
    parts = [qo - q] if config.spec.action_kind == "waypoint" else []
    if config.store:
        parts.append(store_fill(store, store_cap)[..., None])
    return np.concatenate(parts, axis=-1)


def shield_infos(
    config: ShieldConfig, window: np.ndarray, certified, infeasible_total: np.ndarray,
    w_increase, w_step_increase, store: np.ndarray,
) -> dict[str, np.ndarray]:  # fmt: skip
    """The shield's info keys as per-agent arrays (..., N) from a step's ``window`` (..., N, columns):
    ``shield_active``, ``shield_delta``, ``certified``, and ``cbf_infeasible`` and
    ``cbf_infeasible_total`` (cbf) or ``w_increase``, ``w_step_increase`` and the store's level.
    Per-swarm values (``certified``, ``w_increase``, ``w_step_increase``: scalars or (...,)) are
    repeated over the agents."""
    shape = window.shape[:-1]

    def per_agent(value, dtype):
        return np.broadcast_to(np.asarray(value, dtype=dtype)[..., None], shape).copy()

    infos = {
        "shield_active": window[..., SHIELD_ACTIVE] > 0,
        "shield_delta": window[..., SHIELD_DELTA].copy(),
        "certified": per_agent(certified, bool),
    }
    if not config.spec.tracks_energy:  # no energy to report (cbf); the QPs that failed instead
        infos["cbf_infeasible"] = window[..., CBF_INFEASIBLE].astype(np.int64)
        infos["cbf_infeasible_total"] = infeasible_total.copy()
        return infos
    infos["w_increase"] = per_agent(w_increase, float)
    infos["w_step_increase"] = per_agent(w_step_increase, float)
    if config.store:
        infos[config.store] = store.copy()
    return infos


def clip_into(obs: np.ndarray, low: np.ndarray, high: np.ndarray, layout: ObservationLayout) -> str | None:
    """Clip ``obs`` (..., D) into ``[low, high]`` in place; the first field that was outside, or None."""
    outside = (obs < low) | (obs > high)
    if not outside.any():
        return None
    first = np.argwhere(outside)[0][-1]
    np.clip(obs, low, high, out=obs)
    return next(name for name, s in layout.slices().items() if s.start <= first < s.stop)


def clipped_message(field: str, bounds: Mapping) -> str:
    """The warning for an observation clipped into its space: only a start that Prop. 4.4 does not
    cover (a speed above eta, reported uncertified at its reset) leaves the bounds."""
    return (
        f"observation field {field!r} left its bounds {bounds[field]} (a speed above Prop. 4.4's eta, "
        "from an uncertified start); clipped into the observation space (warned once)"
    )
