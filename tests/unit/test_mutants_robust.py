"""Known answers of the robust margin (lagav_env.robust) at hand-computed swarms, written to
kill the mutants the sampled test of test_faults.py leaves: the second branch of the Lipschitz
constant, the cap ``min(2, L eps)``, the readable-neighbour count, the refill < 1 bound, and the
premises at their edges."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lagav_env.control.faults import PERFECT, sensor_faults
from lagav_env.params import AgentParams, SwarmParams
from lagav_env.robust import fault_premises, fault_reserve, rise_rate, speed_bound
from lagav_env.vehicles import DoubleIntegrator

VALID_KEY = "mubar valid for the neighbours read within R"


def _swarm(N, mass, mu, *, beta=1.0, R=6.0, r=4.0, h=5.5, kappa=1.0):
    agent = AgentParams(vehicle=DoubleIntegrator(mass), mu=mu, kappa=kappa, alpha=0.1, beta=beta)
    return SwarmParams(agents=(agent,) * N, R=R, r=r, h=h)


def _unit_pair():
    """Two agents with ``vbar = 1`` exactly: eps_i = 1/2, mubar = 0.5 * 4 / (1 + 1) = 1, W* = 1.75,
    ``vbar^2 = 2 * 1 * 1.75 / 3.5 = 1``."""
    return _swarm(2, 3.5, 4.0)


def test_unit_pair_rise_rate_and_reserve():
    params = _unit_pair()
    np.testing.assert_array_equal(speed_bound(params), [1.0, 1.0])
    # eps = 0.25: L = max(1/(R - h), 1/(r - eps)) = max(2, 1/3.75) = 2; one neighbour; c = 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refill 1 never divides by 1 - refill
        assert rise_rate(params, sensor_faults(noise=0.25), 0.01, 1.0) == 1.0
        # a rate of exactly 1 is not mistaken for zero
        assert fault_reserve(params, sensor_faults(noise=0.25), 0.01, 1.0, 3.0) == 3.0
    # refill 3/4: min(vbar c, mubar c^2 / (4 (1 - rho) kappa)) = min(0.5, 0.25) per agent
    assert rise_rate(params, sensor_faults(noise=0.25), 0.01, 0.75) == pytest.approx(0.5, rel=1e-12)


def test_the_error_cap_of_two_per_pair():
    params = _unit_pair()
    # eps = 1: L eps = 2 exactly (the cap's edge); eps = 1.5: L eps = 3, capped at 2; c = 2 per agent
    assert rise_rate(params, sensor_faults(noise=1.0), 0.01, 1.0) == 4.0
    assert rise_rate(params, sensor_faults(noise=1.5), 0.01, 1.0) == 4.0


def test_lipschitz_constant_from_the_avoidance_radius():
    # h = r = 4, R = 6: 1/(R - h) = 1/2 < 1/(r - eps) = 1/1.5; W* = 1, vbar = sqrt(2 * 1 * 1 / 2) = 1
    params = _swarm(2, 2.0, 4.0, h=4.0)
    np.testing.assert_array_equal(speed_bound(params), [1.0, 1.0])
    rate = rise_rate(params, sensor_faults(noise=2.5), 0.01, 1.0)
    assert rate == pytest.approx(2 * 2.5 / 1.5, rel=1e-12)


def test_a_lone_agent_rises_by_nothing():
    params = _swarm(1, 3.5, 4.0)
    for refill in (1.0, 0.5):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert rise_rate(params, sensor_faults(noise=0.25), 0.01, refill) == 0.0


def test_the_readable_neighbours_count_those_truly_within_R_plus_eps():
    # N = 14, R = 6, r = 4: K(6) = 12 sets mubar, K(6.25) = 13 neighbours can be read within R
    params = _swarm(14, 3.5, 4.0)
    vbar = speed_bound(params)
    assert rise_rate(params, sensor_faults(noise=0.25), 0.01, 1.0) == pytest.approx(
        float(np.sum(vbar * 13 * 0.5)), rel=1e-12
    )
    # mubar = eps mu / (12 + beta) exceeds the eps mu / (13 + beta) the 13 readable neighbours allow
    assert fault_premises(params, sensor_faults(noise=0.25), 0.01)[VALID_KEY] is False
    assert fault_premises(params, PERFECT, 0.01)[VALID_KEY] is True


def test_premises_at_their_edges():
    params = _unit_pair()
    assert fault_premises(params, PERFECT, 0.01) == {
        "no sensing dropout": True,
        "reading error eps < r": True,
        VALID_KEY: True,
    }
    assert fault_premises(params, sensor_faults(noise=4.0), 0.01)["reading error eps < r"] is False  # eps = r
    # one agent more than mubar was sized for: K(6.25) = 13 readable, min(13, N - 1 = 2) = 2 > 1
    assert fault_premises(_swarm(3, 3.5, 4.0), sensor_faults(noise=0.25), 0.01)[VALID_KEY] is True


def test_the_valid_mubar_tolerance_is_relative_1e_12_edge_included():
    # beta = 1e13: eps mu / (12 + beta) exceeds eps mu / (13 + beta) by a relative 1e-13 < 1e-12
    params = _swarm(14, 3.5, 4.0, beta=1e13)
    assert fault_premises(params, sensor_faults(noise=0.25), 0.01)[VALID_KEY] is True
    # this beta puts mubar = 2 / (12 + beta) exactly on the edge (2 / (13 + beta)) (1 + 1e-12)
    beta = 999999800001.0
    assert 2.0 / (12 + beta) == 2.0 / (13 + beta) * (1 + 1e-12)
    edge = _swarm(14, 3.5, 4.0, beta=beta)
    assert fault_premises(edge, sensor_faults(noise=0.25), 0.01)[VALID_KEY] is True
