"""The swarm's state, the run's diagnostics and the kernel's configuration: the data that every
shell hands to the simulation kernel (:mod:`lagav_env.sim`) and reads back.

* :class:`SwarmState`: positions, velocities, set-points, energy stores and the sensor's history;
* :class:`Diagnostics`: the run-level extremes the kernel accumulates (slots :data:`MIN_DIST` ...
  :data:`MAX_EXCESS`) and the per-call, per-agent window (columns :data:`NEAREST` ...
  :data:`CBF_INFEASIBLE`);
* :func:`kernel_config`: the checked :data:`KernelConfig` of a swarm, with its :data:`MODES` and
  integration :data:`METHODS`.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np

from lagav_env import checks
from lagav_env.control.cbf import DEFAULT_GAMMA
from lagav_env.params import SwarmParams
from lagav_env.vehicles import DOUBLE_INTEGRATOR

#: Default step (s); docs/results.md#step-size-study has the convergence figures behind it.
DEFAULT_DT = 0.01
#: Integration methods. Both step eq. (1) by semi-implicit Euler and the set-point by the
#: budgeted eq. (6); ``"imex"`` takes the objective term implicitly
#: (:func:`lagav_env.sim.implicit_objective`), ``"explicit"`` evaluates it at the state and lets
#: ``V`` grow where the cone of ``V^o`` is crossed.
METHODS = {
    "imex": "semi-implicit Euler, implicit objective term",
    "explicit": "semi-implicit Euler, explicit objective term",
}
DEFAULT_METHOD = "imex"

#: Swarm-wide settings the kernel reads: the radii, the law's switches (``banked``: the banked
#: set-point rule instead of eq. (6)), the ``mode`` (one of :data:`MODES`), ``refill``, the share
#: of an agent's dissipation that refills its energy store (tank or bank), and ``cbf_gamma``, the
#: gain of the class-K function of the CBF-QP filter (:mod:`lagav_env.control.cbf`).
KernelConfig = namedtuple(
    "KernelConfig",
    "R h r deadlock_escape implicit_objective banked mode refill cbf_gamma",
    defaults=(DEFAULT_GAMMA,),
)
#: Where each agent's force comes from (see :func:`lagav_env.sim.advance`).
MODE_LAW, MODE_FORCE, MODE_TANK, MODE_ADDITIVE, MODE_CBF = range(5)
MODES = {
    MODE_LAW: "the law (3) toward the goals (the paper; the set-point shield)",
    MODE_FORCE: "the external force",
    MODE_TANK: "external objective force + avoidance + damping, paid from energy tanks",
    MODE_ADDITIVE: "external force + avoidance + damping, clipped (no guarantee)",
    MODE_CBF: "external force filtered by the CBF-QP (safe only while every QP is feasible)",
}

# Slots of the run-level accumulator ``diag`` that :func:`lagav_env.sim.advance` carries across calls.
MIN_DIST, MIN_DIST_T, V_LAST, MAX_DV, MAX_DV_T, W_START, MAX_EXCESS = range(7)
# Columns of the per-call, per-agent ``window``.
NEAREST, MAX_RATIO, MAX_CLOSE, SHIELD_ACTIVE, SHIELD_DELTA, CBF_INFEASIBLE = range(6)
WINDOW_COLUMNS = 6


def store_fill(store: np.ndarray, store_cap: np.ndarray) -> np.ndarray:
    """The fill ``store / store_cap`` (...) of each agent's tank or bank, 0 where it has none (cap 0)."""
    return np.divide(store, store_cap, out=np.zeros(np.shape(store)), where=store_cap > 0)


@dataclass
class SwarmState:
    """Positions ``q``, velocities ``v`` and set-points ``qo`` of a swarm, each ``(N, n)``, and
    the per-agent energy ``store`` (N,) with its capacity ``store_cap`` (N,): the banks of the
    banked set-point rule, or the tanks of the tank shield (zero unless one of them fills it); and
    what a sensor remembers (:meth:`start_sensing`): the rings ``qh``, ``vh`` (delay + 1, N, n) of
    past states and ``clock`` (1,), the kernel steps taken."""

    q: np.ndarray
    v: np.ndarray
    qo: np.ndarray
    t: float = 0.0
    store: np.ndarray | None = None
    store_cap: np.ndarray | None = None
    qh: np.ndarray | None = None
    vh: np.ndarray | None = None
    clock: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.store is None:
            self.store = np.zeros(self.q.shape[0])
        if self.store_cap is None:
            self.store_cap = self.store.copy()
        if self.qh is None:
            self.start_sensing(0)

    def start_sensing(self, delay: int) -> None:
        """Fill the history rings of a sensor ``delay`` kernel steps late with the current state
        (before its start the swarm reads as it started) and set the clock to 0."""
        self.qh = np.repeat(self.q[None], delay + 1, axis=0)
        self.vh = np.repeat(self.v[None], delay + 1, axis=0)
        self.clock = np.zeros(1, dtype=np.int64)

    def copy(self) -> SwarmState:
        return SwarmState(
            self.q.copy(), self.v.copy(), self.qo.copy(), self.t, self.store.copy(), self.store_cap.copy(),
            self.qh.copy(), self.vh.copy(), self.clock.copy(),
        )  # fmt: skip


