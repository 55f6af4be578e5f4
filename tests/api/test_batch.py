"""The batched core: swarm b is the PettingZoo env seeded with seed + b, step for step, bit for bit,
without a shield and under each one."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lagav_env
from lagav_env.batch import INFO_KEYS, SwarmBatch
from lagav_env.scenarios import PRESETS
from lagav_env.shield import CertificateWarning

CASES = {
    "circle": {"N": 6},
    "random noisy": {"scenario": "random", "N": 9, "obs_noise": 0.2, "obs_dropout": 0.3},
    "crossing newton": {"scenario": "crossing", "N": 4, "action_mode": "newton", "max_cycles": 6},
    "sphere3d": {"scenario": "sphere3d", "N": 6, "substeps": 3},
    "formation (moving goals)": {"scenario": "formation", "N": 4, "max_cycles": 5},
    "paper12 collisions end it": {
        "scenario": "paper12",
        "terminate_on_collision": True,
        "reward_weights": {"time": 1.0},
    },
    "setpoint shield": {
        "N": 6,
        "shield": "setpoint",
        "max_cycles": 9,
        "reward_weights": {"store": 3.0, "energy": 2.0},
    },
    "tank shield, the training task": {
        "N": 8,
        "jitter": 1.0,
        "mass": 1.0,
        "mu": 500.0,
        "kappa": 2.0,
        "shield": "tank",
        "max_cycles": 9,
        "reward_weights": {"time": 1.0, "store": 5.0, "energy": 10.0},
    },
    "additive shield, noisy": {"scenario": "random", "N": 7, "shield": "additive", "obs_noise": 0.1},
    "cbf shield": {"scenario": "crossing", "N": 4, "shield": "cbf", "shield_options": {"cbf_gamma": 0.01}},
    "setpoint shield, uncertified paper12": {"scenario": "paper12", "shield": "setpoint", "max_cycles": 4},
    "tank shield, sized by hand": {"N": 5, "shield": "tank", "shield_options": {"tank_size": 0.05}},
}


def agent_rows(mapping, agents):
    return np.stack([np.asarray(mapping[a]) for a in agents])


def assert_same_infos(infos, env_infos, b, agents):
    """Swarm b's info arrays are the env's per-agent infos: the same keys, the same values."""
    assert set(infos) - {"final_obs", "_final_obs"} == set(env_infos[agents[0]])
    for key in env_infos[agents[0]]:
        np.testing.assert_array_equal(infos[key][b], [env_infos[a][key] for a in agents], err_msg=key)


@pytest.mark.parametrize("case", CASES)
def test_each_swarm_is_the_pettingzoo_env_of_its_seed(case):
    options = dict(CASES[case])
    scenario = options.pop("scenario", "circle")
    B, seed = 3, 11
    with warnings.catch_warnings():  # the uncertified case warns in both shells
        warnings.simplefilter("ignore", CertificateWarning)
        run_side_by_side(scenario, options, B, seed)


def run_side_by_side(scenario, options, B, seed):
    core = SwarmBatch(scenario, num_envs=B, **options)
    envs = [lagav_env.parallel_env(scenario, **options) for _ in range(B)]
    agents = envs[0].possible_agents
    obs, infos = core.reset(seed=seed)
    for b, env in enumerate(envs):
        env_obs, env_infos = env.reset(seed=seed + b)
        np.testing.assert_array_equal(obs[b], agent_rows(env_obs, agents))
        assert_same_infos(infos, env_infos, b, agents)
    rng = np.random.default_rng(0)
    low, high = core.action_space(agents[0]).low, core.action_space(agents[0]).high
    ended = 0
    for _ in range(14):
        # actions beyond the bounds too: the norm saturation must treat them alike
        actions = rng.uniform(2 * low, 2 * high, (B, core.N, core.n))
        obs, rewards, terms, truncs, infos = core.step(actions)
        for b, env in enumerate(envs):
            step = env.step({a: actions[b, i] for i, a in enumerate(agents)})
            env_obs, env_rewards, env_terms, env_truncs, env_infos = step
            last = infos["final_obs"][b] if infos["_final_obs"][b] else obs[b]
            np.testing.assert_array_equal(last, agent_rows(env_obs, agents))
            np.testing.assert_array_equal(rewards[b], [env_rewards[a] for a in agents])
            np.testing.assert_array_equal(terms[b], [env_terms[a] for a in agents])
            np.testing.assert_array_equal(truncs[b], [env_truncs[a] for a in agents])
            assert_same_infos(infos, env_infos, b, agents)
            assert infos["_final_obs"][b] == (not env.agents)
            if not env.agents:  # the core restarted swarm b from its own generator, as reset() does
                ended += 1
                np.testing.assert_array_equal(obs[b], agent_rows(env.reset()[0], agents))
    if "max_cycles" in options or options.get("terminate_on_collision"):
        assert ended > 0, "the case was meant to cover the automatic reset"
    if "shield" in options:
        for b, env in enumerate(envs):
            assert core.certified[b] == env.certified
            assert type(core.certificate(b)) is type(env.certificate)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_runs_batched(preset):
    core = SwarmBatch(preset, num_envs=2)
    obs, _ = core.reset(seed=0)
    assert obs.shape == (2, core.N, core.layout.size) and obs.dtype == np.float32
    obs, rewards, terms, truncs, infos = core.step(np.zeros((2, core.N, core.n)))
    assert rewards.shape == terms.shape == truncs.shape == (2, core.N)
    assert all(infos[key].shape == (2, core.N) for key in INFO_KEYS)
    assert np.isfinite(obs).all() and core.single_observation_space.contains(obs[0, 0])


def test_seeds_reproduce_and_continue():
    core = SwarmBatch("random", num_envs=2, N=5)
    first, _ = core.reset(seed=[4, 9])
    again, _ = core.reset(seed=4)  # swarm 0: seed 4 again; swarm 1: seed 5
    np.testing.assert_array_equal(first[0], again[0])
    assert not np.array_equal(first[1], again[1])
    later, _ = core.reset(seed=[None, 9])  # swarm 0 continues its generator: a new layout
    assert not np.array_equal(later[0], first[0])
    np.testing.assert_array_equal(later[1], first[1])


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: SwarmBatch("circle", num_envs=0), "num_envs must"),
        (lambda: SwarmBatch("circle", num_envs=2, speed=1), "unknown option"),
        (lambda: SwarmBatch("nowhere"), "unknown scenario"),
        (lambda: SwarmBatch("circle", num_envs=2).reset(seed=[1]), "sequence of 2"),
        (lambda: SwarmBatch("circle").reset(seed=-1), "seed must"),
        (lambda: SwarmBatch("circle", shield="magic"), "unknown shield mode"),
        (lambda: SwarmBatch("circle", shield="tank", action_mode="newton"), "action_mode='unit'"),
        (lambda: SwarmBatch("circle", shield="tank", shield_options={"cbf_gamma": 1.0}), "'cbf' shield only"),
        (lambda: SwarmBatch("circle", shield="additive", strict=True), "no certificate"),
        (lambda: SwarmBatch("circle", strict=True), "need a shield mode"),
        (
            lambda: SwarmBatch("circle", shield="tank", shield_options={"sensing": {"noise": 0.1}}),
            "perfectly",
        ),
        (
            lambda: SwarmBatch("paper12", shield="setpoint", strict=True).reset(seed=0),
            "swarm 0: the certificate",
        ),
    ],
)
def test_bad_construction_and_seeds_are_refused(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_bad_actions_are_refused_and_leave_the_state_alone():
    core = SwarmBatch("circle", num_envs=2, N=4)
    with pytest.raises(RuntimeError, match="before reset"):
        core.step(np.zeros((2, 4, 2)))
    core.reset(seed=0)
    q = core.q.copy()
    bad = np.zeros((2, 4, 2))
    bad[1, 3, 0] = np.nan
    for actions, message in [
        (np.zeros((2, 4, 3)), r"shape \(2, 4, 2\)"),
        (np.zeros((4, 2)), r"shape \(2, 4, 2\)"),
        (np.full((2, 4, 2), "a"), "numeric"),
        ([[1, 2], [3]], "numeric array"),
        (bad, "agent 3 in swarm 1 must be finite"),
    ]:
        with pytest.raises(ValueError, match=message):
            core.step(actions)
    np.testing.assert_array_equal(core.q, q)
    with pytest.raises(ValueError, match="unknown agent"):
        core.action_space("agent_9")


def test_huge_actions_keep_their_direction():
    core = SwarmBatch("circle", num_envs=1, N=2)
    core.reset(seed=0)
    huge = np.zeros((1, 2, 2))
    huge[0, :, 0] = 1e300
    _, _, _, _, infos = core.step(huge)
    assert np.isfinite(core.v).all() and infos["saturated"].all()


def test_the_threaded_batch_gives_each_swarm_its_own_run():
    from lagav_env._jit import PARALLEL_MIN_SWARMS

    B = PARALLEL_MIN_SWARMS + 1  # numba's threads share these swarms out
    many = SwarmBatch("random", num_envs=B, N=5, max_cycles=3)
    ones = [SwarmBatch("random", num_envs=1, N=5, max_cycles=3) for _ in range(B)]
    obs, _ = many.reset(seed=0)
    for b, one in enumerate(ones):
        np.testing.assert_array_equal(obs[b], one.reset(seed=b)[0][0])
    rng = np.random.default_rng(0)
    for _ in range(4):  # through the automatic reset at max_cycles
        actions = rng.uniform(-1, 1, (B, 5, 2))
        obs, rewards, _, truncs, infos = many.step(actions)
        for b, one in enumerate(ones):
            one_obs, one_rewards, _, one_truncs, one_infos = one.step(actions[b : b + 1])
            np.testing.assert_array_equal(obs[b], one_obs[0])
            np.testing.assert_array_equal(rewards[b], one_rewards[0])
            np.testing.assert_array_equal(truncs[b], one_truncs[0])
            np.testing.assert_array_equal(infos["min_distance"][b], one_infos["min_distance"][0])
