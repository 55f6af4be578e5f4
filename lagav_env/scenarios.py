"""Validated scenario presets: the initial states and goals the environment starts from.

``make_scenario(name, rng, **overrides)`` builds the :class:`~lagav_env.scenario.Scenario` of one
preset of :data:`PRESETS`. Every random choice uses only the ``rng`` passed in (no global RNG), so
the same seed gives the same scenario. Unknown presets, unknown override keys and out-of-range
values raise ``ValueError`` naming what was wrong and what is allowed; the physics parameters
(``kappa``, ``beta``, ``a``, ``b``, ``kappa_o``, ``eps_setpoint``, ``delta``, ``upsilon``, the
relation ``r <= h < R``) are range-checked by :class:`~lagav_env.params.AgentParams` and
:class:`~lagav_env.params.SwarmParams`, whose errors pass through unchanged.

Presets
-------

=========== == ========================================= ======================== ==========
name        n  what                                      own overrides (default)  max_cycles
=========== == ========================================= ======================== ==========
paper12     2  Section VI / Table I, exactly (eq. (6)    ``alpha`` (0.688),       2000
               as printed)                               ``packing`` ("paper")
circle      2  N on a circle, goals antipodal            ``N`` (12), ``radius``,  2000
                                                         ``jitter`` (0 m)
random      2  random starts and goals in a square box   ``N`` (20), ``side``     2000
crossing    2  two single-file streams crossing at 0     ``N`` (12, even),        2000
                                                         ``angle`` (90 deg),
                                                         ``spacing`` (1.5 R)
sphere3d    3  N on a sphere (Fibonacci), antipodal      ``N`` (12), ``radius``   2000
formation   2  grid whose goals move (Remark 3.1)        ``N`` (9), ``speed``     1000
                                                         (0.05 m/s), ``heading``
                                                         (0 deg)
custom      2  your own layout from arrays (N, 2) or     ``starts``, ``goals``,   2000
            /3 (N, 3)                                    ``velocities`` (rest);
                                                         default: four agents
                                                         swap a square's corners
=========== == ========================================= ======================== ==========

``env_defaults`` of every preset is ``{"dt": 0.1, "max_cycles": ...}``: the environment step (s)
and the episode length in steps (the table's last column).

Common overrides (every preset except ``paper12``)
--------------------------------------------------

=================== ===================== ====================================================
key                 default               meaning
=================== ===================== ====================================================
``R``               6.0                   sensing radius (m)
``r``               2.0                   avoidance radius (m)
``h``               5.0                   full-avoidance radius of eq. (10), ``r <= h < R``
``mass``            1.0                   kg; one number or a sequence of N (heterogeneous)
``mu``              500.0                 actuation limit of eq. (2) (N); number or sequence of N
``kappa``           2.0                   damping of eq. (3)
``alpha``           None                  objective level of eq. (5); None: sized (see below)
``beta``            1.0                   objective slope of eq. (5)
``a``, ``b``        0.0, 1.0              eq. (7); ``a = 0`` starts the set-point at the goal
``kappa_o``         8.0                   set-point gain of eqs. (6), (22)
``eps_setpoint``    0.5                   the eps of eq. (6)
``delta``           0.2                   deadlock speed threshold of eq. (22) (m/s)
``upsilon``         0.5                   deadlock force threshold of eq. (22) (N)
``packing``         "valid"               neighbour bound behind mubar (eq. 16)
``deadlock_escape`` True                  apply eq. (22)
``vehicle``         "double_integrator"   or "terrain": ``TerrainVehicle(mass, 0.2, 0.5, n)``
``setpoint``        "banked"              set-point rule: "banked" or "paper" (eq. (6) as printed)
``lead``            1.5                   banked rule: lead ahead of the agent, in alpha / beta
``crowd_lead``      6.0                   banked rule: lead when the sensed avoidance force
                                          reaches mubar beta, in alpha / beta
``turn``            90.0                  banked rule: turn aside (degrees) while
                                          neighbours oppose the way to the goal
``keep_right``      0.3                   banked rule: turn left only when the neighbours'
                                          force has a leftward share above it, else right
=================== ===================== ====================================================

With ``alpha=None`` the common ``alpha`` is sized by
``design.size_alpha(scenario, form="eq17", margin=0.1)``, so eq. (17) holds with 10 % margin
at the preset's initial state and :func:`lagav_env.certificate.certify` proves the preset
collision-free (Prop. 4.3): every preset except ``paper12`` starts at rest with all pairs at least
``R`` apart. (Overriding ``packing="paper"`` or a large ``alpha`` voids that proof; ``certify``
says which premise fails.)

The set-point rule is the banked progression (``setpoint="banked"``, with ``lead``,
``crowd_lead``, ``turn`` and ``keep_right`` of :class:`~lagav_env.params.AgentParams`);
``setpoint="paper"`` is eq. (6) as printed, under which, with a certified ``alpha``, agents come
to rest on their set-points far from their goals (docs/design.md#section-vi).
The actuation (``mu = 500`` N for 1 kg, ``kappa = 2``) and the episodes (200 s) are chosen so
that the certified law does the task within the episode where it can: measured by
``python bench/banked_presets.py`` (docs/results.md#the-banked-set-point-progression).

With ``vehicle="terrain"`` the given ``kappa`` is kept; if it does not exceed
``gamma lam_hi / lam_lo`` (eq. 3), :class:`~lagav_env.params.AgentParams` raises. The defaults
(``kappa = 2``, terrain amplitude 0.2 m, wavenumber 0.5 /m) are far inside the bound.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from lagav_env import checks, paper
from lagav_env.certificate import size_alpha
from lagav_env.params import SETPOINT_RULES, AgentParams, SwarmParams
from lagav_env.scenario import Scenario, pair_distances
from lagav_env.vehicles import DoubleIntegrator, TerrainVehicle, Vehicle

#: ``builder(rng, **values) -> Scenario``; ``values`` holds every key of the preset's defaults.
Builder = Callable[..., Scenario]

#: Environment step (s) shared by all presets.
ENV_DT = 0.1
#: Separation factor of the default geometries: neighbours start (and end) 1.05 R apart.
SEPARATION = 1.05
#: Smallest default radius of the ring and sphere presets (m).
MIN_RADIUS = 10.0
#: Terrain of ``vehicle="terrain"``: ``z = A sum_k cos(w q_k)``.
TERRAIN_AMPLITUDE = 0.2
TERRAIN_WAVENUMBER = 0.5
VEHICLES = ("double_integrator", "terrain")
PACKINGS = ("valid", "paper")

#: Defaults of the overrides every configurable preset accepts.
COMMON_DEFAULTS: Mapping[str, Any] = MappingProxyType(
    {
        "R": 6.0,
        "r": 2.0,
        "h": 5.0,
        "mass": 1.0,
        "mu": 500.0,
        "kappa": 2.0,
        "alpha": None,
        "beta": 1.0,
        "a": 0.0,
        "b": 1.0,
        "kappa_o": 8.0,
        "eps_setpoint": 0.5,
        "delta": 0.2,
        "upsilon": 0.5,
        "packing": "valid",
        "deadlock_escape": True,
        "vehicle": "double_integrator",
        "setpoint": "banked",
        "lead": 1.5,
        "crowd_lead": 6.0,
        "turn": 90.0,
        "keep_right": 0.3,
    }
)


@dataclass(frozen=True)
class Preset:
    """One named preset.

    Parameters
    ----------
    name : str
        Registry key (also the ``Scenario.name`` it builds).
    builder : callable
        ``builder(rng, **values) -> Scenario``; ``values`` are ``defaults`` updated by the
        validated-by-name overrides (the builder validates the values).
    description : str
        One line for listings.
    defaults : mapping
        Every override key the preset accepts, with its default (``None``: computed).
    env_defaults : mapping
        What the environment reads: ``dt`` (s) and ``max_cycles`` (steps).
    fixed : bool
        The preset reproduces a fixed example; the error for an unknown key says so.
    """

    name: str
    builder: Builder
    description: str
    defaults: Mapping[str, Any]
    env_defaults: Mapping[str, Any]
    fixed: bool = field(default=False, kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "defaults", MappingProxyType(dict(self.defaults)))
        object.__setattr__(self, "env_defaults", MappingProxyType(dict(self.env_defaults)))

    @property
    def allowed(self) -> tuple[str, ...]:
        """The override keys, sorted."""
        return tuple(sorted(self.defaults))

    def make(self, rng: np.random.Generator, **overrides: Any) -> Scenario:
        """Build the scenario; see :func:`make_scenario`."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                f"rng must be a numpy.random.Generator (e.g. np.random.default_rng(seed)), got {rng!r}"
            )
        unknown = sorted(set(overrides) - set(self.defaults))
        if unknown:
            if self.fixed:
                raise ValueError(
                    f"{self.name} is the paper's fixed example ({self.description}); it accepts only "
                    f"{list(self.allowed)}, got {unknown}. Use another preset for a configurable swarm."
                )
            raise ValueError(
                f"unknown override {unknown[0]!r} for preset {self.name!r}"
                + (f" (also unknown: {unknown[1:]})" if len(unknown) > 1 else "")
                + f"; allowed keys: {list(self.allowed)}"
            )
        return self.builder(rng, **{**self.defaults, **overrides})


