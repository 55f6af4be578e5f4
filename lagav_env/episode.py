"""What one episode of the swarm environment is, whatever shell runs it: its options and scenario,
its actions, its observations and its rewards. The PettingZoo env (:mod:`lagav_env.env`) and the
batched core (:mod:`lagav_env.batch`) both call these functions, so a swarm is the same episode in
either; every array here may carry leading batch axes ``(..., N, ...)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from lagav_env import checks
from lagav_env.scenario import Scenario
from lagav_env.sensing import ObservationLayout, perturb_readings
from lagav_env.state import DEFAULT_DT, MODE_LAW, MODE_TANK, store_fill
from lagav_env.vehicles import kinetic_energies

#: Default reward weights (see :func:`rewards`).
REWARD_WEIGHTS = {
    "progress": 1.0,
    "arrival": 10.0,
    "collision": 10.0,
    "effort": 0.01,
    "time": 0.0,
    "store": 0.0,
    "energy": 0.0,
}
#: Actions whose largest entry exceeds this are shrunk along their direction first, so that neither
#: ``||a||^2`` nor ``mu a`` can overflow (the norm saturation maps them to the same force anyway).
ACTION_CAP = 1e100
#: Environment options and their defaults; ``None`` takes the scenario preset's value.
ENV_OPTIONS = {
    "dt": None,
    "substeps": None,
    "max_cycles": None,
    "action_mode": "unit",
    "reward_weights": None,
    "arrival_tolerance": 0.5,
    "terminate_on_collision": False,
    "obs_noise": 0.0,
    "obs_dropout": 0.0,
    "method": "imex",
}


@dataclass(frozen=True)
class EpisodeSpec:
    """The checked options of an environment (:data:`ENV_OPTIONS`) and where its scenarios come
    from: the preset ``preset`` with ``overrides`` (drawn anew at each reset, from the reset's
    generator), or the fixed ``scenario``."""

    preset: str | None
    overrides: Mapping[str, Any]
    overrides_allowed: tuple[str, ...]
    scenario: Scenario | None
    dt: float
    substeps: int
    max_cycles: int
    action_mode: str
    reward_weights: Mapping[str, float]
    arrival_tolerance: float
    terminate_on_collision: bool
    obs_noise: float
    obs_dropout: float
    method: str

    def build_scenario(self, rng: np.random.Generator) -> Scenario:
        if self.scenario is not None:
            return self.scenario
        from lagav_env import scenarios

        return scenarios.make_scenario(self.preset, rng, **self.overrides)

    def misplaced_reset_options(self, options: Mapping | None) -> list[str]:
        """The keys of a ``reset(options=...)`` mapping that belong to the constructor."""
        return sorted(set(options or ()) & (set(ENV_OPTIONS) | set(self.overrides_allowed)), key=str)


def episode_spec(scenario: str | Scenario, kwargs: Mapping[str, Any]) -> EpisodeSpec:
    """Check the environment options and scenario overrides in ``kwargs`` for ``scenario`` (a preset
    name or a :class:`Scenario`); unknown keys and values outside their ranges raise ``ValueError``."""
    from lagav_env import scenarios

    kwargs = dict(kwargs)
    options = {k: kwargs.pop(k, default) for k, default in ENV_OPTIONS.items()}
    if isinstance(scenario, Scenario):
        if kwargs:
            raise ValueError(f"scenario overrides {sorted(kwargs)} need a preset name, not a Scenario")
        preset, overrides, allowed, fixed = None, {}, (), scenario
        env_defaults = {"dt": scenarios.ENV_DT, "max_cycles": 500}
    else:
        if scenario not in scenarios.PRESETS:
            raise ValueError(f"unknown scenario {scenario!r}; known: {sorted(scenarios.PRESETS)}")
        spec = scenarios.PRESETS[scenario]
        unknown = sorted(set(kwargs) - set(spec.defaults))
        if unknown:
            raise ValueError(
                f"unknown option(s) {unknown} for scenario {scenario!r}; environment options: "
                f"{sorted(ENV_OPTIONS)}; scenario overrides: {sorted(spec.defaults)}"
            )
        preset, overrides, allowed, fixed = scenario, kwargs, tuple(spec.defaults), None
        env_defaults = dict(spec.env_defaults)
    dt = checks.positive("dt", options["dt"] if options["dt"] is not None else env_defaults["dt"])
    substeps = options["substeps"] if options["substeps"] is not None else math.ceil(dt / DEFAULT_DT - 1e-9)
    max_cycles = options["max_cycles"] if options["max_cycles"] is not None else env_defaults["max_cycles"]
    if options["action_mode"] not in ("unit", "newton"):
        raise ValueError(f"action_mode must be 'unit' or 'newton', got {options['action_mode']!r}")
    weights = dict(REWARD_WEIGHTS)
    given = options["reward_weights"] if options["reward_weights"] is not None else {}
    if not isinstance(given, Mapping):
        raise ValueError(
            f"reward_weights must be a mapping with keys from {sorted(REWARD_WEIGHTS)}, got {given!r}"
        )
    for key, value in given.items():
        if key not in REWARD_WEIGHTS:
            raise ValueError(f"unknown reward weight {key!r}; known: {sorted(REWARD_WEIGHTS)}")
        weights[key] = checks.finite(f"reward_weights[{key!r}]", value)
    return EpisodeSpec(
        preset=preset,
        overrides=overrides,
        overrides_allowed=allowed,
        scenario=fixed,
        dt=dt,
        substeps=checks.integer("substeps", substeps, 1),
        max_cycles=checks.integer("max_cycles", max_cycles, 1),
        action_mode=options["action_mode"],
        reward_weights=weights,
        arrival_tolerance=checks.positive("arrival_tolerance", options["arrival_tolerance"]),
        terminate_on_collision=checks.flag("terminate_on_collision", options["terminate_on_collision"]),
        obs_noise=checks.nonnegative("obs_noise", options["obs_noise"], note="(m)"),
        obs_dropout=checks.in_range("obs_dropout", options["obs_dropout"], 0, 1, high_open=True),
        method=options["method"],  # checked by lagav_env.state.kernel_config
    )


def cap_actions(raw: np.ndarray) -> tuple[np.ndarray, int]:
    """``(actions, bad)``: ``raw`` (..., n), any numeric dtype, as float64 with every action whose
    largest entry exceeds :data:`ACTION_CAP` shrunk to it along its direction, and the index of the
    first action (in C order over the leading axes) with a non-finite entry, -1 if none (the
    actions are then not to be used)."""
    flat = np.ascontiguousarray(raw if raw.dtype in (np.float32, np.float64) else raw.astype(np.float64))
    out = np.empty(flat.shape, dtype=np.float64)
    bad = _capped(flat.reshape(-1, raw.shape[-1]), out.reshape(-1, raw.shape[-1]), ACTION_CAP)
    return out, bad


@njit(cache=True)
def _capped(raw, out, cap):
    """:func:`cap_actions` over the rows of ``raw`` (rows, n) into ``out``; stops at a non-finite entry."""
    for r in range(raw.shape[0]):
        peak = 0.0
        for k in range(raw.shape[1]):
            x = float(raw[r, k])
            if not math.isfinite(x):
                return r
            peak = max(peak, abs(x))
            out[r, k] = x
        if peak > cap:
            for k in range(raw.shape[1]):
                out[r, k] = out[r, k] / peak * cap
    return -1


def goal_distances(goals: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``||q*_i - q_i||`` (..., N) of positions and goals (..., N, n), as ``np.linalg.norm`` over
    the last axis gives it (the squares summed in order, one root)."""
    out = np.empty(q.shape[:-1])
    _distances(
        np.ascontiguousarray(goals).reshape(-1, q.shape[-1]),
        np.ascontiguousarray(q).reshape(-1, q.shape[-1]),
        out.reshape(-1),
    )
    return out


