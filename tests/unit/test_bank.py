"""The banked set-point progression: its accounting, its special case eq. (6), and a lone agent."""

from dataclasses import replace

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams, paper
from lagav_env.certificate import certify, start_energy
from lagav_env.control.objective import objective_value
from lagav_env.control.setpoint import (
    bank_step,
    deadlock_direction,
    dissipation_budget,
    lead_target,
    setpoint_step,
)
from lagav_env.rollout import simulate

FIXTURE = "tests/fixtures/paper12_eq6_300s.npz"


def lone(goal=(30.0, 0.0), **agent) -> Scenario:
    """One Table I agent at rest at the origin, its set-point of eq. (7) a third of the way."""
    params = dict(vehicle=DoubleIntegrator(3.0), mu=1000.0, kappa=10.0, alpha=0.0688)
    params.update(agent)
    swarm = SwarmParams(agents=(AgentParams(**params),), R=6.0, r=4.0, h=5.5)
    return Scenario("lone", swarm, np.zeros((1, 2)), np.zeros((1, 2)), np.array([goal]))


def test_eq6_as_printed_is_unchanged_step_for_step():
    """The paper rule reproduces the recorded run of eq. (6) (the kernel before the bank) exactly."""
    recorded = np.load(FIXTURE)
    traj = simulate(paper.section_vi(), 300.0, record_every=10.0)
    for key in ("q", "v", "qo", "V"):
        np.testing.assert_array_equal(getattr(traj, key), recorded[key])


@pytest.mark.parametrize("seed", range(20))
def test_a_zero_capacity_bank_credited_with_eq6s_budget_is_eq6(seed):
    """bank_step with an empty bank of no capacity and eq. (6)'s budget as its only credit moves
    the set-point exactly as setpoint_step does, whatever the state."""
    rng = np.random.default_rng(seed)
    q = rng.normal(0, 5, (3, 2))
    qo = q + rng.normal(0, 2, (3, 2))
    goal = rng.normal(0, 10, 2)
    budget = dissipation_budget(rng.uniform(0, 4), 40.0, 10.0, 0.5, 0.01)
    qo_paper, qo_bank = qo.copy(), qo.copy()
    moved = setpoint_step(q, qo_paper, 1, goal, budget, 8.0, 0.3, 1.0, 0.01)
    vo = objective_value(np.linalg.norm(q[1] - qo[1]), 0.3, 1.0)
    _, moved_bank, _ = bank_step(q, qo_bank, 1, goal, budget, vo, 8.0, 0.3, 1.0, 0.01)  # the cap 0 empties it
    np.testing.assert_array_equal(qo_bank, qo_paper)
    assert moved_bank == moved