# --------------------------------------------------------------------------------------------
# validation


def _choice(name: str, value: Any, choices: Sequence[Any]) -> Any:
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def _per_agent(name: str, value: Any, N: int) -> np.ndarray:
    """One positive number per agent from a number or a sequence of N numbers."""
    if isinstance(value, (numbers.Real, np.ndarray)) and np.ndim(value) == 0:
        return np.full(N, checks.positive(name, value.item() if isinstance(value, np.ndarray) else value))
    if isinstance(value, str) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(
            f"{name} must be a finite number > 0 or a sequence of N = {N} of them, got {value!r}"
        )
    if len(value) != N or np.ndim(value) != 1:
        raise ValueError(
            f"{name} must be one number or a sequence of N = {N} numbers (one per agent), "
            f"got {len(value)} entries"
        )
    return np.array([checks.positive(f"{name}[{i}]", v) for i, v in enumerate(value)])


def _vehicle(kind: str, mass: float, n: int) -> Vehicle:
    if kind == "terrain":
        return TerrainVehicle(mass, amplitude=TERRAIN_AMPLITUDE, wavenumber=TERRAIN_WAVENUMBER, n=n)
    return DoubleIntegrator(mass)


def _common(values: Mapping[str, Any]) -> dict[str, Any]:
    """Type-check the common overrides (ranges of physics parameters: AgentParams/SwarmParams)."""
    out = dict(values)
    for key in ("R", "r", "h"):
        out[key] = checks.positive(key, values[key], note="(m)")
    for key in (
        "kappa",
        "beta",
        "a",
        "b",
        "kappa_o",
        "eps_setpoint",
        "delta",
        "upsilon",
        "lead",
        "crowd_lead",
        "turn",
        "keep_right",
    ):
        out[key] = checks.finite(key, values[key])
    if values["alpha"] is not None:
        out["alpha"] = checks.positive("alpha", values["alpha"], note="(or None to size it by eq. (17))")
    _choice("packing", values["packing"], PACKINGS)
    _choice("vehicle", values["vehicle"], VEHICLES)
    _choice("setpoint", values["setpoint"], SETPOINT_RULES)
    out["deadlock_escape"] = checks.flag("deadlock_escape", values["deadlock_escape"])
    return out


