"""Corner cases of :func:`lagav_env.sim.tank_scale`, the largest affordable scale of the tank's force.

``spend(s) = a s^2 + b s + c0`` (``a >= 0``) is what the tank pays for the force ``s u^L`` over one
step; ``tank_scale`` returns 1 if ``spend(1) <= level``, else the largest root of ``spend = level``
in [0, 1), else 0. The random test in test_tank.py samples the generic cases; these pin the ones a
random draw (almost) never hits. Each test names the wrong code it catches.
"""

from __future__ import annotations

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, SwarmParams
from lagav_env.sim import run_steps, tank_scale
from lagav_env.state import MODE_TANK, Diagnostics, SwarmState, kernel_config


def coefficients(v, v_free, dv, uL, kappa, mubar, refill, dt):
    """``(a, b, c0)`` of ``spend(s)``, in the kernel's own order of operations (so that equalities
    hold to the last bit)."""
    a = b = c = 0.0
    for k in range(len(v)):
        mean = 0.5 * (v[k] + v_free[k])
        a += 0.5 * uL[k] * dv[k]
        b += uL[k] * mean - 0.5 * refill * kappa * v[k] * dv[k]
        c -= refill * kappa * v[k] * mean
    return a * (dt / mubar), b * (dt / mubar), c * dt / mubar


def scale(v, v_free, dv, uL, kappa=1.0, mubar=1.0, refill=1.0, level=0.0, dt=1.0):
    arr = [np.array(x, dtype=float) for x in (v, v_free, dv, uL)]
    return tank_scale(*arr, kappa, mubar, refill, level, dt)


def spend(s, v, v_free, dv, uL, kappa=1.0, mubar=1.0, refill=1.0, dt=1.0):
    v, v_free, dv, uL = (np.array(x, dtype=float) for x in (v, v_free, dv, uL))
    return dt / mubar * (s * uL - refill * kappa * v) @ (v + v_free + s * dv) / 2


@pytest.mark.parametrize("mubar", [1.0, 2.0])
def test_overdrawn_at_zero_and_rising_returns_zero(mubar):
    """Catches dropping ``b >= 0`` from the "f > 0 on all of [0, 1]" test (or moving its threshold
    off 0, or joining its alternatives by ``and``): the velocity reverses within the step, so the
    damping alone overdraws an empty tank (c = 0.25 / mubar > 0), and the force only adds to the
    spend (b = 1.5 / mubar > 0, below 1 for mubar = 2). The quadratic's larger root is -0.25,
    which must not be returned: no scale is affordable."""
    case = dict(v=[1.0, 0.0], v_free=[-1.5, 0.0], dv=[-1.0, 0.0], uL=[-4.0, 0.0])
    a, b, c = coefficients(**case, kappa=1.0, mubar=mubar, refill=1.0, dt=1.0)
    assert (a, b, c) == (2.0 / mubar, 1.5 / mubar, 0.25 / mubar)
    assert b * b - 4 * a * c == 0.25 / mubar**2  # real roots, both negative
    assert scale(**case, mubar=mubar) == 0.0


def test_a_tangent_spend_affords_exactly_its_double_root():
    """Catches ``disc < 0`` as ``<= 0``: spend(s) = (s - 1/2)^2 exactly (a = 1, b = -1, c = 1/4), so
    the tank affords s = 1/2 and nothing else; a zero discriminant is a root, not "no root"."""
    case = dict(v=[1.0, 0.0], v_free=[-1.5, 0.0], dv=[1.0, 0.0], uL=[2.0, 0.0])
    a, b, c = coefficients(**case, kappa=1.0, mubar=1.0, refill=1.0, dt=1.0)
    assert (a, b, c) == (1.0, -1.0, 0.25) and b * b - 4 * a * c == 0.0
    assert scale(**case) == 0.5
    assert spend(0.5, **case) == 0.0


def test_overdrawn_at_zero_without_real_roots_returns_zero():
    """Catches dropping ``disc < 0`` from the same test: f(0) = c > 0 and f has no real root, so
    f > 0 on [0, 1]. The clamped ``sqrt(max(disc, 0))`` would otherwise return ``-b / 2a`` (~0.009)."""
    case = dict(v=[1.0, 0.0], v_free=[-1.5, 0.0], dv=[0.2, 4.0], uL=[0.2, 4.0])
    a, b, c = coefficients(**case, kappa=1.0, mubar=1.0, refill=1.0, dt=1.0)
    assert a > 0 and b < 0 and c > 0 and b * b - 4 * a * c < 0
    assert scale(**case) == 0.0


