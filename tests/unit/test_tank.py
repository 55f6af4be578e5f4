"""The tank shield's discrete accounting and its certificate.

The tank is debited with the work of the objective force in the integrator's own step and
credited with the share ``refill`` of the damping's: for a double integrator the sum of tank and
kinetic energy / mubar then changes by exactly ``-(1 - refill)`` times the damping's dissipation.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams, TerrainVehicle
from lagav_env.certificate import barrier, size_tanks, tank_certificate, tank_energy
from lagav_env.sim import run_steps, tank_scale
from lagav_env.state import MODE_TANK, Diagnostics, SwarmState, kernel_config


def lone_agent(mass: float = 2.0, mu: float = 100.0, kappa: float = 3.0, vehicle=None) -> SwarmParams:
    veh = vehicle or DoubleIntegrator(mass)
    return SwarmParams(agents=(AgentParams(vehicle=veh, mu=mu, kappa=kappa, alpha=1.0),), R=6.0, r=2.0, h=5.0)


def run_tank(params, v0, u, level, cap, refill, steps=200, dt=0.01):
    state = SwarmState(
        np.zeros((1, 2)),
        np.array([v0], float),
        np.zeros((1, 2)),
        store=np.array([level]),
        store_cap=np.array([cap]),
    )
    diag = Diagnostics(1)
    cfg = kernel_config(params, mode=MODE_TANK, refill=refill)
    energies = []
    for _ in range(steps):
        before = (state.v.copy(), state.store.copy())
        run_steps(params, state, dt, 1, diag, cfg, u_ext=np.array([u], float))
        energies.append((before, state.v.copy(), state.store.copy()))
    return state, diag, energies


@pytest.mark.parametrize("refill", [0.0, 0.5, 1.0])
def test_tank_plus_kinetic_energy_changes_by_the_unrefunded_dissipation(refill):
    params = lone_agent()
    mubar, kappa, m = params.mubar[0], 3.0, 2.0
    _, _, steps = run_tank(params, [0.3, -0.1], [1.0, 0.4], level=5.0, cap=5.0, refill=refill)
    for (v, T), v_new, T_new in steps:
        if T_new[0] in (0.0, 5.0):
            continue  # the floor or the cap cut the accounting short (checked below)
        W = T[0] + 0.5 * m * v[0] @ v[0] / mubar
        W_new = T_new[0] + 0.5 * m * v_new[0] @ v_new[0] / mubar
        dissipated = 0.01 * kappa * v[0] @ (v[0] + v_new[0]) / 2 / mubar
        assert W_new - W == pytest.approx(-(1 - refill) * dissipated, abs=1e-13)


def test_an_empty_tank_scales_the_force_back_and_never_goes_negative():
    params = lone_agent()
    state, diag, steps = run_tank(params, [0.0, 0.0], [1e3, 0.0], level=0.01, cap=0.01, refill=0.0, steps=300)
    levels = np.array([T[0] for _, _, T in steps])
    assert levels.min() >= 0.0
    assert levels[-1] < 1e-12
    # the kinetic energy the tank bought is bounded by what it held
    assert 0.5 * 2.0 * state.v[0] @ state.v[0] / params.mubar[0] <= 0.01 + 1e-12
    assert diag.window[0, 3] == 1.0  # SHIELD_ACTIVE: the scale-back happened


def test_braking_refills_the_tank_up_to_its_cap():
    params = lone_agent()
    _, _, steps = run_tank(params, [2.0, 0.0], [-1e3, 0.0], level=0.0, cap=0.05, refill=0.0, steps=100)
    levels = [T[0] for _, _, T in steps]
    assert max(levels) == pytest.approx(0.05)
    assert all(0.0 <= x <= 0.05 for x in levels)


def test_the_objective_force_is_projected_into_mubar_beta():
    params = lone_agent()
    _, diag, _ = run_tank(params, [0.0, 0.0], [1e6, 0.0], level=1e9, cap=1e9, refill=0.0, steps=1)
    # ||u|| / mu = mubar beta / mu at rest (no neighbours, no damping yet)
    assert diag.window[0, 1] == pytest.approx(params.mubar[0] / 100.0)


@pytest.mark.parametrize("seed", range(150))
def test_tank_scale_is_the_largest_affordable_scale(seed):
    """Random states, forces and levels, braking and velocity reversals included: the returned s is
    affordable (or 0 when nothing is) and no larger s on a fine grid is."""
    rng = np.random.default_rng(seed)
    dt, mubar, m = 0.01, rng.uniform(0.5, 5.0), rng.uniform(0.5, 3.0)
    kappa, refill = rng.uniform(0.5, 5.0), rng.choice([0.0, 0.5, 1.0])
    v = rng.normal(0, 2, 2)
    base = rng.normal(0, 200, 2)  # avoidance and damping: large enough to reverse v within a step
    v_free = v + dt * (base - kappa * v) / m
    uL = rng.normal(0, 50, 2)
    dv = dt * uL / m
    level = rng.choice([0.0, 1e-6, 1e-4, 1e-2, 1.0])

    def spend(s):
        return dt / mubar * (s * uL - refill * kappa * v) @ (v + v_free + s * dv) / 2

    s = tank_scale(v, v_free, dv, uL, kappa, mubar, refill, level, dt)
    assert 0.0 <= s <= 1.0
    grid = np.linspace(0.0, 1.0, 2001)
    affordable = grid[[spend(x) <= level + 1e-15 for x in grid]]
    if s > 0.0 or spend(0.0) <= level:
        assert spend(s) <= level + 1e-12
    if len(affordable):
        assert s >= affordable.max() - 1e-3
    else:
        assert s == 0.0


def test_terrain_vehicle_accounting_is_first_order():
    """With M(q) the integrator's work and the change of q'^T M q' / 2 differ at O(dt^2) per step."""
    veh = TerrainVehicle(mass=1.0, amplitude=0.3, wavenumber=0.5, n=2)
    params = lone_agent(vehicle=veh, kappa=4.0)
    errors = []
    for dt in (0.01, 0.005):
        state = SwarmState(
            np.zeros((1, 2)),
            np.array([[0.5, 0.2]]),
            np.zeros((1, 2)),
            store=np.array([1.0]),
            store_cap=np.array([10.0]),
        )
        cfg = kernel_config(params, mode=MODE_TANK, refill=1.0)
        W0 = tank_energy(params, state.q, state.v, state.store)
        run_steps(params, state, dt, round(2.0 / dt), Diagnostics(1), cfg, u_ext=np.array([[3.0, 1.0]]))
        errors.append(abs(tank_energy(params, state.q, state.v, state.store) - W0))
    assert errors[1] < 0.7 * errors[0]