def _assemble(
    name: str,
    values: Mapping[str, Any],
    q0: np.ndarray,
    goals: np.ndarray,
    goal_path: Callable[[float], np.ndarray] | None = None,
    v0: np.ndarray | None = None,
) -> Scenario:
    """Agents, swarm and scenario (at rest unless ``v0``) from validated ``values``; size ``alpha``
    if it is None."""
    N, n = q0.shape
    mass = _per_agent("mass", values["mass"], N)
    mu = _per_agent("mu", values["mu"], N)
    alpha = 1.0 if values["alpha"] is None else values["alpha"]  # placeholder, replaced below
    agents = tuple(
        AgentParams(
            vehicle=_vehicle(values["vehicle"], mass[i], n),
            mu=mu[i],
            kappa=values["kappa"],
            alpha=alpha,
            beta=values["beta"],
            a=values["a"],
            b=values["b"],
            kappa_o=values["kappa_o"],
            eps_setpoint=values["eps_setpoint"],
            delta=values["delta"],
            upsilon=values["upsilon"],
            lead=values["lead"],
            crowd_lead=values["crowd_lead"],
            turn=values["turn"],
            keep_right=values["keep_right"],
        )
        for i in range(N)
    )
    params = SwarmParams(
        agents=agents,
        R=values["R"],
        r=values["r"],
        h=values["h"],
        n=n,
        packing=values["packing"],
        deadlock_escape=bool(values["deadlock_escape"]),
        setpoint=values["setpoint"],
    )
    scenario = Scenario(name, params, q0, np.zeros_like(q0) if v0 is None else v0, goals, goal_path)
    if values["alpha"] is None:
        sized = size_alpha(scenario, form="eq17", margin=0.1)
        scenario = replace(scenario, params=params.with_agents(alpha=sized))
    return scenario