def test_overdrawn_at_zero_paid_back_by_braking_returns_the_larger_root():
    """The affordable scales form an interval that starts above 0 (a braking force pays back the
    damping's overdraft): catches returning the smaller root, 0 or 1 there."""
    # spend(s) = 4/3 (s - 1/4)(s - 3/4): affordable on [1/4, 3/4]
    case = dict(v=[1.0, 0.0], v_free=[-1.5, 0.0], dv=[2.0, 0.0], uL=[4.0 / 3.0, 0.0])
    a, b, c = coefficients(**case, kappa=1.0, mubar=1.0, refill=1.0, dt=1.0)
    assert a > 0 and b < 0 and c > 0 and b * b - 4 * a * c > 0
    s = scale(**case, level=0.0)
    small = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert 0.0 < small < s < 1.0
    assert spend(s, **case) == pytest.approx(0.0, abs=1e-15)
    assert spend(0.0, **case) > 0 and spend(1.0, **case) > 0
    assert s == pytest.approx(0.75, rel=1e-12) and small == pytest.approx(0.25, rel=1e-12)


def test_both_roots_above_one_returns_zero():
    """Catches dropping ``root >= 1`` from the "nothing affordable" test: f(0) > 0, f(1) > 0 and
    both roots beyond 1, so no scale in [0, 1] is affordable (the root must not be returned)."""
    case = dict(v=[1.0, 0.0], v_free=[-1.5, 0.0], dv=[0.02, 0.0], uL=[0.5, 0.0])  # roots 2 and 25
    a, b, c = coefficients(**case, kappa=1.0, mubar=1.0, refill=1.0, dt=1.0)
    root = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert c > 0 and a + b + c > 0 and root > 1.0
    assert scale(**case) == 0.0


def test_at_rest_with_an_empty_tank_and_no_force_returns_one():
    """Catches ``spend(1) <= level`` as ``<``: nothing is spent and nothing is owed (a = b = c = 0),
    so the full scale is affordable; the strict test falls through to ``-c / b = 0 / 0``."""
    zero = [0.0, 0.0]
    assert scale(zero, zero, zero, zero, level=0.0) == 1.0
    assert scale(zero, zero, zero, zero, level=0.0, refill=0.0) == 1.0


def test_spend_of_one_exactly_the_level_returns_one():
    """Catches ``spend(1) <= level`` as ``<`` where the quadratic's root formula rounds below 1:
    the tank holds exactly what the full force costs (to the last bit), so s = 1, not 1 - 2 ulp."""
    v = [0.3335281578201248, 1.6324515407813407]
    v_free = [0.33821501363751505, 1.4142893851810445]
    dv = [0.22712595199757665, 0.10509862863848266]
    uL = [25.580420415722386, 11.83689966753316]
    kappa, mubar, dt = 4.593858151857081, 4.922534642169439, 0.01
    a, b, c0 = coefficients(v, v_free, dv, uL, kappa, mubar, 1.0, dt)
    level = (a + b) + c0
    assert (a + b) + (c0 - level) == 0.0  # spend(1) == level in the kernel's arithmetic
    c = c0 - level
    assert (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a) < 1.0  # what the root formula would give
    assert scale(v, v_free, dv, uL, kappa, mubar, 1.0, level, dt) == 1.0
    assert scale(v, v_free, dv, uL, kappa, mubar, 1.0, np.nextafter(level, 0.0), dt) < 1.0


def test_a_full_tank_pays_the_full_force_and_an_empty_one_none():
    """At rest, pushing: spend(s) = a s^2 with a = dt^2 ||u^L||^2 / (2 m mubar). Catches a
    coefficient with the wrong sign or a dropped term (the root would move off sqrt(level / a))."""
    uL = [3.0, 4.0]
    dt, mass, mubar = 0.5, 2.0, 1.5
    dv = [dt * u / mass for u in uL]
    zero = [0.0, 0.0]
    a, b, c0 = coefficients(zero, zero, dv, uL, 1.0, mubar, 1.0, dt)
    assert b == c0 == 0.0 and a == pytest.approx(dt**2 * 25.0 / (2 * mass * mubar), rel=1e-15)
    assert scale(zero, zero, dv, uL, mubar=mubar, dt=dt, level=a) == 1.0
    assert scale(zero, zero, dv, uL, mubar=mubar, dt=dt, level=0.0) == 0.0
    s = scale(zero, zero, dv, uL, mubar=mubar, dt=dt, level=a / 4)
    assert s == pytest.approx(0.5, rel=1e-15)


