"""Bad input raises a clear ValueError/RuntimeError; nothing is silently clipped."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import lagav_env
from lagav_env.episode import ENV_OPTIONS, REWARD_WEIGHTS
from lagav_env.scenarios import PRESETS


@pytest.fixture
def env():
    env = lagav_env.parallel_env("circle", N=3)
    env.reset(seed=0)
    return env


def _with(env, agent, action):
    actions = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    actions[agent] = action
    return actions


# -- actions --------------------------------------------------------------------------------------

BAD_ACTIONS = {
    "nan": (np.array([np.nan, 0.0]), r"action of agent_1 must be finite"),
    "inf": (np.array([0.0, np.inf]), r"action of agent_1 must be finite"),
    "-inf float32": (np.array([-np.inf, 0.0], dtype=np.float32), r"action of agent_1 must be finite"),
    "too long": (np.zeros(3), r"action of agent_1 must have shape \(2,\), got \(3,\)"),
    "2-d": (np.zeros((1, 2)), r"action of agent_1 must have shape \(2,\), got \(1, 2\)"),
    "scalar": (0.5, r"action of agent_1 must have shape \(2,\), got \(\)"),
    "strings": (np.array(["0.1", "0.2"]), r"action of agent_1 must be numeric, got dtype <U3"),
    "python strings": (["a", "b"], r"action of agent_1 must be numeric"),
    "objects": (np.array([0.1, 0.2], dtype=object), r"action of agent_1 must be numeric, got dtype object"),
    "None": (None, r"action of agent_1 must be numeric, got dtype object"),
    "complex": (np.array([1j, 0.0]), r"action of agent_1 must be numeric, got dtype complex"),
}


@pytest.mark.parametrize("case", sorted(BAD_ACTIONS))
def test_bad_action_is_rejected(env, case):
    action, message = BAD_ACTIONS[case]
    q, t = env._state.q.copy(), env._state.t
    with pytest.raises(ValueError, match=message):
        env.step(_with(env, "agent_1", action))
    # the rejected step did not advance the episode
    np.testing.assert_array_equal(env._state.q, q)
    assert env._state.t == t and env.num_steps == 0
    env.step(_with(env, "agent_1", np.zeros(2)))


def test_missing_agent(env):
    actions = _with(env, "agent_0", np.zeros(2))
    del actions["agent_1"]
    with pytest.raises(ValueError, match=r"missing \['agent_1'\], unknown \[\]"):
        env.step(actions)


def test_unknown_agent(env):
    with pytest.raises(ValueError, match=r"missing \[\], unknown \['agent_7'\]"):
        env.step(_with(env, "agent_7", np.zeros(2)))


def test_agents_keyed_by_index(env):
    with pytest.raises(ValueError, match=r"missing \['agent_0', 'agent_1', 'agent_2'\], unknown \[0, 1, 2\]"):
        env.step({i: np.zeros(2) for i in range(3)})


def test_unknown_agent_ids_of_mixed_types(env):
    """Two unknown keys that do not compare (an int and a str) must still give the ValueError."""
    actions = _with(env, "agent_0", np.zeros(2))
    actions[0] = np.zeros(2)
    actions["agent_9"] = np.zeros(2)
    with pytest.raises(ValueError, match=r"actions must name exactly the live agents"):
        env.step(actions)


@pytest.mark.parametrize("actions", [[np.zeros(2)] * 3, np.zeros((3, 2)), None, "agent_0"])
def test_actions_must_be_a_mapping(env, actions):
    with pytest.raises(ValueError, match=r"actions must be a mapping from agent name to action"):
        env.step(actions)


def test_step_before_reset():
    env = lagav_env.parallel_env("circle", N=3)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step({a: np.zeros(2) for a in env.possible_agents})
    with pytest.raises(RuntimeError, match=r"state\(\) called before reset\(\)"):
        env.state()
    renv = lagav_env.parallel_env("circle", N=3, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"render\(\) called before reset\(\)"):
        renv.render()


def test_step_after_the_episode_ended():
    env = lagav_env.parallel_env("circle", N=3, max_cycles=2)
    env.reset(seed=0)
    for _ in range(2):
        env.step({a: np.zeros(2) for a in env.agents})
    assert env.agents == []
    for actions in ({}, {a: np.zeros(2) for a in env.possible_agents}):
        with pytest.raises(
            RuntimeError, match=r"step\(\) called on a finished episode; call reset\(\) first"
        ):
            env.step(actions)
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})


def test_gymnasium_view_rejects_bad_actions():
    genv = gymnasium.make(lagav_env.env_id("circle"), N=3).unwrapped
    with pytest.raises(RuntimeError, match=r"before reset"):
        genv.step(np.zeros(6, dtype=np.float32))
    genv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(6,\), got \(4,\)"):
        genv.step(np.zeros(4, dtype=np.float32))
    with pytest.raises(ValueError, match=r"must be finite"):
        genv.step(np.array([0, 0, np.nan, 0, 0, 0], dtype=np.float32))


def test_aec_view_rejects_a_bad_action_when_the_cycle_completes():
    """The AEC view buffers actions and steps the swarm on the cycle's last agent: the error comes
    then, names the offending agent, and the swarm has not moved."""
    aec = lagav_env.env("circle", N=3)
    aec.reset(seed=0)
    aec.step(np.array([np.nan, 0.0]))
    aec.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"action of agent_0 must be finite"):
        aec.step(np.zeros(2))
    assert aec.unwrapped.num_steps == 0


# -- constructor options --------------------------------------------------------------------------


def test_unknown_scenario_name():
    with pytest.raises(ValueError, match=r"unknown scenario 'nope'; known: \[") as err:
        lagav_env.parallel_env("nope")
    for name in PRESETS:
        assert repr(name) in str(err.value)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_unknown_key_lists_the_allowed_ones(preset):
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['colour', 'speedup'\]") as err:
        lagav_env.parallel_env(preset, colour="red", speedup=2)
    message = str(err.value)
    for key in (*ENV_OPTIONS, *PRESETS[preset].defaults):
        assert repr(key) in message, key


def test_overrides_need_a_preset_name(swarm):
    with pytest.raises(ValueError, match=r"scenario overrides \['N'\] need a preset name"):
        lagav_env.parallel_env(swarm([[0.0, 0.0], [10.0, 0.0]]), N=4)


BAD_OPTIONS = [
    ({"dt": 0}, r"dt must be a finite number > 0, got 0"),
    ({"dt": -0.1}, r"dt must be a finite number > 0, got -0.1"),
    ({"dt": float("nan")}, r"dt must be a finite number > 0, got nan"),
    ({"dt": "fast"}, r"dt must be a finite number > 0, got 'fast'"),
    ({"substeps": 0}, r"substeps must be an integer >= 1, got 0"),
    ({"substeps": 2.5}, r"substeps must be an integer >= 1, got 2.5"),
    ({"max_cycles": 0}, r"max_cycles must be an integer >= 1, got 0"),
    ({"max_cycles": -3}, r"max_cycles must be an integer >= 1, got -3"),
    ({"max_cycles": 10.0}, r"max_cycles must be an integer >= 1, got 10.0"),
    ({"action_mode": "foo"}, r"action_mode must be 'unit' or 'newton', got 'foo'"),
    ({"reward_weights": {"speed": 1.0}}, r"unknown reward weight 'speed'; known: \['arrival', 'collision'"),
    ({"reward_weights": {"progress": float("inf")}}, r"reward_weights\['progress'\] must be a finite number"),
    ({"obs_dropout": 1.0}, r"obs_dropout must lie in \[0, 1\), got 1.0"),
    ({"obs_dropout": -0.5}, r"obs_dropout must lie in \[0, 1\), got -0.5"),
    ({"obs_noise": -0.01}, r"obs_noise must be a finite number >= 0 \(m\), got -0.01"),
    ({"arrival_tolerance": 0.0}, r"arrival_tolerance must be a finite number > 0, got 0.0"),
    ({"render_mode": "foo"}, r"render_mode must be one of \['human', 'rgb_array'\] or None"),
    ({"method": "rk4"}, r"method must be one of \['explicit', 'imex'\], got 'rk4'"),
    ({"N": 1}, r"N must be an integer >= 2, got 1"),
    ({"R": -1.0}, r"R must be a finite number > 0 \(m\), got -1.0"),
]


@pytest.mark.parametrize(("kwargs", "message"), BAD_OPTIONS, ids=[str(k) for k, _ in BAD_OPTIONS])
def test_bad_option_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        lagav_env.parallel_env("circle", **kwargs)


@pytest.mark.parametrize("kwargs", [{"max_cycles": True}, {"substeps": True}])
def test_booleans_are_not_counts(kwargs):
    """``max_cycles=True`` is not an episode length (the presets reject ``N=True`` the same way)."""
    with pytest.raises(ValueError, match=r"must be an integer >= 1, got True"):
        lagav_env.parallel_env("circle", **kwargs)


@pytest.mark.parametrize("weights", [[1.0, 2.0], "progress", 3.0])
def test_reward_weights_must_be_a_mapping(weights):
    with pytest.raises(ValueError, match=r"reward_weights"):
        lagav_env.parallel_env("circle", reward_weights=weights)


def test_good_options_are_taken():
    env = lagav_env.parallel_env(
        "circle", N=3, dt=0.05, substeps=3, max_cycles=9, reward_weights={"effort": 0.5}, obs_noise=0.1
    )
    assert (env.dt, env.substeps, env.max_cycles) == (0.05, 3, 9)
    assert env.reward_weights == {**REWARD_WEIGHTS, "effort": 0.5}
    assert lagav_env.parallel_env("circle", dt=0.1).substeps == 10  # kernel steps of at most 0.01 s


# -- saturation: nothing is silently clipped ------------------------------------------------------

MU, MASS, DT, SUBSTEPS = 8.0, 2.0, 0.1, 7


@pytest.fixture
def free_pair(swarm):
    """Two double integrators 500 m apart, at rest."""
    scenario = swarm([[0.0, 0.0], [500.0, 0.0]], mass=MASS, mu=MU)
    env = lagav_env.parallel_env(scenario, dt=DT, substeps=SUBSTEPS)
    env.reset(seed=0)
    return env


def _dv(env, actions):
    v0 = env._state.v.copy()
    *_, infos = env.step(actions)
    return env._state.v - v0, infos


@pytest.mark.parametrize(
    "action",
    [[3.0, 4.0], [2.0, 0.5], [-1.5, 0.0], [0.9, 0.9], [1e6, -1e6]],
)
def test_action_outside_the_ball_is_saturated_along_its_direction(free_pair, action):
    a = np.array(action, dtype=np.float32)
    a64 = a.astype(float)
    norm = float(np.linalg.norm(a64))
    assert norm > 1
    dv, infos = _dv(free_pair, {"agent_0": a, "agent_1": np.zeros(2, np.float32)})
    expected = MU * (a64 / norm) / MASS * DT  # force mu along a, not per-axis clipping
    np.testing.assert_allclose(dv[0], expected, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(dv[0]), MU / MASS * DT, rtol=1e-9)
    np.testing.assert_array_equal(dv[1], [0.0, 0.0])
    assert infos["agent_0"]["saturated"] is True
    assert infos["agent_0"]["control_ratio"] == pytest.approx(norm, rel=1e-9)
    assert infos["agent_1"]["saturated"] is False and infos["agent_1"]["control_ratio"] == 0.0


@pytest.mark.parametrize(
    ("action", "dtype"),
    [
        ([0.3, -0.4], np.float32),
        ([1.0, 0.0], np.float32),
        ([0.0, -1.0], np.float32),
        ([-0.01, 0.02], np.float32),
        ([0.0, 0.0], np.float32),
        ([0.6, 0.8], np.float64),  # norm exactly 1 (in float32 it is 1 + 2.4e-8: saturated, correctly)
        ([0.3, -0.4], np.float64),
    ],
)
def test_action_inside_the_ball_is_applied_exactly(free_pair, action, dtype):
    a = np.array(action, dtype=dtype)
    norm = float(np.linalg.norm(a.astype(float)))
    assert norm <= 1
    dv, infos = _dv(free_pair, {"agent_0": a, "agent_1": -a})
    np.testing.assert_allclose(dv[0], MU * a.astype(float) / MASS * DT, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dv[1], -dv[0], rtol=1e-12, atol=1e-15)
    for agent in ("agent_0", "agent_1"):
        assert infos[agent]["saturated"] is False
        assert infos[agent]["control_ratio"] == pytest.approx(norm, rel=1e-6, abs=1e-12)


def test_integer_and_list_actions_are_numeric(free_pair):
    dv, _ = _dv(free_pair, {"agent_0": [0, 1], "agent_1": np.array([-1, 0], dtype=np.int64)})
    np.testing.assert_allclose(dv, [[0.0, MU / MASS * DT], [-MU / MASS * DT, 0.0]], rtol=1e-12)


def test_newton_mode_saturates_the_force(swarm):
    env = lagav_env.parallel_env(
        swarm([[0.0, 0.0], [500.0, 0.0]], mass=MASS, mu=MU), dt=DT, substeps=SUBSTEPS, action_mode="newton"
    )
    env.reset(seed=0)
    dv, infos = _dv(env, {"agent_0": np.array([3.0 * MU, 4.0 * MU]), "agent_1": np.array([0.25 * MU, 0.0])})
    np.testing.assert_allclose(dv[0], MU * np.array([0.6, 0.8]) / MASS * DT, rtol=1e-9)
    np.testing.assert_allclose(dv[1], [0.25 * MU / MASS * DT, 0.0], rtol=1e-9)
    assert infos["agent_0"]["saturated"] is True and infos["agent_0"]["control_ratio"] == pytest.approx(5.0)
    assert infos["agent_1"]["saturated"] is False and infos["agent_1"]["control_ratio"] == pytest.approx(0.25)


def test_heterogeneous_mu_scales_unit_actions():
    env = lagav_env.parallel_env("circle", N=3, mu=[5.0, 10.0, 20.0], mass=[1.0, 2.0, 4.0], dt=DT)
    env.reset(seed=0)
    dv, infos = _dv(env, {a: np.array([0.0, 0.5], np.float32) for a in env.agents})
    np.testing.assert_allclose(dv[:, 1], 0.5 * np.array([5.0, 5.0, 5.0]) * DT, rtol=1e-9)
    assert all(info["control_ratio"] == pytest.approx(0.5) for info in infos.values())