def _min_distance(q: np.ndarray) -> float:
    return float(pair_distances(q).min())


# --------------------------------------------------------------------------------------------
# presets


def build_paper12(rng: np.random.Generator, alpha: Any, packing: Any) -> Scenario:
    """The paper's Section VI example, exactly :func:`lagav_env.paper.section_vi`.

    Twelve double integrators with the parameters of Table I (``R = 6``, ``r = 4``, ``h = 5.5``),
    initial speed 2 m/s toward the goals. Only ``alpha`` (default 0.688, as printed) and ``packing``
    (default ``"paper"``, eq. (15) as printed) may change. With the printed values eq. (17) fails,
    so ``certify`` does not prove this example collision-free (see :mod:`lagav_env.paper`).
    ``rng`` is unused: the example is deterministic.
    """
    del rng
    return paper.section_vi(
        alpha=checks.positive("alpha", alpha), packing=_choice("packing", packing, PACKINGS)
    )


def _ring_min_radius(N: int, separation: float) -> float:
    """Radius at which N evenly spaced points on a circle are ``separation`` apart along the chord."""
    return separation / (2.0 * math.sin(math.pi / N))


def build_circle(rng: np.random.Generator, N: Any, radius: Any, jitter: Any, **common: Any) -> Scenario:
    """N agents evenly on a circle about the origin, each going to its antipode, from rest.

    ``radius`` defaults to the smallest at which neighbours are ``1.05 R + 2 jitter`` apart along
    the chord, but at least 10 m; an explicit ``radius`` must keep neighbours at least ``R`` apart.
    The goals are the points reflected through the centre, so every path crosses the centre.
    ``jitter`` (m, default 0: the same episode for every seed) moves each start and each goal by a
    uniform draw from the disc of that radius (from ``rng``), so that seeded episodes differ.
    """
    N = checks.integer("N", N, 2)
    jitter = checks.nonnegative("jitter", jitter, note="(m)")
    values = _common(common)
    R = values["R"]
    if radius is None:
        radius = max(MIN_RADIUS, _ring_min_radius(N, SEPARATION * R + 2 * jitter))
    else:
        radius = checks.positive("radius", radius, note="(m)")
        least = _ring_min_radius(N, R)
        if radius < least * (1 - 1e-12):
            raise ValueError(
                f"radius must be >= {least:.6g} m so that the {N} agents start at least R = {R} apart, "
                f"got {radius!r}"
            )
    theta = 2.0 * math.pi * np.arange(N) / N
    ring = radius * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    q0, goals = ring + _disc(rng, N, jitter), -ring + _disc(rng, N, jitter)
    if jitter > 0 and min(_min_distance(q0), _min_distance(goals)) < R:
        raise ValueError(
            f"jitter {jitter} m lets starts or goals come closer than R = {R} on a ring of radius "
            f"{radius:.4g} m; enlarge the radius or lower the jitter"
        )
    return _assemble("circle", values, q0, goals)


def _disc(rng: np.random.Generator, N: int, radius: float) -> np.ndarray:
    """N points uniform in the disc of ``radius`` about the origin (zeros without drawing for 0)."""
    if radius == 0:
        return np.zeros((N, 2))
    angle = rng.uniform(0.0, 2.0 * math.pi, N)
    rho = radius * np.sqrt(rng.uniform(0.0, 1.0, N))
    return np.stack([rho * np.cos(angle), rho * np.sin(angle)], axis=1)


