"""Known answers of the certificate (lagav_env.certificate) written to kill the mutants the
existing tests leave: the verdict's two routes taken one at a time, and a Certificate built
directly with its defaults.

The start: two double integrators of mass 1 (``mu = 4, kappa = 2``: ``eps = 1/2``, ``mubar = 1``),
10 m apart at rest on their goals, ``R = 6, h = 5, r = 2`` (barrier 3.5), ``alpha = 1`` each: both
forms read ``2 < 3.5``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams
from lagav_env.certificate import (
    Certificate,
    Inequality,
    certify,
    size_alpha,
    size_tanks,
    start_energy,
    tank_certificate,
    with_sensing,
)


def _pair() -> Scenario:
    agent = AgentParams(vehicle=DoubleIntegrator(1.0), mu=4.0, kappa=2.0, alpha=1.0)
    params = SwarmParams(agents=(agent, agent), R=6.0, r=2.0, h=5.0)
    q0 = np.array([[0.0, 0.0], [10.0, 0.0]])
    return Scenario("pair", params, q0, np.zeros((2, 2)), q0)


def test_eq17_alone_certifies_when_the_sharp_form_is_not_met():
    """Prop. 4.3's verdict is ``(eq. 17 with its premises) or sharp``: each route suffices."""
    cert = certify(_pair())
    assert cert.eq17 == Inequality(2.0, 3.5) and cert.sharp == Inequality(2.0, 3.5)
    assert replace(cert, sharp=Inequality(4.0, 3.5)).collision_free
    assert replace(cert, eq17=Inequality(4.0, 3.5)).collision_free
    assert not replace(cert, eq17=Inequality(4.0, 3.5), sharp=Inequality(4.0, 3.5)).collision_free


def test_a_certificate_built_directly_has_no_reserve_and_no_sensing():
    cert = certify(_pair())
    direct = Certificate(
        eq17=cert.eq17,
        sharp=cert.sharp,
        premises=cert.premises,
        failed_premises=(),
        min_initial_separation=10.0,
        kinetic_part=0.0,
        V0=2.0,
    )
    assert direct.reserve == 0.0 and direct.sensing == {}
    assert direct.name == "Prop. 4.3" and direct.form == "V(0)"
    assert "reserve" not in direct.report() and direct.collision_free


def test_failed_sensor_premises_are_listed_and_withhold_the_verdict():
    cert = certify(_pair())
    sensed = with_sensing(cert, {"no sensing dropout": True, "reading error eps < r": False})
    assert sensed.failed_premises == ("reading error eps < r",)
    assert sensed.sensing == {"no sensing dropout": True, "reading error eps < r": False}
    assert cert.collision_free and not sensed.collision_free
    assert with_sensing(cert, {"no sensing dropout": True}).collision_free
    over = with_sensing(certify(_pair(), reserve=2.0), {"reading error eps < r": False})  # 4 > 3.5
    assert over.failed_premises == ("eq. (17)", "reading error eps < r")


def test_the_valid_mubar_tolerance_is_relative_1e_12():
    """Eq. (15) as printed counts 6 neighbours for R = 6, r = 4, the valid bound 12: with 13 agents
    ``mubar = eps mu / (6 + beta)`` exceeds ``eps mu / (12 + beta)``, by a relative ``6 / beta``: refused
    for ``beta = 1``, within the tolerance 1e-12 for ``beta = 1e13``, and on its edge (included) for
    the ``beta`` below."""
    q0 = 10.0 * np.array([[i % 4, i // 4] for i in range(13)], dtype=float)
    verdicts = []
    edge = 5999999800001.0  # mubar = 2 / (6 + edge) is exactly (2 / (12 + edge)) (1 + 1e-12)
    assert 2.0 / (6 + edge) == 2.0 / (12 + edge) * (1 + 1e-12)
    for beta in (1.0, 1e13, edge):
        agent = AgentParams(vehicle=DoubleIntegrator(1.0), mu=4.0, kappa=2.0, alpha=0.01, beta=beta)
        params = SwarmParams(agents=(agent,) * 13, R=6.0, r=4.0, h=5.5, packing="paper")
        cert = certify(Scenario("grid", params, q0, np.zeros((13, 2)), q0))
        verdicts.append(cert.premises["mubar from a valid neighbour bound"])
    assert verdicts == [False, True, True]


def test_the_eta0_tolerance_includes_its_edge():
    """``speeds <= eta0 + 1e-12``: a speed 0.5 against ``eta0 = 0.5 - 1e-12``, whose sum with the
    tolerance rounds to 0.5 exactly, satisfies the premise."""
    eta0 = 0.5 - 1e-12
    assert eta0 < 0.5 and eta0 + 1e-12 == 0.5
    scenario = replace(_pair(), v0=np.array([[0.0, 0.5], [0.0, 0.5]]))
    assert certify(scenario, eta0=np.full(2, eta0)).premises["initial speeds <= eta0"]


def test_size_alpha_sharp_refuses_a_floor_exactly_at_the_budget():
    """``V(0)`` at ``alpha = 1e-12`` equal to the budget leaves no ``alpha > 0``: refused, not 0."""
    scenario = replace(_pair(), v0=np.array([[0.0, 1.5], [0.0, 0.0]]))  # W(0) = 2 alpha + 1.5^2 / 2
    margin = 0.6785714285708572  # found by a search: (1 - margin) 3.5 is that floor exactly
    floor = start_energy(replace(scenario, params=scenario.params.with_agents(alpha=1e-12)))
    assert floor == (1 - margin) * 3.5 == 1.125000000002
    with pytest.raises(ValueError, match="no alpha > 0 satisfies the sharp certificate"):
        size_alpha(scenario, form="sharp", margin=margin)


def test_size_alpha_sharp_stays_strictly_below_a_budget_met_at_one():
    """At rest on the goals ``W(0) = 2 alpha``; margin 3/7 makes the budget 2.0 = ``W(0)`` at
    ``alpha = 1`` exactly: the sized alpha keeps ``W(0)`` strictly below it, so it is below 1."""
    budget = (1 - 3 / 7) * 3.5
    assert budget == 2.0
    alpha = size_alpha(_pair(), form="sharp", margin=3 / 7)
    assert 1.0 - 1e-15 < alpha < 1.0


def test_size_alpha_sharp_bisects_sixty_times():
    """At rest ``W(0) = 2 alpha`` exactly, so the bisection of [0, 1] returns the largest multiple of
    ``2^-60`` strictly below ``t = budget / 2``; 59 halvings would stop at a multiple of ``2^-59``."""
    t = (1 - 0.999999) * 3.5 / 2
    expected = (math.ceil(t * 2**60) - 1) / 2**60
    assert expected != (math.ceil(t * 2**59) - 1) / 2**59
    assert size_alpha(_pair(), form="sharp", margin=0.999999) == expected


def test_the_tank_certificate_adds_the_reserve_to_both_sides():
    """Tanks of 0.5 at rest 10 m apart: ``sum Tbar + KE = W(0) = 1``; a reserve of 1 makes both 2."""
    cert = tank_certificate(_pair(), 0.5, reserve=1.0)
    assert cert.eq17 == Inequality(2.0, 3.5) and cert.sharp == Inequality(2.0, 3.5)
    assert cert.V0 == 1.0 and cert.reserve == 1.0


def test_size_tanks_takes_the_reserve_off_the_budget():
    """``N Tbar = (1 - margin) 3.5 - reserve - W(0 tanks empty)`` = 1.75 - 0.75 - 0 = 1."""
    np.testing.assert_array_equal(size_tanks(_pair(), margin=0.5, reserve=0.75), [0.5, 0.5])
