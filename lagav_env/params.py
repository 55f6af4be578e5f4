"""Parameters of the swarm and its agents, with the derived values of Section IV.

Primary parameters are validated in ``__post_init__`` (an error names the parameter and the
allowed range); derived values (``eps``, ``eta``, ``Nbar``, ``mubar``) are properties, computed in
one place and never typed in.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Literal, get_args

import numpy as np

from lagav_env import checks
from lagav_env.control import packing
from lagav_env.vehicles import Vehicle

Packing = Literal["valid", "paper"]
#: How the set-point moves: ``"banked"`` (the package's default, see :mod:`lagav_env.sim`) or
#: ``"paper"``, eq. (6) as printed (budgeted).
SetpointRule = Literal["banked", "paper"]
SETPOINT_RULES = get_args(SetpointRule)

#: The per-agent arrays the closed-loop kernel reads (one row or entry per agent).
KernelAgents = namedtuple(
    "KernelAgents",
    "kind vp mu mubar kappa alpha beta eps_setpoint kappa_o delta upsilon lead turn crowd_lead keep_right",
)


@dataclass(frozen=True)
class AgentParams:
    """Control parameters of one agent (one column of the paper's Table I).

    Parameters
    ----------
    vehicle : Vehicle
        Its dynamics, eq. (1), with the bounds ``lam_lo, lam_hi, gamma`` of Props. 2.2-2.3.
    mu : float
        Actuation limit ``||u|| <= mu`` of eq. (2), > 0 (newtons).
    kappa : float
        Damping gain of eq. (3); must exceed ``gamma lam_hi / lam_lo``.
    alpha, beta : float
        Objective function (5): ``V^o < alpha`` and ``||dV^o/dq|| <= beta``; both > 0.
    a, b : float
        Initial set-point weights of eq. (7), ``a >= 0``, ``b > 0``.
    kappa_o : float
        Set-point gain of eqs. (6) and (22), > 0.
    eps_setpoint : float
        The ``eps`` of eq. (6), in (0, 1): the share of the damping that may pay for the set-point's
        progress. Table I prints a single epsilon (0.5), which is also the value of Prop. 4.3's
        actuation split for its parameters; it is used for both.
    delta, upsilon : float
        Thresholds of the deadlock test of eq. (22) (m/s and N), > 0.
    lead : float
        Banked set-point rule only: how far ahead of the agent, toward its goal, its set-point
        is led, in units of ``alpha / beta`` (the length over which ``V^o`` rises to half of
        ``alpha``), > 0. The objective force at that distance is
        ``mubar beta / (1 + (pi lead / 2)^2)`` whatever ``alpha``. Default 1.5 (see README, "The
        banked set-point progression", for the study behind it).
    crowd_lead : float
        Banked set-point rule only: the lead (same units, > 0) once the sensed avoidance force
        reaches ``mubar beta``; the lead grows linearly from ``lead`` to it. Default 6.
    turn : float
        Banked set-point rule only: the angle (degrees, in [0, 90]) by which the lead turns aside
        while the sensed neighbours' avoidance force squarely opposes the way to the goal
        (scaled down as that force turns aside; :func:`lagav_env.control.setpoint.lead_target`).
        0 leads straight at the goal. Default 90.
    keep_right : float
        Banked set-point rule only, in [0, 1]: the lead turns left (passing the neighbours on the
        agent's left) when the leftward share of their force, ``u^a . w / (||u^a|| ||w||)`` with
        ``w`` the way to the goal turned left, exceeds it, and right otherwise (the right-hand
        rule for head-on meetings). 1 always turns right. Default 0.3.
    """

    vehicle: Vehicle
    mu: float
    kappa: float
    alpha: float
    beta: float = 1.0
    a: float = 1.0
    b: float = 2.0
    kappa_o: float = 8.0
    eps_setpoint: float = 0.5
    delta: float = 0.2
    upsilon: float = 0.5
    lead: float = 1.5
    crowd_lead: float = 6.0
    turn: float = 90.0
    keep_right: float = 0.3

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, Vehicle):
            raise TypeError(f"vehicle must be a lagav_env.vehicles.Vehicle, got {self.vehicle!r}")
        for name in (
            "mu",
            "kappa",
            "alpha",
            "beta",
            "b",
            "kappa_o",
            "delta",
            "upsilon",
            "lead",
            "crowd_lead",
        ):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name)))
        ranged = {
            "a": checks.nonnegative("a", self.a, note="(eq. 7)"),
            "eps_setpoint": checks.in_range(
                "eps_setpoint", self.eps_setpoint, 0, 1, low_open=True, high_open=True, note="(eq. 6)"
            ),
            "turn": checks.in_range("turn", self.turn, 0, 90, note="degrees"),
            "keep_right": checks.in_range("keep_right", self.keep_right, 0, 1),
        }
        for name, value in ranged.items():
            object.__setattr__(self, name, value)
        veh = self.vehicle
        kappa_min = veh.gamma * veh.lam_hi / veh.lam_lo
        if self.kappa <= kappa_min:
            raise ValueError(
                f"kappa must exceed gamma * lam_hi / lam_lo = {kappa_min:.6g} (eq. 3), got {self.kappa!r}"
            )

    @property
    def eps(self) -> float:
        """Prop. 4.3: ``(kappa lam_lo - gamma lam_hi) / (kappa lam_lo - gamma lam_hi + lam_hi kappa)``."""
        veh = self.vehicle
        num = self.kappa * veh.lam_lo - veh.gamma * veh.lam_hi
        return num / (num + veh.lam_hi * self.kappa)

    @property
    def eta(self) -> float:
        """Prop. 4.4 speed bound: ``eps mu lam_hi / (lam_lo kappa - lam_hi gamma)``."""
        veh = self.vehicle
        return self.eps * self.mu * veh.lam_hi / (veh.lam_lo * self.kappa - veh.lam_hi * veh.gamma)


@dataclass(frozen=True)
class SwarmParams:
    """The swarm: its agents and the radii shared by all (they must be equal for eq. (19)).

    Parameters
    ----------
    agents : sequence of AgentParams
        One entry per agent (heterogeneous agents allowed).
    R : float
        Sensing radius: agents farther apart than R do not interact (eq. 10).
    r : float
        Avoidance radius, ``0 < r < R``: the distance no pair may reach (Section II-B).
    h : float
        Full-avoidance radius of eq. (10), ``r <= h < R``.
    n : int
        Dimension of each agent's configuration, >= 2 (the packing bounds need it).
    packing : {"valid", "paper"}
        Which neighbour bound sets ``mubar`` (eq. 16): ``"valid"`` (default) packs the neighbours'
        balls into radius ``R + r/2`` and is a true bound; ``"paper"`` is eq. (15) as printed,
        which undercounts (see :mod:`lagav_env.control.packing`) and serves only to reproduce
        Table I. With ``"paper"`` the actuation bound ||u|| <= mu of Prop. 4.3(ii) is not proved.
    deadlock_escape : bool
        Whether the deadlock rule (22) replaces the set-point rule near unwanted equilibria.
    setpoint : {"banked", "paper"}
        How the set-points move (:mod:`lagav_env.sim`). ``"banked"`` (default): each agent's bank,
        started at ``alpha_i - V^o_i(0)`` and refilled by what the agent dissipates, pays for
        the set-point's moves toward a point ``lead`` ahead; ``W = V + sum_i B_i`` does not rise,
        so Prop. 4.3 holds with eq. (17) unchanged, and the agents arrive. ``"paper"``: eq. (6) as
        printed, whose certified runs stall at rest on their set-points.
    """

    agents: tuple[AgentParams, ...]
    R: float
    r: float
    h: float
    n: int = 2
    packing: Packing = "valid"
    deadlock_escape: bool = True
    setpoint: SetpointRule = "banked"

    def __post_init__(self) -> None:
        object.__setattr__(self, "agents", tuple(self.agents))
        if len(self.agents) < 1:
            raise ValueError("agents must hold at least one AgentParams")
        object.__setattr__(self, "n", checks.integer("n", self.n, 2))
        object.__setattr__(self, "deadlock_escape", checks.flag("deadlock_escape", self.deadlock_escape))
        for i, agent in enumerate(self.agents):
            if not isinstance(agent, AgentParams):
                raise TypeError(f"agents[{i}] must be an AgentParams, got {agent!r}")
            veh_n = getattr(agent.vehicle, "n", self.n)
            if veh_n != self.n:
                raise ValueError(f"agents[{i}].vehicle has dimension {veh_n}, the swarm has n = {self.n}")
        r = checks.positive("r", self.r)
        R = checks.finite("R", self.R)
        h = checks.finite("h", self.h)
        for name, value in (("r", r), ("R", R), ("h", h)):
            object.__setattr__(self, name, value)
        if not R > r:
            raise ValueError(f"the sensing radius R must exceed the avoidance radius r = {r}, got R = {R}")
        if not r <= h < R:
            raise ValueError(f"h must lie in [r, R) = [{r}, {R}) (Prop. 4.3), got h = {h}")
        if self.packing not in ("valid", "paper"):
            raise ValueError(f"packing must be 'valid' or 'paper', got {self.packing!r}")
        if self.setpoint not in SETPOINT_RULES:
            raise ValueError(f"setpoint must be one of {list(SETPOINT_RULES)}, got {self.setpoint!r}")

    @property
    def N(self) -> int:
        """Number of agents."""
        return len(self.agents)

    @property
    def nbar_paper(self) -> int:
        """Eq. (15) as printed (not a valid bound; reproduces Table I)."""
        return packing.nbar_paper(self.R, self.r, self.n)

    @property
    def nbar_valid(self) -> int:
        """A valid bound on the neighbours within R (packing into radius R + r/2)."""
        return packing.nbar_valid(self.R, self.r, self.n)

    @property
    def nbar(self) -> int:
        """The bound that sets ``mubar``, by ``packing``."""
        return self.nbar_valid if self.packing == "valid" else self.nbar_paper

    @property
    def neighbor_slots(self) -> int:
        """``K = min(nbar_valid, N - 1)``: most agents that can be within R of one (while > r apart)."""
        return min(self.nbar_valid, self.N - 1)

    @cached_property
    def mubar(self) -> np.ndarray:
        """Eq. (16): ``mubar_i = eps_i mu_i / (min(Nbar, N - 1) + beta_i)``, shape (N,)."""
        count = min(self.nbar, self.N - 1)
        return np.array([a.eps * a.mu / (count + a.beta) for a in self.agents])

    @cached_property
    def mubar_valid(self) -> np.ndarray:
        """Eq. (16) with the valid bound: the largest ``mubar`` for which Prop. 4.3(ii) is proved."""
        count = min(self.nbar_valid, self.N - 1)
        return np.array([a.eps * a.mu / (count + a.beta) for a in self.agents])

    @cached_property
    def eps(self) -> np.ndarray:
        """Prop. 4.3 actuation split per agent, shape (N,)."""
        return np.array([a.eps for a in self.agents])

    @cached_property
    def eta(self) -> np.ndarray:
        """Prop. 4.4 speed bound per agent, shape (N,)."""
        return np.array([a.eta for a in self.agents])

    def column(self, name: str) -> np.ndarray:
        """One agent parameter as an array over agents, e.g. ``column("mu")``."""
        return np.array([float(getattr(a, name)) for a in self.agents])

    def with_agents(self, **changes: float) -> SwarmParams:
        """A copy whose every agent has the given fields replaced, e.g. ``with_agents(alpha=0.1)``."""
        return replace(self, agents=tuple(replace(a, **changes) for a in self.agents))

    def __getstate__(self) -> dict:
        """Pickled and copied without the cached arrays: a copy rebuilds them on use, so its
        :attr:`kernel` is read-only again (a copied array is writable, and numba compiles the
        kernel once more for every array type it is given)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @cached_property
    def kernel(self) -> KernelAgents:
        """The arrays the closed-loop kernel reads (built once, read-only)."""
        k = KernelAgents(
            kind=np.array([a.vehicle.kind for a in self.agents], dtype=np.int64),
            vp=np.stack([a.vehicle.params for a in self.agents]),
            mu=self.column("mu"),
            mubar=self.mubar.copy(),
            kappa=self.column("kappa"),
            alpha=self.column("alpha"),
            beta=self.column("beta"),
            eps_setpoint=self.column("eps_setpoint"),
            kappa_o=self.column("kappa_o"),
            delta=self.column("delta"),
            upsilon=self.column("upsilon"),
            lead=self.column("lead") * self.column("alpha") / self.column("beta"),
            turn=np.radians(self.column("turn")),
            crowd_lead=self.column("crowd_lead") * self.column("alpha") / self.column("beta"),
            keep_right=self.column("keep_right"),
        )
        for arr in k:
            arr.setflags(write=False)
        return k