def _sample_separated(rng: np.random.Generator, N: int, side: float, R: float, what: str) -> np.ndarray:
    """N points uniform in ``[-side/2, side/2]^2``, pairwise >= R, by sequential rejection sampling."""
    batch, batches_per_point, restarts = 128, 8, 10
    for _ in range(restarts):
        points = np.empty((N, 2))
        for k in range(N):
            for _ in range(batches_per_point):
                cand = rng.uniform(-side / 2, side / 2, size=(batch, 2))
                if k == 0:
                    points[0] = cand[0]
                    break
                d = np.linalg.norm(cand[:, None, :] - points[None, :k, :], axis=-1).min(axis=1)
                ok = np.flatnonzero(d >= R)
                if ok.size:
                    points[k] = cand[ok[0]]
                    break
            else:
                break  # agent k did not fit: start over
        else:
            return points
    raise ValueError(
        f"random: could not place {N} {what} pairwise at least R = {R} apart in a box of side {side:.6g} "
        f"after {restarts} attempts of {batch * batches_per_point} draws per agent; enlarge side "
        f"(default max(30, 1.6 R sqrt(N)) = {default_side(N, R):.6g}) or lower N"
    )


def default_side(N: int, R: float) -> float:
    """Default box side of the ``random`` preset: ``max(30, 1.6 R sqrt(N))`` metres."""
    return max(30.0, 1.6 * R * math.sqrt(N))


def build_random(rng: np.random.Generator, N: Any, side: Any, **common: Any) -> Scenario:
    """N agents with random starts and random goals in a square box centred on the origin.

    Starts are pairwise at least ``R`` apart, and so are goals (sequential rejection sampling,
    starts first, then goals, all from ``rng``). ``side`` defaults to ``max(30, 1.6 R sqrt(N))``
    (m), which leaves the sampler plenty of room; an infeasible ``side`` raises ``ValueError``.
    """
    N = checks.integer("N", N, 2)
    values = _common(common)
    R = values["R"]
    side = default_side(N, R) if side is None else checks.positive("side", side, note="(m)")
    q0 = _sample_separated(rng, N, side, R, "starts")
    goals = _sample_separated(rng, N, side, R, "goals")
    return _assemble("random", values, q0, goals)


def build_crossing(rng: np.random.Generator, N: Any, angle: Any, spacing: Any, **common: Any) -> Scenario:
    """Two single-file streams of N/2 agents crossing at the origin.

    Stream A travels along +x, stream B along ``(cos angle, sin angle)``; ``angle`` in degrees,
    in (0, 180). Within a stream the agents are ``spacing`` apart (default ``1.5 R``, at least
    ``R``) along its direction, all behind the crossing point; the front agents of both streams
    are ``f = max(spacing, 1.05 R / (2 sin(angle/2)))`` from it, which keeps every pair of the two
    streams at least ``1.05 R`` apart (two points on rays at angle theta, both at least ``f`` from
    the apex, are at least ``2 f sin(theta/2)`` apart).

    Goals: the stream's starts mirrored through the crossing point along the stream's direction.
    Mirroring each agent's own start would reverse the order of the file (the leader would stop
    first and block the rest on a line), so the mirrored positions are assigned in order: the
    k-th agent from the front goes to the k-th mirrored position from the front, and every agent
    travels ``2 f + (N/2 - 1) spacing``. ``rng`` is unused.
    """
    del rng
    N = checks.integer("N", N, 2)
    if N % 2:
        raise ValueError(f"N must be even for crossing (two streams of N/2 agents), got {N}")
    angle = checks.in_range(
        "angle", angle, 0, 180, low_open=True, high_open=True, note="degrees (the angle between the streams)"
    )
    values = _common(common)
    R = values["R"]
    spacing = 1.5 * R if spacing is None else checks.positive("spacing", spacing, note="(m)")
    if spacing < R:
        raise ValueError(
            f"spacing must be >= R = {R} m so that agents in a stream start at least R apart, got {spacing!r}"
        )
    theta = math.radians(angle)
    front = max(spacing, SEPARATION * R / (2.0 * math.sin(theta / 2)))
    m = N // 2
    along = front + spacing * np.arange(m)  # distance behind the crossing point, front first
    q0, goals = [], []
    for direction in (np.array([1.0, 0.0]), np.array([math.cos(theta), math.sin(theta)])):
        q0.append(-along[:, None] * direction)
        goals.append(along[::-1, None] * direction)  # order-preserving mirror
    return _assemble("crossing", values, np.concatenate(q0), np.concatenate(goals))


