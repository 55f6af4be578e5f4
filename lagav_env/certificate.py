"""Parameter design and the collision certificate of Prop. 4.3.

The proof of Prop. 4.3 runs: ``dV/dt <= 0`` for ``V`` of eq. (18) (eq. 19), and a pair reaching
distance ``r`` would need ``V >= V^a_ij(r) = (R + h)/2 - r``. So no pair reaches ``r`` if

* eq. (17): ``sum_i (alpha_i + lam_hi_i eta0_i^2 / (2 mubar_i)) < (R + h)/2 - r``, which bounds
  ``V(0)`` using ``V^o < alpha`` and ``V^a(0) = 0`` (initial separation >= R), or
* the sharp form: ``V(0) < (R + h)/2 - r`` with the actual ``V(0)`` of eq. (18).

Under the banked set-point rule (the default, :mod:`lagav_env.sim`) the function that does not
rise is ``W = V + sum_i B_i``, with the banks ``B_i(0) = alpha_i - V^o_i(0)``: eq. (17) is
unchanged (``W(0) = V^a(0) + sum_i (alpha_i + KE_i(0) / mubar_i)``, which it bounds), and the sharp
form reads ``W(0) < (R + h)/2 - r``. :attr:`Certificate.form` says which was checked.

Both assume the closed loop is the law (3) itself, i.e. the actuator limit never binds: that is
Prop. 4.3(ii), which needs ``||q_i'(0)|| <= eta_i`` (Prop. 4.4) and ``mubar`` from eq. (16) with a
*valid* neighbour bound. With eq. (15) as printed (``packing="paper"``) (ii) is not proved.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from lagav_env import checks
from lagav_env.control.avoidance import avoidance_value
from lagav_env.params import SwarmParams
from lagav_env.scenario import Scenario, pair_distances
from lagav_env.sim import evaluate
from lagav_env.sim import tank_energy as sim_tank_energy
from lagav_env.state import kernel_config


@dataclass(frozen=True)
class Inequality:
    """``lhs < rhs``; ``margin = rhs - lhs`` (positive when it holds)."""

    lhs: float
    rhs: float

    @property
    def margin(self) -> float:
        return self.rhs - self.lhs

    @property
    def holds(self) -> bool:
        return self.lhs < self.rhs

    def as_dict(self) -> dict:
        return {"lhs": self.lhs, "rhs": self.rhs, "margin": self.margin, "holds": self.holds}


@dataclass(frozen=True)
class Certificate:
    """What Prop. 4.3 guarantees for one initial state, and why not where it does not.

    ``collision_free`` is proved when (eq. 17 holds with separation >= R, or the sharp form holds)
    and the actuation bound is proved; ``actuation_bounded`` (Prop. 4.3(ii)) needs the speed
    premise and a valid neighbour bound.
    """

    eq17: Inequality
    sharp: Inequality
    premises: dict[str, bool]
    failed_premises: tuple[str, ...]
    min_initial_separation: float
    kinetic_part: float
    V0: float
    #: What is certified: Prop. 4.3 for the law, or the tank shield's certificate.
    name: str = "Prop. 4.3"
    #: The energy the sharp form bounds: ``"V(0)"`` (eq. (6) as printed), ``"W(0) = V(0) + banks"``
    #: (the banked set-point rule) or ``"W(0) = V^a + tanks + KE"`` (the tank shield).
    form: str = "V(0)"
    #: The allowance added to both left sides (0: none): the discrete rise of the energy, plus under
    #: imperfect sensing the robust margin (:func:`lagav_env.robust.fault_reserve`).
    reserve: float = 0.0
    #: Premises about the sensors (:func:`with_sensing`); empty for perfect sensing.
    sensing: dict = field(default_factory=dict)

    @property
    def actuation_bounded(self) -> bool:
        return self.premises["initial speeds <= eta"] and self.premises["mubar from a valid neighbour bound"]

    @property
    def collision_free(self) -> bool:
        eq17 = (
            self.eq17.holds
            and self.premises["initial separation >= R"]
            and self.premises["initial speeds <= eta0"]
        )
        barrier = eq17 or self.sharp.holds
        return barrier and self.actuation_bounded and all(self.sensing.values())

    def as_dict(self) -> dict:
        out = asdict(self)
        out["eq17"] = self.eq17.as_dict()
        out["sharp"] = self.sharp.as_dict()
        out["failed_premises"] = list(self.failed_premises)
        out["actuation_bounded"] = self.actuation_bounded
        out["collision_free"] = self.collision_free
        return out

    def report(self) -> str:
        """A short human-readable account."""
        law = self.name == "Prop. 4.3"
        form = "eq. (17)" if law else "tank form of eq. (17)"
        lines = [
            f"{form}: {self.eq17.lhs:.4f} < {self.eq17.rhs:.4f} ? {self.eq17.holds} "
            f"(margin {self.eq17.margin:+.4f}; kinetic part {self.kinetic_part:.4f})",
            f"sharp {self.form} = {self.V0:.4f}"
            + (f" + reserve {self.reserve:.3g}" if self.reserve else "")
            + f" < {self.sharp.rhs:.4f} ? {self.sharp.holds} (margin {self.sharp.margin:+.4f})",
        ]
        lines += [f"premise failed: {p}" for p in self.failed_premises]
        verdict = f"collision-free by {self.name}" if self.collision_free else f"NOT covered by {self.name}"
        lines.append(f"verdict: {verdict}")
        return "\n".join(lines)


def _start_premises(params: SwarmParams, q: np.ndarray, speeds: np.ndarray) -> tuple[float, dict[str, bool]]:
    """The smallest initial pair distance, and the premises every certificate shares: the radii,
    the damping of eq. (3), separation >= R (for eq. (17)) and Prop. 4.3(ii)'s actuation premises."""
    min_sep = float(pair_distances(q).min()) if params.N > 1 else math.inf
    return min_sep, {
        "r <= h < R": params.r <= params.h < params.R,
        "kappa > gamma lam_hi / lam_lo": all(
            a.kappa > a.vehicle.gamma * a.vehicle.lam_hi / a.vehicle.lam_lo for a in params.agents
        ),
        "initial separation >= R": min_sep >= params.R,
        "initial speeds <= eta": bool(np.all(speeds <= params.eta)),
        "mubar from a valid neighbour bound": bool(np.all(params.mubar <= params.mubar_valid * (1 + 1e-12))),
    }


