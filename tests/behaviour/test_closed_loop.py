"""Closed-loop behaviour of the paper's controller on the one simulation kernel."""

from dataclasses import replace

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams, TerrainVehicle, paper
from lagav_env.certificate import certify, size_alpha
from lagav_env.control.faults import PERFECT
from lagav_env.rollout import simulate
from lagav_env.sim import advance_batch, run_steps
from lagav_env.state import Diagnostics, SwarmState, kernel_config


def head_on(deadlock_escape: bool, alpha: float | None = None) -> Scenario:
    """Two agents swapping along the x axis: a symmetric deadlock of Prop. 5.1."""
    agent = AgentParams(vehicle=DoubleIntegrator(1.0), mu=100.0, kappa=4.0, alpha=alpha or 1.0)
    params = SwarmParams(
        agents=(agent, agent), R=6.0, r=2.0, h=5.5, deadlock_escape=deadlock_escape, setpoint="paper"
    )
    q0 = np.array([[-10.0, 0.0], [10.0, 0.0]])
    scenario = Scenario("head_on", params, q0, np.zeros((2, 2)), q0[::-1].copy())
    if alpha is None:
        return head_on(deadlock_escape, size_alpha(scenario, margin=0.1))
    return scenario


def test_head_on_stalls_without_eq22_and_passes_with_it():
    """Without eq. (22) the pair stops face to face; with it they pass each other.

    Passing uses up the set-points' lead (eq. 6 pays q^o's progress from the agents' own
    dissipation), so after passing they come to rest on their set-points short of the goals.
    """
    runs = {}
    for escape in (False, True):
        scenario = head_on(escape)
        assert certify(scenario).collision_free
        traj = simulate(scenario, 300.0)
        runs[escape] = traj
        d = traj.diagnostics
        assert d.min_pair_distance > scenario.params.r
        assert d.ratio_max.max() <= 1.0
        assert d.max_lyapunov_increase < 1e-9 and np.all(np.diff(traj.V) <= 1e-9)
    stalled, passed = runs[False], runs[True]
    x_stalled, x_passed = stalled.q[:, :, 0], passed.q[:, :, 0]
    assert np.all(x_stalled[:, 0] < x_stalled[:, 1])  # never crossed
    assert np.all(np.abs(stalled.q[-1, :, 1]) < 1e-9)  # still on the axis of symmetry
    assert np.all(np.linalg.norm(stalled.v[-1], axis=1) < 1e-6)
    assert stalled.diagnostics.deadlock_steps.sum() == 0
    assert x_passed[-1, 0] > x_passed[-1, 1]  # crossed
    assert np.all(passed.diagnostics.deadlock_steps > 0)
    assert np.all(passed.distance_to_goal(300.0) < stalled.distance_to_goal(300.0) - 5.0)
    # opposite sides: the rotation sense of eq. (22) broke the symmetry consistently
    assert passed.q[-1, 0, 1] * passed.q[-1, 1, 1] < 0


def random_certified(n: int, N: int, seed: int, terrain: bool = False, setpoint: str = "banked") -> Scenario:
    """N agents at least R apart with random goals, alpha sized so that Prop. 4.3 applies."""
    rng = np.random.default_rng(seed)
    R, r, h = 6.0, 3.0, 5.0

    def spread():
        pts = []
        while len(pts) < N:
            p = rng.uniform(-20, 20, n)
            if all(np.linalg.norm(p - x) >= R for x in pts):
                pts.append(p)
        return np.array(pts)

    agents = []
    for i in range(N):
        if terrain and i % 2:
            veh = TerrainVehicle(mass=2.0, amplitude=0.3, wavenumber=0.5, n=n)
        else:
            veh = DoubleIntegrator(1.0 + i % 3)
        kappa = 4.0 + 2 * veh.gamma * veh.lam_hi / veh.lam_lo
        agents.append(AgentParams(vehicle=veh, mu=200.0, kappa=kappa, alpha=1.0))
    params = SwarmParams(agents=tuple(agents), R=R, r=r, h=h, n=n, setpoint=setpoint)
    scenario = Scenario("random", params, spread(), rng.normal(0, 0.2, (N, n)), spread())
    alpha = size_alpha(scenario, margin=0.1)
    return replace(scenario, params=params.with_agents(alpha=alpha))