def test_linear_spend_is_solved_exactly():
    """A force orthogonal to its own velocity change (a = 0: spend is linear in s). Catches the
    linear branch returning 0, 1 or ``c / b`` instead of ``-c / b``, and its "f(0) > 0" test."""
    # v = v_free = (1, 0); u^L = (1, 0) but dv = (0, 1): a = 0, b = dt/mubar * (1 - refill kappa dv.v / 2)
    case = dict(v=[1.0, 0.0], v_free=[1.0, 0.0], dv=[0.0, 1.0], uL=[1.0, 0.0])
    a, b, c0 = coefficients(**case, kappa=1.0, mubar=1.0, refill=0.0, dt=1.0)
    assert (a, b, c0) == (0.0, 1.0, 0.0)
    assert scale(**case, refill=0.0, level=0.25) == 0.25  # spend(s) = s
    assert scale(**case, refill=0.0, level=1.0) == 1.0
    # with the damping refunded: spend(s) = s - 1 (c0 = -1): affordable up to s = 1 + level, capped at 1
    assert scale(**case, refill=1.0, level=0.0) == 1.0
    # overdrawn at s = 0 (velocity reversed within the step) and the force adds: nothing affordable
    over = dict(v=[1.0, 0.0], v_free=[-3.0, 0.0], dv=[0.0, 1.0], uL=[-1.0, 0.0])
    a, b, c0 = coefficients(**over, kappa=1.0, mubar=1.0, refill=1.0, dt=1.0)
    assert a == 0.0 and c0 > 0.0
    assert scale(**over, refill=1.0, level=0.0) == 0.0


def test_the_damping_refund_buys_force():
    """Catches ``refill`` (or ``kappa``) dropped from the constant term: with the damping refunded
    a coasting agent can afford a force that an unrefunded one cannot."""
    case = dict(v=[1.0, 0.0], v_free=[0.9, 0.0], dv=[0.1, 0.0], uL=[10.0, 0.0])
    none = scale(**case, refill=0.0, level=0.0, dt=0.1)
    full = scale(**case, refill=1.0, level=0.0, dt=0.1)
    assert none == 0.0
    assert full > 0.0
    assert spend(full, **case, refill=1.0, dt=0.1) == pytest.approx(0.0, abs=1e-15) or full == 1.0


def test_one_kernel_step_from_rest_spends_exactly_a_small_tank():
    """The kernel's tank step (``MODE_TANK`` in ``advance``) as tank_scale sees it: catches the
    velocity change of ``u^L`` left out of the step's spend (``dv = 0``: the force's own kinetic
    energy ``dt^2 ||u^L||^2 / (2 m mubar)`` not charged, so s = 1 and the tank overdraws).

    A lone agent at rest (no damping, no avoidance in the step), ``u^L`` at its cap ``mubar beta``,
    a tank of a quarter of what the full force would cost: s = 1/2, and the kinetic energy bought
    is exactly the tank."""
    params = SwarmParams(
        agents=(AgentParams(vehicle=DoubleIntegrator(2.0), mu=100.0, kappa=3.0, alpha=1.0),),
        R=6.0,
        r=2.0,
        h=5.0,
    )
    mubar, dt, mass = params.mubar[0], 0.01, 2.0
    assert mubar == 50.0
    full = dt**2 * mubar**2 / (2 * mass * mubar)  # the spend of s = 1 from rest
    level = full / 4
    state = SwarmState(
        np.zeros((1, 2)),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
        store=np.array([level]),
        store_cap=np.array([level]),
    )
    cfg = kernel_config(params, mode=MODE_TANK, refill=0.0)
    run_steps(params, state, dt, 1, Diagnostics(1), cfg, u_ext=np.array([[1e3, 0.0]]))
    np.testing.assert_allclose(state.v[0], [0.5 * dt * mubar / mass, 0.0], rtol=1e-12)
    kinetic = 0.5 * mass * state.v[0] @ state.v[0] / mubar
    assert kinetic == pytest.approx(level, rel=1e-12)
    assert state.store[0] == pytest.approx(0.0, abs=1e-15)