@dataclass
class Diagnostics:
    """Run-level extremes that :func:`lagav_env.sim.advance` accumulates over every step, for one swarm."""

    N: int
    diag: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)
    ratio_max: np.ndarray = field(init=False)
    window: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.diag = np.array([np.inf, 0.0, np.nan, 0.0, 0.0, np.nan, 0.0])
        self.counts = np.zeros((self.N, 2), dtype=np.int64)
        self.ratio_max = np.zeros(self.N)
        self.window = np.empty((self.N, WINDOW_COLUMNS))
        self.reset_window()

    def note_state(self, nearest: np.ndarray, t: float) -> None:
        """Count a state that no call of :func:`lagav_env.sim.advance` moves into, such as a run's start."""
        k = int(np.argmin(nearest))
        if nearest[k] < self.diag[MIN_DIST]:
            self.diag[MIN_DIST], self.diag[MIN_DIST_T] = nearest[k], t

    def reset_window(self) -> None:
        self.window[:, NEAREST] = np.inf
        self.window[:, [MAX_RATIO, MAX_CLOSE, SHIELD_ACTIVE, SHIELD_DELTA, CBF_INFEASIBLE]] = 0.0

    def close_window(self) -> tuple[float, np.ndarray]:
        """Fold the last call's window into the run and return ``(min pair distance, max ratios)``."""
        d, ratios = float(self.window[:, NEAREST].min()), self.window[:, MAX_RATIO].copy()
        np.maximum(self.ratio_max, ratios, out=self.ratio_max)
        self.reset_window()
        return d, ratios

    def note_final(self, V_final: float, t_final: float, dt: float) -> None:
        """Account the last step's increase of V, into the state no later step evaluates."""
        if V_final - self.diag[V_LAST] > self.diag[MAX_DV]:
            self.diag[MAX_DV] = V_final - self.diag[V_LAST]
            self.diag[MAX_DV_T] = t_final - dt

    @property
    def max_energy_excess(self) -> float:
        """Largest ``W(t) - W(t_0)`` (``V`` of eq. (18) for the law) over the run; 0 without energy."""
        return float(self.diag[MAX_EXCESS])

    @property
    def min_pair_distance(self) -> float:
        return float(self.diag[MIN_DIST])

    @property
    def min_pair_distance_time(self) -> float:
        return float(self.diag[MIN_DIST_T])

    @property
    def max_lyapunov_increase(self) -> float:
        return float(self.diag[MAX_DV])

    @property
    def max_lyapunov_increase_time(self) -> float:
        return float(self.diag[MAX_DV_T])

    @property
    def saturated_steps(self) -> np.ndarray:
        return self.counts[:, 0].copy()

    @property
    def deadlock_steps(self) -> np.ndarray:
        return self.counts[:, 1].copy()


def kernel_config(
    params: SwarmParams,
    method: str = DEFAULT_METHOD,
    mode: int = MODE_LAW,
    refill: float = 1.0,
    cbf_gamma: float = DEFAULT_GAMMA,
) -> KernelConfig:
    """The kernel's settings for ``params``, integration ``method`` (:data:`METHODS`), ``mode``
    (:data:`MODES`), ``refill`` in [0, 1], the share of its own dissipation that refills an
    agent's tank (tank shield) or bank (banked set-point rule), and ``cbf_gamma`` > 0, the gain of
    the CBF-QP's class-K function ``gamma h^3`` (``MODE_CBF``)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)} ({MODES}), got {mode!r}")
    refill = checks.in_range("refill", refill, 0, 1, note="(the share of dissipation that refills a store)")
    cbf_gamma = checks.positive("cbf_gamma", cbf_gamma)
    if mode == MODE_CBF and any(a.vehicle.kind != DOUBLE_INTEGRATOR for a in params.agents):
        raise ValueError(
            "the CBF-QP filter (Wang, Ames, Egerstedt 2017) is derived for double integrators with "
            "bounded acceleration; this swarm has other vehicles (e.g. the terrain vehicle, whose "
            "Coriolis term leaves no uniform braking bound)"
        )
    R, h, r = float(params.R), float(params.h), float(params.r)
    banked = params.setpoint == "banked"
    return KernelConfig(
        R, h, r, bool(params.deadlock_escape), method == "imex", banked, mode, refill, cbf_gamma
    )
