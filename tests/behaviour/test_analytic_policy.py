"""The environment and the core simulator are one physics: the analytic policy reproduces it."""

import numpy as np
import pytest

import lagav_env
from lagav_env import paper
from lagav_env.baselines import AnalyticPolicy
from lagav_env.control.law import control_law, local_law
from lagav_env.rollout import simulate
from lagav_env.sim import run_steps
from lagav_env.state import Diagnostics, SwarmState, kernel_config


def run_policy(env, policy, steps, seed=0):
    obs, _ = env.reset(seed=seed)
    policy.reset(obs)
    positions = [env._state.q.copy()]
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(policy(obs))
        positions.append(env._state.q.copy())
        if any(term.values()) or any(trunc.values()):
            break
    return np.array(positions)


def test_analytic_policy_on_paper12_reproduces_the_core_simulator():
    """paper12 with alpha = 2.8, whose agents meet within 320 s (Table I's alpha takes ~4500 s).

    The policy sees float32 observations, the core float64 states; they agree to 1e-6 m. (Past
    t = 308 s agents reach their goals, where the explicit law chatters on the cone of V^o and
    amplifies float32 rounding; :func:`test_policy_step_equals_kernel_step` covers every regime
    step by step instead.)
    """
    horizon, dt = 300.0, 0.01
    env = lagav_env.parallel_env("paper12", alpha=2.8, dt=dt, substeps=1, max_cycles=100_000)
    q_env = run_policy(env, AnalyticPolicy(env), round(horizon / dt))
    traj = simulate(paper.section_vi(alpha=2.8), horizon, dt=dt, record_every=dt, method="explicit")
    assert q_env.shape == traj.q.shape
    assert traj.diagnostics.min_pair_distance < env.scenario.params.R  # avoidance is active
    np.testing.assert_allclose(q_env, traj.q, atol=1e-6)


@pytest.mark.parametrize(
    ("rule", "escape"),
    [({}, False), ({"lead": 3.0, "keep_right": 1.0}, True)],  # the second rule jams into eq. (22)
)
def test_policy_step_equals_kernel_step(rule, escape):
    """From every state of a crowded episode, one environment step under the policy equals one
    kernel step of the law from the same state and set-points (to float32 observation rounding).

    That rounding, ``rho ~ 2^-23 |q|``, turns ``u^o`` by up to ``rho / d`` radians when the agent is
    a distance ``d`` from its set-point (the cone of V^o, where the banked rule's agents ride at
    speed): a force error up to ``mubar beta rho / d`` and, after one step, ``dt^2 / m`` times that.
    """
    dt = 0.01
    env = lagav_env.parallel_env("random", N=12, side=30.0, dt=dt, substeps=1, max_cycles=1500, **rule)
    obs, _ = env.reset(seed=5)
    policy = AnalyticPolicy(env)
    policy.reset(obs)
    params = env.scenario.params
    mass = np.array([a.vehicle.mass for a in params.agents])
    cfg = kernel_config(params, "explicit")
    goals = env.scenario.goals
    interacting = escapes = 0
    while env.agents:
        actions = policy(obs)
        before = SwarmState(env._state.q.copy(), env._state.v.copy(), goals + policy.qo_offset, env._state.t)
        rounding = 2.0**-23 * np.abs(before.q).max()
        cone = params.mubar * params.column("beta") * rounding / np.linalg.norm(before.q - before.qo, axis=1)
        diagnostics = Diagnostics(params.N)
        run_steps(params, before, dt, 1, diagnostics, cfg, goals)
        obs, _, _, _, infos = env.step(actions)
        error = np.abs(env._state.q - before.q).max(axis=1)
        assert np.all(error <= 1e-7 + dt**2 / mass * cone), (error, cone)
        error = np.abs(env._state.v - before.v).max(axis=1)
        assert np.all(error <= 1e-5 + dt / mass * cone), (error, cone)
        interacting += any(i["neighbors_in_range"] for i in infos.values())
        escapes += diagnostics.deadlock_steps.sum()
    assert interacting > 100  # avoidance was exercised
    assert escapes > 0 or not escape  # and eq. (22) where the rule jams


def test_local_law_matches_control_law_when_every_neighbour_is_sensed():
    env = lagav_env.parallel_env("random", N=10)
    obs, _ = env.reset(seed=3)
    state = env._state
    params = env.scenario.params
    rng = np.random.default_rng(0)
    state.v[:] = rng.normal(0, 1, state.v.shape)
    state.q[:] = state.q[0] + rng.uniform(-6, 6, state.q.shape)  # crowd them so pairs interact
    obs = env._observe()
    parts = env.layout.unflatten(np.stack([obs[a] for a in env.possible_agents]).astype(float))
    assert parts["neighbors_mask"].sum() > 0
    qo = state.qo
    goals = env.scenario.goals
    N, n = state.q.shape
    uo, ua, u = (np.empty((N, n)) for _ in range(3))
    cfg = kernel_config(params)
    control_law(state.q, state.v, qo, params.kernel, cfg, uo, ua, u, np.empty(N), np.empty(N, dtype=np.int64))
    uo2, ua2, u2 = (np.empty((N, n)) for _ in range(3))
    local_law(goals - state.q, state.v, qo - goals, parts["neighbors_pos"], parts["neighbors_mask"],
              params.kernel, cfg, uo2, ua2, u2)  # fmt: skip
    # float32 observations: agreement to single precision
    np.testing.assert_allclose(ua2, ua, rtol=1e-4, atol=1e-4 * params.mubar.max())
    np.testing.assert_allclose(u2, u, rtol=1e-4, atol=1e-4 * params.mubar.max())


def test_certified_analytic_policy_solves_the_circle_swap():
    """With the presets' defaults (banked set-point rule) the law sampled at 10 Hz swaps the ring."""
    env = lagav_env.parallel_env("circle", max_cycles=2500)
    obs, _ = env.reset(seed=0)
    policy = AnalyticPolicy(env)
    policy.reset(obs)
    from lagav_env.certificate import certify

    assert certify(env.scenario).collision_free
    min_distance, steps = np.inf, 0
    while env.agents:
        obs, _, term, _, infos = env.step(policy(obs))
        min_distance = min(min_distance, min(i["min_distance"] for i in infos.values()))
        steps += 1
    assert all(term.values()) and all(i["arrived"] for i in infos.values())
    assert min_distance > env.scenario.params.r
    assert steps < env.max_cycles


@pytest.mark.parametrize("scenario", ["circle", "crossing"])
def test_analytic_policy_drives_the_environment_without_collision(scenario):
    env = lagav_env.parallel_env(scenario)
    obs, _ = env.reset(seed=0)
    policy = AnalyticPolicy(env)
    policy.reset(obs)
    start = np.linalg.norm(env.scenario.goals - env._state.q, axis=1)
    min_distance = np.inf
    for _ in range(300):
        obs, _, term, trunc, infos = env.step(policy(obs))
        min_distance = min(min_distance, min(i["min_distance"] for i in infos.values()))
        if any(term.values()) or any(trunc.values()):
            break
    assert min_distance > env.scenario.params.r
    assert np.linalg.norm(env.scenario.goals - env._state.q, axis=1).mean() < start.mean()
