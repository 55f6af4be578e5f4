"""Lagrangian vehicle models, eq. (1): ``M(q) q'' + C(q, q') q' = u``.

Each model provides the inertia matrix ``M(q)``, the Coriolis/centrifugal matrix ``C(q, q')``
and the constants of Properties 2.2-2.3 (``lam_lo I <= M <= lam_hi I``, ``||C|| <= gamma ||q'||``).
Property 2.1 (``M' = C + C^T``) holds by construction because ``C`` is built from the Christoffel
symbols of ``M``.

The physics of every model lives in the ``@njit`` functions below, dispatched on an integer
``kind`` with a small per-agent parameter vector, so that the closed-loop kernel in
:mod:`lagav_env.sim`, the environment and the tests all call the same code. The Python classes
are thin descriptions (validation, bounds, and numpy entry points for inspection and tests).

Shipped models
--------------
``DoubleIntegrator`` (kind 0)
    ``M = m I``, ``C = 0``: the paper's Section VI example. ``lam_lo = lam_hi = m``, ``gamma = 0``.
``TerrainVehicle`` (kind 1)
    A point mass ``m`` constrained to the smooth terrain ``z = f(q)``,
    ``f(q) = A sum_k cos(w q_k)``, with gravity compensated (as the paper assumes). Its kinetic
    energy ``m/2 (|q'|^2 + (g . q')^2)`` with ``g = grad f`` gives ``M(q) = m (I + g g^T)``; the
    Christoffel symbols ``Gamma_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) = m g_i H_jk``
    (``H`` the Hessian of ``f``) give ``C(q, q') = m g (H q')^T``. Bounds: ``lam_lo = m``,
    ``lam_hi = m (1 + n A^2 w^2)``, ``gamma = m sqrt(n) A^2 w^3``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numba import njit

DOUBLE_INTEGRATOR = 0
TERRAIN = 1
N_VEHICLE_PARAMS = 3  # length of the per-agent parameter vector the kernel receives


@njit(cache=True)
def _terrain_slope(q, vp, g, H_diag):
    """Fill ``g = grad f`` and the diagonal of ``H = hess f`` for ``f = A sum_k cos(w q_k)``."""
    A, w = vp[1], vp[2]
    for k in range(q.shape[0]):
        g[k] = -A * w * math.sin(w * q[k])
        H_diag[k] = -A * w * w * math.cos(w * q[k])


@njit(cache=True)
def kinetic_energy(kind, vp, q, v):
    """``1/2 q'^T M(q) q'`` for one agent."""
    m = vp[0]
    vv = 0.0
    for k in range(v.shape[0]):
        vv += v[k] * v[k]
    if kind == DOUBLE_INTEGRATOR:
        return 0.5 * m * vv
    n = q.shape[0]
    g = np.empty(n)
    H = np.empty(n)
    _terrain_slope(q, vp, g, H)
    gv = 0.0
    for k in range(n):
        gv += g[k] * v[k]
    return 0.5 * m * (vv + gv * gv)


@njit(cache=True)
def mass_matrix(kind, vp, q):
    """Inertia matrix ``M(q)`` of one agent, shape ``(n, n)``."""
    n = q.shape[0]
    M = np.eye(n) * vp[0]
    if kind == TERRAIN:
        g = np.empty(n)
        H = np.empty(n)
        _terrain_slope(q, vp, g, H)
        for i in range(n):
            for j in range(n):
                M[i, j] += vp[0] * g[i] * g[j]
    return M


@njit(cache=True)
def coriolis_matrix(kind, vp, q, v):
    """Coriolis/centrifugal matrix ``C(q, q')`` of one agent, from the Christoffel symbols of ``M``."""
    n = q.shape[0]
    C = np.zeros((n, n))
    if kind == TERRAIN:
        g = np.empty(n)
        H = np.empty(n)
        _terrain_slope(q, vp, g, H)
        for i in range(n):
            for j in range(n):
                C[i, j] = vp[0] * g[i] * H[j] * v[j]
    return C


@njit(cache=True)
def acceleration(kind, vp, q, v, u, out):
    """Forward dynamics of eq. (1): ``out = M(q)^{-1} (u - C(q, q') q')``."""
    m = vp[0]
    n = q.shape[0]
    if kind == DOUBLE_INTEGRATOR:
        for k in range(n):
            out[k] = u[k] / m
        return
    g = np.empty(n)
    H = np.empty(n)
    _terrain_slope(q, vp, g, H)
    vHv = 0.0
    gg = 0.0
    for k in range(n):
        vHv += H[k] * v[k] * v[k]
        gg += g[k] * g[k]
    # w = u - C q' = u - m g (q'^T H q'); M^{-1} w = (w - g (g.w) / (1 + |g|^2)) / m (Sherman-Morrison)
    gw = 0.0
    for k in range(n):
        out[k] = u[k] - m * g[k] * vHv
        gw += g[k] * out[k]
    for k in range(n):
        out[k] = (out[k] - g[k] * gw / (1.0 + gg)) / m


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return value


class Vehicle(ABC):
    """A Lagrangian vehicle model (eq. 1) with the bounds of Properties 2.2-2.3.

    Subclasses are frozen dataclasses that name their ``kind`` and pack their parameters for the
    kernel; adding a model means adding its branch to the ``@njit`` functions of this module.
    """

    kind: int

    @property
    @abstractmethod
    def params(self) -> np.ndarray:
        """Per-agent parameter vector of length ``N_VEHICLE_PARAMS`` passed to the kernel."""

    @property
    @abstractmethod
    def lam_lo(self) -> float:
        """Lower inertia bound of Property 2.2."""

    @property
    @abstractmethod
    def lam_hi(self) -> float:
        """Upper inertia bound of Property 2.2."""

    @property
    @abstractmethod
    def gamma(self) -> float:
        """Coriolis bound of Property 2.3: ``||C(q, q')|| <= gamma ||q'||``."""

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)``."""
        return mass_matrix(self.kind, self.params, np.asarray(q, dtype=float))

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``C(q, q')``."""
        q = np.asarray(q, dtype=float)
        return coriolis_matrix(self.kind, self.params, q, np.asarray(v, dtype=float))

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``q'' = M(q)^{-1} (u - C(q, q') q')``."""
        q = np.asarray(q, dtype=float)
        out = np.empty_like(q)
        acceleration(self.kind, self.params, q, np.asarray(v, float), np.asarray(u, float), out)
        return out


@dataclass(frozen=True)
class DoubleIntegrator(Vehicle):
    """``m q'' = u`` in any dimension: the model of the paper's Section VI."""

    mass: float
    kind = DOUBLE_INTEGRATOR

    def __post_init__(self) -> None:
        _check_positive("mass", self.mass)

    @property
    def params(self) -> np.ndarray:
        return np.array([self.mass, 0.0, 0.0])

    @property
    def lam_lo(self) -> float:
        return float(self.mass)

    @property
    def lam_hi(self) -> float:
        return float(self.mass)

    @property
    def gamma(self) -> float:
        return 0.0


@dataclass(frozen=True)
class TerrainVehicle(Vehicle):
    """Point mass on the terrain ``z = A sum_k cos(w q_k)``: configuration-dependent ``M(q)``.

    ``n`` is the dimension of ``q`` and enters the bounds: ``lam_hi = m (1 + n A^2 w^2)``,
    ``gamma = m sqrt(n) A^2 w^3``.
    """

    mass: float
    amplitude: float
    wavenumber: float
    n: int = 2
    kind = TERRAIN

    def __post_init__(self) -> None:
        _check_positive("mass", self.mass)
        _check_positive("amplitude", self.amplitude)
        _check_positive("wavenumber", self.wavenumber)
        if not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise ValueError(f"n must be a positive integer, got {self.n!r}")

    @property
    def params(self) -> np.ndarray:
        return np.array([self.mass, self.amplitude, self.wavenumber])

    @property
    def lam_lo(self) -> float:
        return float(self.mass)

    @property
    def lam_hi(self) -> float:
        return float(self.mass * (1 + self.n * (self.amplitude * self.wavenumber) ** 2))

    @property
    def gamma(self) -> float:
        return float(self.mass * math.sqrt(self.n) * self.amplitude**2 * self.wavenumber**3)
