"""Independent checks of the Lagrangian vehicle models (eq. 1, Properties 2.1-2.3).

Every check is computed from ``M(q)`` alone by finite differences (never from the module's
closed forms for ``C``), so a wrong Christoffel contraction or a wrong bound shows up here.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lagav_env import vehicles
from lagav_env.vehicles import (
    DoubleIntegrator,
    TerrainVehicle,
    acceleration,
    coriolis_matrix,
    kinetic_energy,
    mass_matrix,
)

# (id, vehicle, dimension of q)
MODELS = [
    ("double-integrator-2d", DoubleIntegrator(3.0), 2),
    ("double-integrator-3d", DoubleIntegrator(2.0), 3),
    ("terrain-2d", TerrainVehicle(2.0, 0.3, 0.8, 2), 2),
    ("terrain-3d", TerrainVehicle(2.0, 0.3, 0.8, 3), 3),
    ("terrain-3d-steep", TerrainVehicle(1.5, 0.7, 1.3, 3), 3),
]
IDS = [m[0] for m in MODELS]
FD_STEP = 1e-4  # with the fourth-order stencil below: truncation ~h^4, rounding ~1e-16/h


def _kernel(fn, veh, **kw):
    """Call one of the module's ``@njit`` model functions for a single vehicle, by parameter name.

    Accepts both the per-agent form ``f(kind, vp, q, v, ...)`` (1-D ``vp``, ``q``, ``v``) and the
    indexed form ``f(kind, vp, q, v, i, ...)`` (one row per agent, row ``i`` used).
    """
    names = list(inspect.signature(getattr(fn, "py_func", fn)).parameters)
    indexed = "i" in names
    vals = {"kind": veh.kind, "vp": veh.params[None, :] if indexed else veh.params, "i": 0}
    for key, value in kw.items():
        value = np.asarray(value, dtype=float) if key != "out" else value
        vals[key] = value[None, :] if indexed and key in ("q", "v") else value
    return fn(*[vals[name] for name in names])


def _M(veh, q):
    return _kernel(mass_matrix, veh, q=q)


def _C(veh, q, v):
    return _kernel(coriolis_matrix, veh, q=q, v=v)


def _acc(veh, q, v, u):
    out = np.empty(len(q))
    _kernel(acceleration, veh, q=q, v=v, u=u, out=out)
    return out


def _ke(veh, q, v):
    return _kernel(kinetic_energy, veh, q=q, v=v)


def _deriv(f, h=FD_STEP):
    """Fourth-order central difference of ``s -> f(s)`` at ``s = 0``."""
    return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)


def _dM_dq(veh, q):
    """``D[i, j, k] = dM_ij/dq_k`` by central differences of ``M`` alone."""
    n = len(q)
    D = np.empty((n, n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        D[:, :, k] = _deriv(lambda s, e=e: _M(veh, q + s * e))
    return D


def _Mdot(veh, q, v):
    """``dM/dt`` along ``q' = v``: central difference of ``s -> M(q + s v)``."""
    return _deriv(lambda s: _M(veh, q + s * v))


def _random_states(n, count, seed, q_scale=10.0, v_scale=3.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-q_scale, q_scale, (count, n)), rng.normal(0.0, v_scale, (count, n))