@njit(cache=True)
def _distances(goals, q, out):
    for r in range(q.shape[0]):
        s = 0.0
        for k in range(q.shape[1]):
            s += (goals[r, k] - q[r, k]) ** 2
        out[r] = math.sqrt(s)


def observations(
    layout: ObservationLayout,
    goal_offset,
    v,
    rel_pos,
    rel_vel,
    mask,
    rng,
    R: float,
    noise: float,
    dropout: float,
) -> np.ndarray:
    """The flat float32 observations (..., N, size) of the base layout from the goal offsets
    ``q* - q``, the velocities and the sensed neighbour slots (:func:`~lagav_env.sensing.sense_neighbors`),
    the slots first perturbed in place by the sensor's imperfections, drawn from ``rng``
    (:func:`~lagav_env.sensing.perturb_readings`)."""
    perturb_readings(rng, rel_pos, rel_vel, mask, R, noise, dropout)
    parts = {"goal": goal_offset, "velocity": v, "neighbors_pos": rel_pos, "neighbors_vel": rel_vel}
    return layout.flatten({**parts, "neighbors_mask": mask})


def store_levels(
    q: np.ndarray, v: np.ndarray, store: np.ndarray, store_cap: np.ndarray, kernel, cfg, energy: bool
) -> np.ndarray:
    """What the ``store`` and ``energy`` rewards charge, shape (2, ..., N): each agent's fill
    ``f_i = T_i / Tbar_i`` of its tank or bank, and its energy ``e_i = (T_i + KE_i / mubar_i) / Tbar_i``,
    its own part of the tank shield's ``W`` (store plus kinetic energy over ``mubar_i``) in units of
    its capacity ``Tbar_i``; ``e`` only with ``energy`` (its weight non-zero), else 0, as it would be
    charged. Both are 0 where an agent has no store (capacity 0), and everywhere unless the kernel
    configuration ``cfg`` runs the tanks or the banked set-point rule. ``q``, ``v`` (..., N, n)
    float64; ``kernel``: the swarm's :attr:`~lagav_env.params.SwarmParams.kernel`."""
    levels = np.zeros((2, *np.shape(store)))
    if not (cfg.mode == MODE_TANK or (cfg.mode == MODE_LAW and cfg.banked)):
        return levels
    levels[0] = store_fill(store, store_cap)
    if energy:
        N, n = q.shape[-2:]
        kinetic = kinetic_energies(
            kernel.kind, kernel.vp, q.reshape(-1, N, n), v.reshape(-1, N, n), np.empty((q.size // (N * n), N))
        )
        levels[1] = store_fill(store + kinetic.reshape(store.shape) / kernel.mubar, store_cap)
    return levels


def rewards(
    weights: Mapping[str, float], dt: float, prev_dist, dist, newly, arrived, cost, requested, level_change
):
    """Per-agent reward of one environment step: ``progress (d_prev - d) + arrival [first arrival]
    - collision cost - effort min(||u||/mu, 1)^2 dt - time [not arrived] dt + store (f - f_prev)
    + energy (e - e_prev)``, with ``level_change`` the change of :func:`store_levels` ``(f, e)`` over
    the step (0 without a tank or bank)."""
    effort = np.minimum(requested, 1.0) ** 2 * dt
    return (
        weights["progress"] * (prev_dist - dist)
        + weights["arrival"] * newly
        - weights["collision"] * cost
        - weights["effort"] * effort
        - weights["time"] * ~arrived * dt
        + weights["store"] * level_change[0]
        + weights["energy"] * level_change[1]
    )