@pytest.mark.parametrize("setpoint", ["banked", "paper"])
@pytest.mark.parametrize(("n", "terrain"), [(2, False), (2, True), (3, False), (3, True)])
def test_certified_swarm_keeps_its_guarantees(n, terrain, setpoint):
    scenario = random_certified(n, N=8, seed=n, terrain=terrain, setpoint=setpoint)
    cert = certify(scenario)
    assert cert.collision_free, cert.report()
    traj = simulate(scenario, 60.0, record_every=0.5)
    d = traj.diagnostics
    assert d.min_pair_distance > scenario.params.r
    assert d.ratio_max.max() <= 1.0  # Prop. 4.3(ii) at every step, before the actuator limit
    assert d.saturated_steps.sum() == 0
    # W = V + banks is non-increasing up to the discretisation error, and stays below the barrier
    assert traj.W.max() - traj.W[0] <= d.max_energy_excess + 1e-12
    assert d.max_energy_excess < 1e-2 * traj.W[0]
    assert traj.W[0] == pytest.approx(cert.sharp.lhs)
    assert traj.W.max() < cert.sharp.rhs
    assert np.all(traj.bank >= 0)


def test_paper_example_first_500_seconds():
    """The Table I run: no collision, ||u|| well inside mu, V falls, agents still far."""
    scenario = paper.section_vi()
    traj = simulate(scenario, 500.0)
    d = traj.diagnostics
    assert d.min_pair_distance > scenario.params.r
    assert d.ratio_max.max() < 1.0
    assert traj.V[-1] < traj.V[0]
    dist = traj.distance_to_goal(400.0)
    assert np.all((dist > 25.0) & (dist < 40.0))


def test_batch_kernel_matches_single_swarm():
    scenario = random_certified(2, N=6, seed=7)
    params = scenario.params
    B = 3
    states = [scenario.initial_state() for _ in range(B)]
    for b, st in enumerate(states):  # different initial velocities per batch member
        st.v *= 1 + 0.5 * b
    q = np.stack([s.q for s in states])
    v = np.stack([s.v for s in states])
    qo = np.stack([s.qo for s in states])
    goal = np.broadcast_to(scenario.goals, q.shape).copy()
    diag = np.stack([Diagnostics(params.N).diag for _ in range(B)])
    counts = np.zeros((B, params.N, 2), dtype=np.int64)
    window = np.stack([Diagnostics(params.N).window for _ in range(B)])
    ag = params.kernel
    cfg = kernel_config(params)
    zeros = np.zeros_like(goal)
    banks = np.stack([s.store for s in states])
    caps = np.stack([s.store_cap for s in states])
    qh = np.stack([s.qh for s in states])
    vh = np.stack([s.vh for s in states])
    clock = np.zeros((B, 1), dtype=np.int64)
    advance_batch(
        q, v, qo, banks, goal, zeros, zeros, np.zeros(B), 0.01, 500, ag, cfg, caps, diag, counts, window,
        PERFECT, qh, vh, clock, 1,
    )  # fmt: skip
    for b, st in enumerate(states):
        diagnostics = Diagnostics(params.N)
        run_steps(params, st, 0.01, 500, diagnostics, cfg, scenario.goals)
        np.testing.assert_array_equal(q[b], st.q)
        np.testing.assert_array_equal(v[b], st.v)
        np.testing.assert_array_equal(qo[b], st.qo)
        np.testing.assert_array_equal(diag[b], diagnostics.diag)
        np.testing.assert_array_equal(window[b], diagnostics.window)


def test_moving_goal_keeps_V_non_increasing_and_stalls_once_caught_up():
    """Remark 3.1 with a goal that runs away at 5 cm/s.

    Whatever q*(t) does, eq. (6) rate-limits q^o, so V never grows (up to the discretisation
    error). But q^o's progress is paid by the agent's own dissipation: once the agent has caught
    its set-point and come to rest, q^o cannot move, and the goal escapes. This is the paper's
    law, not a fault of the integrator (docs/design.md#section-vi).
    """
    agent = AgentParams(vehicle=DoubleIntegrator(1.0), mu=50.0, kappa=4.0, alpha=2.0)
    params = SwarmParams(agents=(agent,), R=6.0, r=2.0, h=5.0, setpoint="paper")
    speed = np.array([0.05, 0.02])

    def goal_path(t):
        return np.array([[5.0, 0.0]]) + speed * t

    scenario = Scenario("moving", params, np.zeros((1, 2)), np.zeros((1, 2)), goal_path(0.0), goal_path)
    traj = simulate(scenario, 400.0)
    np.testing.assert_allclose(traj.goals[-1], goal_path(400.0))
    d = traj.diagnostics
    assert d.max_lyapunov_increase < 1e-9
    assert np.all(np.diff(traj.V) <= 1e-9)
    at_rest = np.linalg.norm(traj.v[-1, 0]) < 1e-9 and np.linalg.norm(traj.q[-1, 0] - traj.qo[-1, 0]) < 1e-9
    assert at_rest
    # the set-point advanced about as far as its initial lead (eq. 7: 3.3 m), the goal 21.5 m
    assert np.linalg.norm(traj.qo[-1, 0] - traj.qo[0, 0]) < 2.5
    assert traj.distance_to_goal(400.0)[0] > 20.0


