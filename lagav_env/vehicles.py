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

from lagav_env import checks
from lagav_env._jit import njit_inline, njit_leaf

DOUBLE_INTEGRATOR = 0
TERRAIN = 1
N_VEHICLE_PARAMS = 3  # length of the per-agent parameter vector the kernel receives


@njit_leaf
def _slope(vp, i, x):
    """``g_k = df/dq_k`` of ``f = A sum_k cos(w q_k)`` at ``q_k = x``, agent ``i``."""
    return -vp[i, 1] * vp[i, 2] * math.sin(vp[i, 2] * x)


@njit_leaf
def _curvature(vp, i, x):
    """``H_kk = d^2 f / dq_k^2`` at ``q_k = x`` (the Hessian of ``f`` is diagonal)."""
    return -vp[i, 1] * vp[i, 2] * vp[i, 2] * math.cos(vp[i, 2] * x)


@njit_inline
def kinetic_energy(kind, vp, q, v, i):
    """``1/2 q_i'^T M(q_i) q_i'`` of agent ``i`` (rows of ``q``, ``v``; ``vp`` holds one row per agent)."""
    vv = 0.0
    gv = 0.0
    for k in range(q.shape[1]):
        vv += v[i, k] * v[i, k]
        if kind == TERRAIN:
            gv += _slope(vp, i, q[i, k]) * v[i, k]
    return 0.5 * vp[i, 0] * (vv + gv * gv)


@njit(cache=True)
def kinetic_energies(kind, vp, q, v, out):
    """:func:`kinetic_energy` of every agent of every swarm into ``out`` (S, N): ``q``, ``v``
    (S, N, n) float64, ``kind`` (N,) int64, ``vp`` one row per agent."""
    for s in range(q.shape[0]):
        for i in range(q.shape[1]):
            out[s, i] = kinetic_energy(kind[i], vp, q[s], v[s], i)
    return out


@njit(cache=True)
def mass_matrix(kind, vp, q, i):
    """Inertia matrix ``M(q_i)``, shape ``(n, n)``: ``m I``, plus ``m g g^T`` on terrain."""
    n = q.shape[1]
    M = np.eye(n) * vp[i, 0]
    if kind == TERRAIN:
        for a in range(n):
            for b in range(n):
                M[a, b] += vp[i, 0] * _slope(vp, i, q[i, a]) * _slope(vp, i, q[i, b])
    return M


@njit(cache=True)
def coriolis_matrix(kind, vp, q, v, i):
    """``C(q_i, q_i')`` from the Christoffel symbols of ``M``: ``m g (H q')^T`` on terrain."""
    n = q.shape[1]
    C = np.zeros((n, n))
    if kind == TERRAIN:
        for a in range(n):
            for b in range(n):
                C[a, b] = vp[i, 0] * _slope(vp, i, q[i, a]) * _curvature(vp, i, q[i, b]) * v[i, b]
    return C


@njit_inline
def mass_times(kind, vp, q, i, x, out):
    """``out = M(q_i) x`` (``x``, ``out`` of length n)."""
    n = q.shape[1]
    gx = 0.0
    if kind == TERRAIN:
        for k in range(n):
            gx += _slope(vp, i, q[i, k]) * x[k]
    for k in range(n):
        out[k] = vp[i, 0] * x[k]
        if kind == TERRAIN:
            out[k] += vp[i, 0] * _slope(vp, i, q[i, k]) * gx


@njit_inline
def acceleration(kind, vp, q, v, i, u, out):
    """Forward dynamics of eq. (1) for agent ``i``: ``out = M^{-1} (u - C q_i') q_i'`` (``u`` of length n)."""
    m = vp[i, 0]
    n = q.shape[1]
    if kind == DOUBLE_INTEGRATOR:
        for k in range(n):
            out[k] = u[k] / m
        return
    # w = u - C q' = u - m g (q'^T H q'); M^{-1} w = (w - g (g.w) / (1 + |g|^2)) / m (Sherman-Morrison)
    vHv = 0.0
    gg = 0.0
    for k in range(n):
        vHv += _curvature(vp, i, q[i, k]) * v[i, k] * v[i, k]
        gg += _slope(vp, i, q[i, k]) ** 2
    gw = 0.0
    for k in range(n):
        out[k] = u[k] - m * _slope(vp, i, q[i, k]) * vHv
        gw += _slope(vp, i, q[i, k]) * out[k]
    for k in range(n):
        out[k] = (out[k] - _slope(vp, i, q[i, k]) * gw / (1.0 + gg)) / m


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

    def _rows(self, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
        return (self.params[None, :], *(np.asarray(a, dtype=float)[None, :] for a in arrays))

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)``."""
        return mass_matrix(self.kind, *self._rows(q), 0)

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``C(q, q')``."""
        return coriolis_matrix(self.kind, *self._rows(q, v), 0)

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """``1/2 q'^T M(q) q'``."""
        return kinetic_energy(self.kind, *self._rows(q, v), 0)

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``q'' = M(q)^{-1} (u - C(q, q') q')``."""
        vp, qq, vv = self._rows(q, v)
        out = np.empty(qq.shape[1])
        acceleration(self.kind, vp, qq, vv, 0, np.asarray(u, dtype=float), out)
        return out


@dataclass(frozen=True)
class DoubleIntegrator(Vehicle):
    """``m q'' = u`` in any dimension: the model of the paper's Section VI."""

    mass: float
    kind = DOUBLE_INTEGRATOR

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", checks.positive("mass", self.mass))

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
        for name in ("mass", "amplitude", "wavenumber"):
            object.__setattr__(self, name, checks.positive(name, getattr(self, name)))
        object.__setattr__(self, "n", checks.integer("n", self.n, 1))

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