def _extreme_points(veh, n):
    """Configurations where the terrain is steepest / most curved (the bounds can be attained there)."""
    pts = [np.zeros(n)]
    if isinstance(veh, TerrainVehicle):
        w = veh.wavenumber
        pts.append(np.full(n, math.pi / (2 * w)))  # |sin| = 1: largest slope
        pts.append(np.full(n, -math.pi / (2 * w)))
        pts.append(np.full(n, math.pi / w))  # |cos| = 1: largest curvature
    return pts


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_property_2_1_mdot_equals_c_plus_ct(name, veh, n):
    Q, V = _random_states(n, 40, seed=1)
    for q, v in zip(Q, V, strict=True):
        C = _C(veh, q, v)
        np.testing.assert_allclose(_Mdot(veh, q, v), C + C.T, atol=1e-7, rtol=1e-7)
        # equivalently M' - 2C is skew-symmetric
        S = _Mdot(veh, q, v) - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-7)


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_coriolis_is_christoffel_contraction(name, veh, n):
    Q, V = _random_states(n, 30, seed=2)
    for q, v in zip(Q, V, strict=True):
        D = _dM_dq(veh, q)
        # Gamma_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)
        gamma = 0.5 * (D + np.transpose(D, (0, 2, 1)) - np.transpose(D, (2, 0, 1)))
        C_ref = np.einsum("ijk,k->ij", gamma, v)
        np.testing.assert_allclose(_C(veh, q, v), C_ref, atol=1e-7, rtol=1e-7)
        # the Christoffel form also gives the Coriolis force C v = (M' v) - 1/2 d(v^T M v)/dq
        grad_ke = np.einsum("ijk,i,j->k", D, v, v) * 0.5
        np.testing.assert_allclose(_C(veh, q, v) @ v, _Mdot(veh, q, v) @ v - grad_ke, atol=1e-6)


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_c_is_linear_in_velocity(name, veh, n):
    Q, V = _random_states(n, 10, seed=3)
    rng = np.random.default_rng(33)
    for q, v in zip(Q, V, strict=True):
        w = rng.normal(size=n)
        a, b = rng.normal(size=2)
        np.testing.assert_allclose(
            _C(veh, q, a * v + b * w), a * _C(veh, q, v) + b * _C(veh, q, w), atol=1e-12, rtol=1e-10
        )


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_property_2_2_inertia_bounds(name, veh, n):
    Q, _ = _random_states(n, 300, seed=4, q_scale=50.0)
    pts = list(Q) + _extreme_points(veh, n)
    tol = 1e-12 * veh.lam_hi
    assert 0 < veh.lam_lo <= veh.lam_hi
    for q in pts:
        M = _M(veh, q)
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        eig = np.linalg.eigvalsh(M)
        assert eig.min() >= veh.lam_lo - tol
        assert eig.max() <= veh.lam_hi + tol
    if isinstance(veh, TerrainVehicle):
        # the bounds are tight: attained at the flattest and the steepest points
        assert np.linalg.eigvalsh(_M(veh, np.zeros(n))).min() == pytest.approx(veh.lam_lo, rel=1e-12)
        steep = np.full(n, math.pi / (2 * veh.wavenumber))
        assert np.linalg.eigvalsh(_M(veh, steep)).max() == pytest.approx(veh.lam_hi, rel=1e-12)
    else:
        np.testing.assert_allclose(_M(veh, np.ones(n)), veh.mass * np.eye(n))


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_property_2_3_coriolis_bound(name, veh, n):
    Q, V = _random_states(n, 300, seed=5, q_scale=50.0)
    rng = np.random.default_rng(55)
    pts = [(q, v) for q, v in zip(Q, V, strict=True)]
    pts += [(q, rng.normal(size=n)) for q in _extreme_points(veh, n)]
    if isinstance(veh, TerrainVehicle):
        # q with |sin(w q_k)| ~ |cos(w q_k)|, v along the curvature: near-worst cases
        pts += [(np.full(n, math.pi / (4 * veh.wavenumber)), np.ones(n))]
    for q, v in pts:
        norm_c = np.linalg.norm(_C(veh, q, v), 2)
        assert norm_c <= veh.gamma * np.linalg.norm(v) * (1 + 1e-12) + 1e-15
    if isinstance(veh, DoubleIntegrator):
        assert veh.gamma == 0.0
        np.testing.assert_array_equal(_C(veh, np.ones(n), np.ones(n)), np.zeros((n, n)))


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_kinetic_energy_is_quadratic_form(name, veh, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-20, 20, n)
    v = rng.normal(0, 5, n)
    assert _ke(veh, q, v) == pytest.approx(0.5 * v @ _M(veh, q) @ v, rel=1e-12, abs=1e-14)
    assert _ke(veh, q, np.zeros(n)) == 0.0


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_acceleration_solves_dynamics(name, veh, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-20, 20, n)
    v = rng.normal(0, 5, n)
    u = rng.normal(0, 10, n)
    a = _acc(veh, q, v, u)
    M = _M(veh, q)
    C = _C(veh, q, v)
    residual = M @ a + C @ v - u
    scale = np.linalg.norm(u) + np.linalg.norm(C @ v) + 1.0
    assert np.linalg.norm(residual) <= 1e-12 * scale
    # the numpy-facing method agrees with the kernel function
    np.testing.assert_allclose(veh.acceleration(q, v, u), a, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(veh.mass_matrix(q), M, rtol=1e-14, atol=1e-14)
    if hasattr(veh, "kinetic_energy"):
        assert veh.kinetic_energy(q, v) == pytest.approx(_ke(veh, q, v), rel=1e-14)
    np.testing.assert_allclose(veh.coriolis(q, v), C, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_energy_balance_instantaneous(name, veh, n):
    """``d/dt (1/2 v^T M v) = v^T M a + 1/2 v^T M' v = v^T u`` along eq. (1) (uses Property 2.1)."""
    Q, V = _random_states(n, 40, seed=6)
    rng = np.random.default_rng(66)
    for q, v in zip(Q, V, strict=True):
        u = rng.normal(0, 10, n)
        a = _acc(veh, q, v, u)
        dke = v @ _M(veh, q) @ a + 0.5 * v @ _Mdot(veh, q, v) @ v
        assert dke == pytest.approx(v @ u, rel=1e-7, abs=1e-7)
        # and with u = 0 the kinetic energy is conserved (Coriolis forces do no work)
        a0 = _acc(veh, q, v, np.zeros(n))
        dke0 = v @ _M(veh, q) @ a0 + 0.5 * v @ _Mdot(veh, q, v) @ v
        assert abs(dke0) <= 1e-7 * (1 + v @ v)


def _rk4(veh, q, v, u, dt, steps):
    for _ in range(steps):
        k1q, k1v = v, _acc(veh, q, v, u)
        k2q, k2v = v + 0.5 * dt * k1v, _acc(veh, q + 0.5 * dt * k1q, v + 0.5 * dt * k1v, u)
        k3q, k3v = v + 0.5 * dt * k2v, _acc(veh, q + 0.5 * dt * k2q, v + 0.5 * dt * k2v, u)
        k4q, k4v = v + dt * k3v, _acc(veh, q + dt * k3q, v + dt * k3v, u)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, v


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_energy_balance_along_trajectory(name, veh, n):
    """With a constant force, the work is ``u . (q(T) - q(0))``: it must equal the change of KE."""
    rng = np.random.default_rng(7)
    for _ in range(4):
        q0 = rng.uniform(-5, 5, n)
        v0 = rng.normal(0, 2, n)
        u = rng.normal(0, 5, n)
        q1, v1 = _rk4(veh, q0, v0, u, dt=1e-3, steps=500)
        work = u @ (q1 - q0)
        dke = _ke(veh, q1, v1) - _ke(veh, q0, v0)
        assert dke == pytest.approx(work, rel=1e-8, abs=1e-8)
        # free motion (u = 0) conserves kinetic energy on the curved terrain too
        q1, v1 = _rk4(veh, q0, v0, np.zeros(n), dt=1e-3, steps=500)
        assert _ke(veh, q1, v1) == pytest.approx(_ke(veh, q0, v0), rel=1e-9, abs=1e-10)


@pytest.mark.parametrize("bad", [0.0, -1.0, -1e-9, float("nan"), float("inf"), float("-inf")])
def test_double_integrator_rejects_bad_mass(bad):
    with pytest.raises(ValueError, match="mass"):
        DoubleIntegrator(bad)


@pytest.mark.parametrize("bad", [0.0, -2.0, float("nan"), float("inf")])
def test_terrain_vehicle_rejects_bad_mass(bad):
    with pytest.raises(ValueError, match="mass"):
        TerrainVehicle(bad, 0.3, 0.8, 2)


def test_bounds_reported_are_consistent():
    di = DoubleIntegrator(3.0)
    assert (di.lam_lo, di.lam_hi, di.gamma) == (3.0, 3.0, 0.0)
    tv = TerrainVehicle(2.0, 0.3, 0.8, 3)
    assert tv.lam_lo == 2.0
    assert tv.lam_hi >= tv.lam_lo
    assert tv.gamma > 0.0


@pytest.mark.parametrize(("name", "veh", "n"), MODELS, ids=IDS)
def test_mass_times_matches_mass_matrix(name, veh, n):
    """``mass_times`` (the kernel's allocation-free ``M(q) x``), where the module provides it."""
    mass_times = getattr(vehicles, "mass_times", None)
    if mass_times is None:
        pytest.skip("lagav_env.vehicles has no mass_times")
    Q, X = _random_states(n, 20, seed=8)
    out = np.empty(n)
    for q, x in zip(Q, X, strict=True):
        _kernel(mass_times, veh, q=q, x=x, out=out)
        np.testing.assert_allclose(out, _M(veh, q) @ x, rtol=1e-13, atol=1e-13)