@pytest.mark.parametrize("seed", range(20))
def test_bank_step_pays_the_exact_rise_and_never_overdraws(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(0, 3, (1, 2))
    qo = q + rng.normal(0, 1, (1, 2))
    target = q[0] + rng.normal(0, 3, 2)
    level0 = rng.uniform(0, 0.05)
    alpha, beta = 0.2, 1.0
    before = objective_value(np.linalg.norm(q[0] - qo[0]), alpha, beta)
    level, _, vo_after = bank_step(q, qo, 0, target, level0, before, 8.0, alpha, beta, 0.01)
    after = objective_value(np.linalg.norm(q[0] - qo[0]), alpha, beta)
    assert vo_after == after
    assert level >= 0.0
    assert level + after == pytest.approx(level0 + before, abs=1e-14)


def test_lead_target_turns_right_when_pushed_back_and_not_otherwise():
    q = np.zeros((1, 2))
    goal = np.array([10.0, 0.0])
    out, side = np.empty(2), np.empty(2)
    lead_target(q, goal, 0, np.zeros(2), 1.0, 2.0, np.pi / 2, 0.3, 5.0, out, side)
    np.testing.assert_allclose(out, [1.0, 0.0])  # no neighbour: straight, at the free lead
    lead_target(q, goal, 0, np.array([-5.0, 0.0]), 1.0, 2.0, np.pi / 2, 0.3, 5.0, out, side)
    np.testing.assert_allclose(out, [0.0, -2.0], atol=1e-12)  # squarely opposed: right, crowd lead
    lead_target(q, goal, 0, np.array([0.0, 5.0]), 1.0, 2.0, np.pi / 2, 0.3, 5.0, out, side)
    np.testing.assert_allclose(out, [2.0, 0.0])  # pushed from the side: no turn
    lead_target(q, np.array([0.5, 0.0]), 0, np.zeros(2), 1.0, 2.0, np.pi / 2, 0.3, 5.0, out, side)
    np.testing.assert_allclose(out, [0.5, 0.0])  # the goal within the lead is the target


@pytest.mark.parametrize("n", [2, 3])
def test_lead_target_passes_on_the_side_the_neighbours_push_to(n):
    """Pushed back and clearly to the left (leftward share 0.6 > keep_right): the lead turns left;
    with keep_right = 1, or a push whose leftward share is below keep_right, it keeps right."""
    q = np.zeros((1, n))
    goal = np.zeros(n)
    goal[0] = 10.0
    w = np.empty(n)
    e = np.zeros(n)
    e[0] = 1.0
    w_norm = deadlock_direction(e, w)
    w /= w_norm  # the left of the way to the goal (+90 degrees in 2-D)
    out, side = np.empty(n), np.empty(n)
    push = 5.0 * (-0.8 * e + 0.6 * w)
    angle = np.pi / 2 * 0.8  # turn x how squarely the push opposes the way
    lead_target(q, goal, 0, push, 1.0, 2.0, np.pi / 2, 0.3, 5.0, out, side)
    np.testing.assert_allclose(out, 2.0 * (np.cos(angle) * e + np.sin(angle) * w), atol=1e-12)
    lead_target(q, goal, 0, push, 1.0, 2.0, np.pi / 2, 1.0, 5.0, out, side)
    np.testing.assert_allclose(out, 2.0 * (np.cos(angle) * e - np.sin(angle) * w), atol=1e-12)
    push = 5.0 * (-0.98 * e + np.sqrt(1 - 0.98**2) * w)  # nearly head-on: leftward share 0.2 < 0.3
    angle = np.pi / 2 * 0.98
    lead_target(q, goal, 0, push, 1.0, 2.0, np.pi / 2, 0.3, 5.0, out, side)
    np.testing.assert_allclose(out, 2.0 * (np.cos(angle) * e - np.sin(angle) * w), atol=1e-12)


def test_a_lone_agent_arrives_and_W_stays_constant():
    """30 m to go: the agent travels, stops on its goal with its bank full again, and with rho = 1
    W = V + B never leaves W(0) (to 1e-12); under eq. (6) it stalls at rest on its set-point."""
    banked = simulate(lone(), 200.0, record_every=0.5)
    assert np.abs(banked.W - banked.W[0]).max() < 1e-12
    assert banked.distance_to_goal(200.0)[0] < 1e-6
    assert np.linalg.norm(banked.v[-1]) < 1e-9
    assert banked.bank[-1, 0] == pytest.approx(banked.W[0], abs=1e-12)  # all of W is back in the bank
    assert np.all(banked.bank >= 0)
    scenario = lone()
    stalled = replace(scenario, params=replace(scenario.params, setpoint="paper"))  # same agent, eq. (6)
    paper_rule = simulate(stalled, 200.0, record_every=0.5)
    assert paper_rule.distance_to_goal(200.0)[0] > 15.0


def test_banks_start_at_alpha_minus_Vo_and_certify_W0():
    scenario = lone()
    state = scenario.initial_state()
    agent = scenario.params.agents[0]
    d0 = np.linalg.norm(state.q[0] - state.qo[0])
    assert state.store[0] == pytest.approx(agent.alpha - objective_value(d0, agent.alpha, agent.beta))
    assert state.store_cap[0] == pytest.approx(agent.alpha)  # at rest: the cap is alpha
    cert = certify(scenario)
    assert cert.form == "W(0) = V(0) + banks"
    assert cert.sharp.lhs == pytest.approx(start_energy(scenario)) == pytest.approx(agent.alpha)


def test_the_certified_reproduction_is_certified_and_keeps_its_margin():
    from lagav_env.reproduce import VARIANTS

    scenario = VARIANTS["certified"].scenario()
    cert = certify(scenario)
    assert cert.collision_free, cert.report()
    traj = simulate(scenario, 150.0, record_every=1.0)
    d = traj.diagnostics
    assert d.min_pair_distance > scenario.params.r
    assert d.ratio_max.max() <= 1.0
    assert d.max_energy_excess < cert.sharp.margin
    assert np.all(traj.bank >= 0)


def test_certify_adds_the_reserve_to_both_forms_and_refuses_a_bad_one():
    scenario = lone()
    plain, reserved = certify(scenario), certify(scenario, reserve=0.5)
    assert reserved.sharp.lhs == pytest.approx(plain.sharp.lhs + 0.5)
    assert reserved.eq17.lhs == pytest.approx(plain.eq17.lhs + 0.5)
    assert not certify(scenario, reserve=2.0).collision_free  # 0.0688 + 2 > barrier 1.75
    with pytest.raises(ValueError, match="reserve must be a finite number >= 0"):
        certify(scenario, reserve=-1.0)