def fibonacci_sphere(N: int) -> np.ndarray:
    """N points of the Fibonacci lattice on the unit sphere, shape (N, 3)."""
    i = np.arange(N) + 0.5
    z = 1.0 - 2.0 * i / N
    rho = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * np.arange(N)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def build_sphere3d(rng: np.random.Generator, N: Any, radius: Any, **common: Any) -> Scenario:
    """N agents in 3-D (n = 3) on a sphere about the origin (Fibonacci lattice), goals antipodal.

    ``radius`` defaults to the smallest making every pair ``1.05 R`` apart, but at least 10 m; an
    explicit ``radius`` must keep every pair at least ``R`` apart. The goals are the starts reflected
    through the centre (an isometry, so they are as far apart as the starts). ``rng`` is unused.
    """
    del rng
    N = checks.integer("N", N, 2)
    values = _common(common)
    R = values["R"]
    unit = fibonacci_sphere(N)
    d_unit = _min_distance(unit)
    if radius is None:
        radius = max(MIN_RADIUS, SEPARATION * R / d_unit)
    else:
        radius = checks.positive("radius", radius, note="(m)")
        if radius < R / d_unit * (1 - 1e-12):
            raise ValueError(
                f"radius must be >= {R / d_unit:.6g} m so that the {N} agents start at least R = {R} apart, "
                f"got {radius!r}"
            )
    q0 = radius * unit
    return _assemble("sphere3d", values, q0, -q0)