def with_sensing(certificate: Certificate, premises: dict[str, bool]) -> Certificate:
    """``certificate`` that also needs the sensor ``premises`` (e.g.
    :func:`lagav_env.robust.fault_premises`) to hold."""
    failed = tuple(name for name, ok in premises.items() if not ok)
    return replace(certificate, sensing=dict(premises), failed_premises=certificate.failed_premises + failed)


def barrier(params: SwarmParams) -> float:
    """Right side of eq. (17): ``V^a`` at distance ``r``, ``(R + h)/2 - r``."""
    return avoidance_value(params.r, params.R, params.h)


def kinetic_terms(params: SwarmParams, eta0: np.ndarray) -> np.ndarray:
    """``lam_hi_i eta0_i^2 / (2 mubar_i)`` per agent (eq. 17)."""
    lam_hi = np.array([a.vehicle.lam_hi for a in params.agents])
    return lam_hi * np.asarray(eta0, float) ** 2 / (2 * params.mubar)


def lyapunov(params: SwarmParams, q: np.ndarray, v: np.ndarray, qo: np.ndarray) -> float:
    """``V`` of eq. (18) at one state, from the simulation kernel's own evaluation."""
    return float(evaluate(q, v, qo, params.kernel, kernel_config(params))[3])


def start_energy(scenario: Scenario) -> float:
    """The energy that must stay below the barrier, at ``scenario``'s start: ``V(0)`` of eq. (18)
    plus the initial banks ``sum_i B_i(0)`` (zero under eq. (6) as printed)."""
    state = scenario.initial_state()
    return lyapunov(scenario.params, state.q, state.v, state.qo) + float(state.store.sum())