def ring(N: int, radius: float, speed: float = 0.0) -> Scenario:
    agents = tuple(
        AgentParams(vehicle=DoubleIntegrator(1.0), mu=50.0, kappa=2.0, alpha=0.1) for _ in range(N)
    )
    params = SwarmParams(agents=agents, R=6.0, r=2.0, h=5.0)
    angle = 2 * math.pi * np.arange(N) / N
    q = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    v = speed * np.stack([-np.sin(angle), np.cos(angle)], axis=1)
    return Scenario("ring", params, q, v, -q)


def test_sized_tanks_leave_the_margin_and_certify():
    scenario = ring(6, 12.0, speed=0.5)
    cap = size_tanks(scenario, margin=0.2)
    state = scenario.initial_state()
    W0 = tank_energy(scenario.params, state.q, state.v, cap)
    assert W0 == pytest.approx(0.8 * barrier(scenario.params))
    cert = tank_certificate(scenario, cap)
    assert cert.collision_free and cert.sharp.holds
    assert not tank_certificate(scenario, cap * 2).collision_free


def test_tank_certificate_names_what_fails():
    scenario = ring(6, 12.0)
    crowded = replace(scenario, q0=scenario.q0 * 0.4)  # neighbours 4.8 m apart, inside R = 6
    cert = tank_certificate(crowded, np.zeros(6))
    assert "initial separation >= R" in cert.failed_premises
    big = ring(12, 25.0)  # with r = 4 eq. (15) counts 6 neighbours, fewer than the 11 that fit within R
    paper = replace(big, params=replace(big.params, r=4.0, packing="paper"))
    assert "mubar from a valid neighbour bound" in tank_certificate(paper, np.zeros(12)).failed_premises
    with pytest.raises(ValueError, match="no tank size > 0"):
        size_tanks(ring(6, 12.0, speed=40.0))
    with pytest.raises(ValueError, match="tank sizes must be 6"):
        tank_certificate(scenario, np.ones(5))