@dataclass(frozen=True, eq=False)
class LinearGoalPath:
    """Goals moving at constant velocity: ``q*(t) = start + t velocity`` (Remark 3.1).

    A picklable callable for ``Scenario.goal_path``. ``start`` (N, n); ``velocity`` (n,), shared.
    """

    start: np.ndarray
    velocity: np.ndarray

    def __post_init__(self) -> None:
        for name in ("start", "velocity"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __call__(self, t: float) -> np.ndarray:
        return self.start + float(t) * self.velocity


def grid_offsets(N: int, spacing: float) -> np.ndarray:
    """N positions of a square grid, ``ceil(sqrt(N))`` columns filled row by row, centroid at 0."""
    cols = math.ceil(math.sqrt(N))
    k = np.arange(N)
    grid = spacing * np.stack([k % cols, -(k // cols)], axis=1).astype(float)
    return grid - grid.mean(axis=0)


def build_formation(rng: np.random.Generator, N: Any, speed: Any, heading: Any, **common: Any) -> Scenario:
    """A grid formation whose goals move slowly along a straight line (Remark 3.1).

    The N goals are the points of a square grid with spacing ``1.5 R`` (``ceil(sqrt(N))`` columns
    filled row by row, so any N >= 2 works; a perfect square gives a full square) centred on the
    formation's centre, which starts at the origin and moves at ``speed`` m/s (>= 0, default 0.05)
    in direction ``heading`` degrees (from +x, counter-clockwise; default 0):
    ``goal_path(t) = offsets + t speed (cos heading, sin heading)``. The grid keeps its axes
    whatever the heading. Each agent starts at its grid position displaced by a random vector
    (uniform in the disk of radius ``0.2 R``, from ``rng``), so pairs start at least
    ``1.5 R - 0.4 R = 1.1 R`` apart.
    """
    N = checks.integer("N", N, 2)
    speed = checks.nonnegative("speed", speed, note="(m/s, the speed of the formation's centre)")
    heading = checks.finite("heading", heading)
    values = _common(common)
    R = values["R"]
    offsets = grid_offsets(N, 1.5 * R)
    h = math.radians(heading)
    path = LinearGoalPath(offsets, speed * np.array([math.cos(h), math.sin(h)]))
    rho = 0.2 * R * np.sqrt(rng.uniform(size=N))
    phi = rng.uniform(0.0, 2.0 * math.pi, size=N)
    q0 = offsets + rho[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    assert _min_distance(q0) >= R  # 1.1 R by construction
    return _assemble("formation", values, q0, path(0.0), goal_path=path)


#: The default layout of ``custom``: four agents swapping the corners of a square of side 2 R.
CUSTOM_EXAMPLE = {"starts": [[-6.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-6.0, 6.0]],
                  "goals": [[6.0, 6.0], [-6.0, 6.0], [-6.0, -6.0], [6.0, -6.0]]}  # fmt: skip


def build_custom(
    rng: np.random.Generator, starts: Any, goals: Any, velocities: Any, **common: Any
) -> Scenario:
    """Your own layout: ``starts`` and ``goals``, arrays (or nested lists) of shape (N, n) with
    n = 2 or 3, and optional initial ``velocities`` of the same shape (default: at rest).

    Per-agent ``mass`` and ``mu`` take a sequence of N, as in every preset. Starts and goals may
    be anywhere (``certify`` says whether the start is covered: agents closer than R void eq. (17),
    and coincident starts are refused). ``rng`` is unused. Defaults: :data:`CUSTOM_EXAMPLE`.
    """
    del rng
    q0 = _layout("starts", starts)
    N, n = q0.shape
    goals = _layout("goals", goals, (N, n))
    v0 = np.zeros((N, n)) if velocities is None else _layout("velocities", velocities, (N, n))
    return _assemble("custom", _common(common), q0, goals, v0=v0)


def _layout(name: str, value: Any, shape: tuple[int, int] | None = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers of shape (N, n), got {value!r}") from None
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or arr.shape[0] < 1:
        raise ValueError(f"{name} must have shape (N, 2) or (N, 3), got {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have the shape of starts {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _env(max_cycles: int) -> dict[str, Any]:
    return {"dt": ENV_DT, "max_cycles": max_cycles}


def _preset(name: str, builder: Builder, description: str, own: dict[str, Any], max_cycles: int) -> Preset:
    return Preset(name, builder, description, {**own, **COMMON_DEFAULTS}, _env(max_cycles))


#: The registry: preset name -> :class:`Preset`.
PRESETS: dict[str, Preset] = {
    "paper12": Preset(
        "paper12",
        build_paper12,
        "Section VI, Table I: two teams of six double integrators swap sides",
        {"alpha": paper.ALPHA_TABLE_I, "packing": "paper"},
        _env(2000),
        fixed=True,
    ),
    "circle": _preset(
        "circle",
        build_circle,
        "N agents on a circle, goals antipodal",
        {"N": 12, "radius": None, "jitter": 0.0},
        2000,
    ),
    "random": _preset(
        "random", build_random, "random starts and goals in a square box", {"N": 20, "side": None}, 2000
    ),
    "crossing": _preset(
        "crossing",
        build_crossing,
        "two single-file streams crossing at the origin",
        {"N": 12, "angle": 90.0, "spacing": None},
        2000,
    ),
    "sphere3d": _preset(
        "sphere3d",
        build_sphere3d,
        "N agents on a sphere in 3-D, goals antipodal",
        {"N": 12, "radius": None},
        2000,
    ),
    "formation": _preset(
        "formation",
        build_formation,
        "grid formation tracking slowly moving goals (Remark 3.1)",
        {"N": 9, "speed": 0.05, "heading": 0.0},
        1000,
    ),
    "custom": _preset(
        "custom",
        build_custom,
        "your own starts and goals (2-D or 3-D)",
        {**CUSTOM_EXAMPLE, "velocities": None},
        2000,
    ),
}


def make_scenario(name: str, rng: np.random.Generator, **overrides: Any) -> Scenario:
    """Build preset ``name`` of :data:`PRESETS` with ``overrides`` of its defaults.

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS`.
    rng : numpy.random.Generator
        The only source of randomness (``random`` and ``formation`` use it).
    **overrides
        Keys of ``PRESETS[name].defaults``; see the module docstring.

    Raises
    ------
    ValueError
        Unknown preset (lists the known ones), unknown key (names it, lists the allowed ones),
        or a value out of range (names the parameter and its range).
    """
    try:
        preset = PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown preset {name!r}; known presets: {sorted(PRESETS)}") from None
    return preset.make(rng, **overrides)