def test_state_and_arguments_are_checked():
    scenario = paper.section_vi()
    with pytest.raises(ValueError, match="dt must be a finite positive number"):
        simulate(scenario, 10.0, dt=0.0)
    with pytest.raises(ValueError, match="duration must be a finite positive number"):
        simulate(scenario, float("nan"))
    bad = Scenario("moving", scenario.params, scenario.q0, scenario.v0, scenario.goals,
                   lambda t: scenario.goals * (np.nan if t > 5 else 1.0))  # fmt: skip
    with pytest.raises(ValueError, match=r"goal_path\(.*\) must be finite"):
        simulate(bad, 10.0)


def test_run_steps_advances_time():
    scenario = paper.section_vi()
    state: SwarmState = scenario.initial_state()
    run_steps(
        scenario.params, state, 0.01, 10, Diagnostics(12), kernel_config(scenario.params), scenario.goals
    )
    assert state.t == pytest.approx(0.1)


def test_run_steps_takes_read_only_and_integer_inputs_as_their_float_copies():
    """The scenario's read-only goals and an integer goal run as a writable float copy would."""
    scenario = paper.section_vi()
    params, cfg = scenario.params, kernel_config(scenario.params)
    assert not scenario.goals.flags.writeable
    runs = []
    for goal in (scenario.goals, scenario.goals.copy(), np.round(scenario.goals).astype(int)):
        state = scenario.initial_state()
        run_steps(params, state, 0.01, 20, Diagnostics(12), cfg, goal)
        runs.append(state.q)
    np.testing.assert_array_equal(runs[0], runs[1])
    rounded = scenario.initial_state()
    run_steps(params, rounded, 0.01, 20, Diagnostics(12), cfg, np.round(scenario.goals))
    np.testing.assert_array_equal(runs[2], rounded.q)


@pytest.mark.parametrize("name", ["goal", "goal_vel", "u_ext"])
def test_run_steps_rejects_an_input_of_the_wrong_shape(name):
    scenario = paper.section_vi()
    with pytest.raises(
        ValueError, match=rf"{name} must have shape \(12, 2\) \(agents, dimensions\), got \(2,\)"
    ):
        run_steps(
            scenario.params,
            scenario.initial_state(),
            0.01,
            1,
            Diagnostics(12),
            kernel_config(scenario.params),
            **{name: np.zeros(2)},
        )


def chase() -> Scenario:
    """One Table I agent whose set-point starts 10 m ahead on the way to a goal 30 m away."""
    agent = AgentParams(vehicle=DoubleIntegrator(3.0), mu=1000.0, kappa=10.0, alpha=0.688, a=2.0, b=1.0)
    params = SwarmParams(agents=(agent,), R=6.0, r=4.0, h=5.5, packing="paper", setpoint="paper")
    return Scenario("chase", params, np.zeros((1, 2)), np.zeros((1, 2)), np.array([[30.0, 0.0]]))


def test_explicit_objective_pumps_energy_where_the_agent_crosses_its_setpoint():
    """The finding behind the default method (docs/design.md#section-vi)."""
    implicit = simulate(chase(), 100.0, record_every=0.05, method="imex")
    explicit = simulate(chase(), 100.0, record_every=0.05, method="explicit")
    # the same motion (to O(dt)) until the agent catches its set-point near t = 70 s
    early = implicit.t <= 60.0
    np.testing.assert_allclose(implicit.q[early], explicit.q[early], atol=0.01)
    # imex: braked by the cone, at rest on the set-point, V never grew
    assert implicit.diagnostics.max_lyapunov_increase < 1e-12
    assert np.linalg.norm(implicit.v[-1]) < 1e-9
    assert np.linalg.norm(implicit.q[-1] - implicit.qo[-1]) < 1e-9
    assert implicit.distance_to_goal(100.0)[0] > 5.0
    # explicit: pulled forward across the apex, the set-point leapfrogs, V grows, the agent races
    assert explicit.diagnostics.max_lyapunov_increase > 0.05
    assert np.linalg.norm(explicit.v, axis=-1).max() > 20.0
    assert explicit.distance_to_goal(100.0)[0] < 0.1


def test_duration_is_not_rounded_up_to_the_recording_interval():
    traj = simulate(paper.section_vi(), 10.0, record_every=3.0)
    np.testing.assert_allclose(traj.t, [0.0, 3.0, 6.0, 9.0, 10.0])