def certify(scenario: Scenario, eta0: np.ndarray | None = None, reserve: float = 0.0) -> Certificate:
    """Evaluate Prop. 4.3 for ``scenario``'s initial state.

    ``eta0`` (N,) are the initial-speed bounds of eq. (17); by default the actual initial speeds.
    ``reserve`` (>= 0) is added to the left side of both forms: the allowance for the rise of the
    energy that a discrete run shows (``Diagnostics.max_energy_excess`` at the chosen step), so that
    the certificate covers the simulated run and not only the continuous law.
    """
    reserve = checks.nonnegative("reserve", reserve)
    params = scenario.params
    state = scenario.initial_state()
    speeds = np.linalg.norm(state.v, axis=1)
    eta0 = speeds if eta0 is None else np.asarray(eta0, float)
    if eta0.shape != (params.N,) or np.any(~np.isfinite(eta0)) or np.any(eta0 < 0):
        raise ValueError(f"eta0 must be {params.N} finite non-negative speed bounds, got {eta0!r}")
    rhs = barrier(params)
    kinetic = float(kinetic_terms(params, eta0).sum())
    eq17 = Inequality(float(params.column("alpha").sum()) + kinetic + reserve, rhs)
    W0 = start_energy(scenario)
    min_sep, premises = _start_premises(params, state.q, speeds)
    premises["initial speeds <= eta0"] = bool(np.all(speeds <= eta0 + 1e-12))
    premises["eq. (17)"] = eq17.holds
    failed = tuple(name for name, ok in premises.items() if not ok)
    return Certificate(
        eq17=eq17,
        sharp=Inequality(W0 + reserve, rhs),
        premises=premises,
        failed_premises=failed,
        min_initial_separation=min_sep,
        kinetic_part=kinetic,
        V0=W0,
        form="W(0) = V(0) + banks" if params.setpoint == "banked" else "V(0)",
        reserve=float(reserve),
    )


def size_alpha(scenario: Scenario, form: str = "eq17", margin: float = 0.1) -> float:
    """A common ``alpha`` for all agents so that the certificate holds with relative ``margin``.

    ``form="eq17"``: ``N alpha + kinetic = (1 - margin) barrier``. ``form="sharp"``: the largest
    ``alpha`` with :func:`start_energy` ``<= (1 - margin) barrier`` (it grows with ``alpha``;
    bisection).
    Raises ``ValueError`` when no positive ``alpha`` exists (the initial kinetic and avoidance
    energy alone exceed the budget), saying by how much.
    """
    margin = checks.in_range("margin", margin, 0, 1, high_open=True)
    params = scenario.params
    budget = (1 - margin) * barrier(params)
    if form == "eq17":
        kinetic = float(kinetic_terms(params, np.linalg.norm(scenario.v0, axis=1)).sum())
        alpha = (budget - kinetic) / params.N
        if alpha <= 0:
            raise ValueError(
                f"no alpha > 0 satisfies eq. (17): the kinetic part {kinetic:.4f} alone exceeds the "
                f"budget {budget:.4f}; lower the initial speeds or raise mubar"
            )
        return alpha
    if form != "sharp":
        raise ValueError(f"form must be 'eq17' or 'sharp', got {form!r}")

    def V0(alpha: float) -> float:
        return start_energy(replace(scenario, params=params.with_agents(alpha=alpha)))

    lo, hi = 0.0, 1.0
    floor = V0(1e-12)
    if floor >= budget:
        raise ValueError(
            f"no alpha > 0 satisfies the sharp certificate: V(0) without the objective is "
            f"{floor:.4f} against the budget {budget:.4f}"
        )
    while V0(hi) < budget:
        lo, hi = hi, 2 * hi
        if hi > 1e9:  # V^o -> beta d as alpha grows: the objective alone cannot use up the budget
            raise ValueError(
                f"every alpha satisfies the sharp certificate (V(0) < {budget:.4f} as alpha -> inf): "
                "the agents start too close to their set-points for alpha to matter; choose alpha freely"
            )
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if V0(mid) < budget else (lo, mid)
    return lo


# -- the tank shield --------------------------------------------------------------
#
# W = 1/2 sum_i sum_{j != i} V^a_ij + sum_i (T_i + q_i'^T M_i q_i' / (2 mubar_i)) with tanks
# 0 <= T_i <= Tbar_i. With u_i = u^L_i + u^a_i - kappa_i q_i' and the tank paying u^L's power and
# refilled by a share rho of the damping's, Property 2.1 gives
# W' = -sum_i (1 - rho) kappa_i ||q_i'||^2 / mubar_i <= 0; the cap only lowers W. A pair at distance
# r would need W >= V^a(r) = (R + h)/2 - r, so W(0) below that barrier keeps every pair apart. The
# actuation bound is Prop. 4.4's: ||u^L_i|| <= mubar_i beta_i leaves eq. (16)'s split unchanged.


