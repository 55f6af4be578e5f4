"""The ``cbf`` shield (a decentralized CBF-QP, :mod:`lagav_env.control.cbf`) in closed loop.

It is not certified: its barriers hold only while every QP is feasible. So the claim tested is
the honest one: against adversaries in crowded cases every collision comes with infeasible QPs
the info reported at or before it (never a silent collision), and where every QP stays feasible
no pair comes within r. Plus: the API, what it reports, what it refuses, and that without
neighbours it applies the policy's force exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import lagav_env
from lagav_env.baselines import make_policy
from lagav_env.shield import CBF_CAVEAT, SHIELD_MODES, ConditionalGuarantee

ADVERSARIES = ("adv-nearest", "adv-centroid", "adv-random")


def run_episode(env, policy_name: str, seed: int):
    """Per step: (min distance, this step's infeasible QPs summed over agents, infos of agent_0),
    and the reset's infos."""
    obs, reset_infos = env.reset(seed=seed)
    policy = make_policy(policy_name, env, seed=seed)
    steps = []
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs))
        steps.append(
            (
                min(i["min_distance"] for i in infos.values()),
                sum(i["cbf_infeasible"] for i in infos.values()),
                infos,
            )
        )
    return steps, reset_infos


CROWDED = [(12, "adv-centroid"), (12, "adv-nearest"), (24, "adv-centroid")]


@pytest.mark.parametrize("gamma", [1.0, 1e-3])
@pytest.mark.parametrize(("N", "adversary"), CROWDED)
def test_no_silent_collision_against_adversaries(N, adversary, gamma):
    """Every step with a pair closer than r has a non-zero infeasible count at or before it."""
    env = lagav_env.parallel_env("circle", N=N, jitter=1.0, max_cycles=150)
    env = lagav_env.shield(env, "cbf", cbf_gamma=gamma)
    r = env.scenario.params.r
    steps, _ = run_episode(env, adversary, seed=N)
    reported = 0
    for t, (d_min, infeasible, infos) in enumerate(steps):
        reported += infeasible
        if d_min < r:
            assert reported > 0, f"step {t}: a pair at {d_min:.3f} m < r with every QP feasible so far"
        for agent, info in infos.items():
            assert info["control_ratio"] <= 1.0 and not info["saturated"], agent
            assert info["cbf_infeasible"] <= env.unwrapped.substeps
            assert info["shield_active"] or info["cbf_infeasible"] == 0
    if gamma == 1.0:  # not vacuous: at the paper's gain these adversaries do get through, reported
        assert min(s[0] for s in steps) < r


@pytest.mark.parametrize("adversary", ADVERSARIES)
def test_where_every_qp_is_feasible_no_pair_comes_within_r(adversary):
    """circle N = 8 with gamma small enough for the sampled-data filter (gamma h^2 dt < 1 for the
    barrier values that occur): no QP infeasible, and no pair within r."""
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=8, max_cycles=150), "cbf", cbf_gamma=1e-3)
    steps, _ = run_episode(env, adversary, seed=1)
    assert sum(s[1] for s in steps) == 0
    assert min(s[0] for s in steps) > env.scenario.params.r


def test_a_pair_pushed_together_stops_short_of_r():
    env = lagav_env.parallel_env(
        "custom", starts=[[-2.9, 0.0], [2.9, 0.0]], goals=[[10.0, 0.0], [-10.0, 0.0]], max_cycles=100
    )
    env = lagav_env.shield(env, "cbf", cbf_gamma=1e-2)
    steps, _ = run_episode(env, "adv-nearest", seed=0)
    assert sum(s[1] for s in steps) == 0
    d_min = min(s[0] for s in steps)
    assert env.scenario.params.r < d_min < env.scenario.params.r + 0.1  # as close as the barrier allows
    assert all(s[2]["agent_0"]["shield_active"] for s in steps[5:])  # it keeps overriding the push


def test_without_neighbours_the_policys_force_is_applied_exactly():
    """Agents that never come within R of each other: the trajectory is the plain env's."""
    kwargs = {"starts": [[0.0, 0.0], [40.0, 0.0]], "goals": [[0.0, 20.0], [40.0, -20.0]], "max_cycles": 40}
    plain = lagav_env.parallel_env("custom", **kwargs)
    cbf = lagav_env.shield(lagav_env.parallel_env("custom", **kwargs), "cbf")
    obs_p, _ = plain.reset(seed=0)
    obs_c, _ = cbf.reset(seed=0)
    policy = make_policy("naive", plain)
    while plain.agents:
        actions = policy(obs_p)
        obs_p, *_ = plain.step(actions)
        obs_c, _, _, _, infos_c = cbf.step(actions)
        for agent in plain.possible_agents:
            np.testing.assert_array_equal(obs_c[agent], obs_p[agent])
            assert infos_c[agent]["shield_delta"] == 0.0 and not infos_c[agent]["shield_active"]
            assert infos_c[agent]["cbf_infeasible"] == 0
    np.testing.assert_array_equal(cbf.unwrapped._state.q, plain._state.q)


def test_it_reports_no_certificate_and_refuses_strict():
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=6, max_cycles=5), "cbf")
    _, infos = env.reset(seed=0)
    assert all(i["certified"] is False for i in infos.values())
    assert isinstance(env.certificate, ConditionalGuarantee) and not env.certificate.collision_free
    report = env.certificate.report()
    assert report.startswith(CBF_CAVEAT)
    assert "safe only while every QP is feasible" in report and "not guaranteed" in report
    assert "NOT certified" in report and env.certificate.as_dict()["collision_free"] is False
    assert env.certificate.min_barrier > 0  # the circle starts at rest, more than r apart
    _, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    info = infos["agent_0"]
    assert info["certified"] is False
    assert {"shield_active", "shield_delta", "cbf_infeasible", "cbf_infeasible_total"} <= set(info)
    assert "w_increase" not in info  # no energy is tracked
    with pytest.raises(ValueError, match="strict=True cannot hold"):
        lagav_env.shield(lagav_env.parallel_env("circle", N=3), "cbf", strict=True)
    assert "NOT certified" in SHIELD_MODES["cbf"]


def test_bad_options_are_rejected():
    base = lagav_env.parallel_env("circle", N=3)
    with pytest.raises(ValueError, match=r"cbf_gamma must be a finite number > 0, got 0\.0"):
        lagav_env.shield(base, "cbf", cbf_gamma=0.0)
    with pytest.raises(ValueError, match="cbf_gamma applies to the 'cbf' shield only"):
        lagav_env.shield(base, "tank", cbf_gamma=1.0)
    with pytest.raises(ValueError, match="double integrators"):
        lagav_env.shield(lagav_env.parallel_env("circle", N=3, vehicle="terrain"), "cbf")


def test_the_cumulative_count_and_determinism():
    def episode():
        env = lagav_env.shield(lagav_env.parallel_env("circle", N=12, jitter=1.0, max_cycles=40), "cbf")
        return run_episode(env, "adv-centroid", seed=5)[0]

    first, second = episode(), episode()
    total = 0
    for (d1, n1, infos1), (d2, n2, infos2) in zip(first, second, strict=True):
        assert (d1, n1) == (d2, n2) and infos1 == infos2
        total += infos1["agent_0"]["cbf_infeasible"]
        assert infos1["agent_0"]["cbf_infeasible_total"] == total
    assert total > 0  # the centroid adversary does make QPs infeasible here


def test_the_cbf_shield_passes_the_parallel_api_test():
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=4, max_cycles=30), "cbf")
    parallel_api_test(env, num_cycles=40)