def tank_energy(params: SwarmParams, q: np.ndarray, v: np.ndarray, tank: np.ndarray) -> float:
    """``W`` of the tank shield at one state (avoidance + tanks + kinetic energies / mubar), from
    the simulation kernel's own evaluation."""
    tank = np.asarray(tank, dtype=float)
    return float(sim_tank_energy(q, v, tank, params.kernel, kernel_config(params)))


def tank_certificate(scenario: Scenario, tank_cap: np.ndarray, reserve: float = 0.0) -> Certificate:
    """Whether the tank shield, tanks full at ``tank_cap`` (N,), keeps ``scenario`` collision-free.

    The form of eq. (17) with ``alpha_i`` replaced by ``Tbar_i``:
    ``sum_i (Tbar_i + KE_i(0) / mubar_i) < (R + h)/2 - r`` (needs separation >= R), and its sharp
    form ``W(0) < (R + h)/2 - r``, each with ``reserve`` (>= 0) added to the left side. The
    actuation premises are those of Prop. 4.3(ii).
    """
    reserve = checks.nonnegative("reserve", reserve)
    params = scenario.params
    tank_cap = tank_sizes(params, tank_cap)
    state = scenario.initial_state()
    rhs = barrier(params)
    speeds = np.linalg.norm(state.v, axis=1)
    kinetic = float(kinetic_terms(params, speeds).sum())
    W0 = tank_energy(params, state.q, state.v, tank_cap)
    eq17 = Inequality(float(tank_cap.sum()) + kinetic + reserve, rhs)
    min_sep, premises = _start_premises(params, state.q, speeds)
    premises["initial speeds <= eta0"] = True  # eta0 are the actual speeds
    premises["tank form of eq. (17)"] = eq17.holds
    return Certificate(
        eq17=eq17,
        sharp=Inequality(W0 + reserve, rhs),
        premises=premises,
        failed_premises=tuple(name for name, ok in premises.items() if not ok),
        min_initial_separation=min_sep,
        kinetic_part=kinetic,
        V0=W0,
        name="the tank certificate",
        form="W(0) = V^a + tanks + KE",
        reserve=float(reserve),
    )


def size_tanks(scenario: Scenario, margin: float = 0.1, reserve: float = 0.0) -> np.ndarray:
    """Equal tank sizes ``Tbar`` (N,) with ``W(0) + reserve = (1 - margin) ((R + h)/2 - r)`` at
    ``scenario``'s start.

    ``margin`` must cover the discrete increase of ``W`` at the chosen step (the kernel reports
    it as ``Diagnostics.max_energy_excess``); ``reserve`` (>= 0) is the robust margin for imperfect
    sensing. Raises ``ValueError`` when the initial avoidance and kinetic energy alone use up the
    budget.
    """
    margin = checks.in_range("margin", margin, 0, 1, high_open=True)
    reserve = checks.nonnegative("reserve", reserve)
    params = scenario.params
    state = scenario.initial_state()
    budget = (1 - margin) * barrier(params) - reserve
    spent = tank_energy(params, state.q, state.v, np.zeros(params.N))
    if spent >= budget:
        raise ValueError(
            f"no tank size > 0 certifies this start: its avoidance and kinetic energy {spent:.4f} alone "
            f"reach the budget (1 - margin) ((R + h)/2 - r) - reserve = {budget:.4f}; start the agents "
            "slower or farther apart, or bound the sensing faults tighter"
        )
    return np.full(params.N, (budget - spent) / params.N)


def tank_sizes(params: SwarmParams, value) -> np.ndarray:
    """Tank sizes (N,) from one number or N, checked finite and >= 0 (``ValueError`` otherwise)."""
    try:
        sizes = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        sizes = np.empty(0)
    if sizes.ndim == 0:
        sizes = np.full(params.N, float(sizes))
    if sizes.shape != (params.N,) or not np.all(np.isfinite(sizes)) or np.any(sizes < 0):
        raise ValueError(f"tank sizes must be {params.N} numbers or one, finite and >= 0, got {value!r}")
    return sizes
