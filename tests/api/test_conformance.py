"""PettingZoo and Gymnasium conformance of every preset and every registered id.

Every PettingZoo checker (``parallel_api_test``, ``api_test``, ``render_test``, ``max_cycles_test``,
``state_test``) runs on every preset of :data:`lagav_env.scenarios.PRESETS` with the preset's name
passed through to the constructor; Gymnasium's ``check_env`` runs on every ``lagav/<Name>-v0`` id.
"""

from __future__ import annotations

import functools
import gc
import json
import subprocess
import sys
import types
import weakref

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test, state_test

import lagav_env
from lagav_env.scenarios import PRESETS
from lagav_env.wrappers import CentralizedEnv

PRESET_NAMES = sorted(PRESETS)
IDS = [lagav_env.env_id(name) for name in PRESET_NAMES]

pytestmark = pytest.mark.usefixtures("benign_warnings_ignored")
#: PettingZoo has a registry from 1.27 on; older releases admitted by pyproject.toml lack it.
needs_pz_registry = pytest.mark.skipif(
    not hasattr(pettingzoo, "register"), reason=f"PettingZoo {pettingzoo.__version__} has no registry"
)


# -- PettingZoo's checkers ------------------------------------------------------------------------


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_parallel_api_test(preset):
    env = lagav_env.parallel_env(preset)
    assert env.scenario.name == preset
    parallel_api_test(env, num_cycles=60)


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_aec_api_test(preset):
    env = lagav_env.env(preset)
    assert env.unwrapped.scenario.name == preset
    api_test(env, num_cycles=15)


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_render_test(preset, headless):
    """PettingZoo 1.27's ``render_test(env_fn)`` calls ``env_fn(render_mode=mode)`` for every mode of
    ``metadata["render_modes"]`` ("human" and "rgb_array") on the AEC env; headless, "human" must
    return None (it warns once), "rgb_array" an (H, W, 3) uint8 frame, checked again below."""
    frames = []

    def non_black(frame):
        frames.append(frame)
        return frame.max() > 0

    render_test(functools.partial(lagav_env.env, preset), custom_tests={"rgb_array": non_black})
    assert len(frames) == 5


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_max_cycles_test(preset):
    mod = types.SimpleNamespace(
        parallel_env=functools.partial(lagav_env.parallel_env, preset),
        env=functools.partial(lagav_env.env, preset),
    )
    assert mod.parallel_env(max_cycles=4).scenario.name == preset
    max_cycles_test(mod)


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_state_test(preset):
    """``state_test(env, parallel_env, num_cycles)``: the AEC env and the parallel env."""
    state_test(lagav_env.env(preset), lagav_env.parallel_env(preset), num_cycles=10)


@pytest.mark.parametrize("preset", ["circle", "formation", "sphere3d"])
def test_state_is_positions_velocities_goals(preset):
    env = lagav_env.parallel_env(preset)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(3):
        env.step({a: rng.uniform(-1, 1, env.n) for a in env.agents})
    state = env.state()
    assert state.dtype == np.float32 and state.shape == env.state_space.shape
    assert env.state_space.contains(state)
    s = env._state
    expected = np.concatenate([s.q.ravel(), s.v.ravel(), env.scenario.goal(s.t).ravel()])
    np.testing.assert_array_equal(state, expected.astype(np.float32))


# -- spaces ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_spaces_are_cached_and_observations_float32_in_space(preset):
    env = lagav_env.parallel_env(preset)
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == set(env.possible_agents) == set(env.agents)
    rng = np.random.default_rng(0)
    for step in range(20):
        for agent in env.possible_agents:
            assert env.observation_space(agent) is env.observation_space(agent)
            assert env.action_space(agent) is env.action_space(agent)
            o = obs[agent]
            assert isinstance(o, np.ndarray) and o.dtype == np.float32
            assert o.shape == env.observation_space(agent).shape
            assert env.observation_space(agent).contains(o), (step, agent)
        actions = {a: rng.uniform(-1.5, 1.5, env.n).astype(np.float32) for a in env.agents}
        obs, *_ = env.step(actions)


@pytest.mark.parametrize("action_mode", ["unit", "newton"])
def test_action_space_bounds(action_mode):
    env = lagav_env.parallel_env("circle", N=3, mu=[5.0, 10.0, 20.0], action_mode=action_mode)
    for i, agent in enumerate(env.possible_agents):
        space = env.action_space(agent)
        assert isinstance(space, gymnasium.spaces.Box) and space.dtype == np.float32
        assert space.shape == (2,)
        bound = 1.0 if action_mode == "unit" else env.mu[i]
        np.testing.assert_array_equal(space.high, np.float32(bound))
        np.testing.assert_array_equal(space.low, np.float32(-bound))


def test_space_lookups_do_not_keep_the_env_alive():
    """The per-agent space objects are cached, but the cache must not outlive the env: a
    class-level ``functools.cache`` holds every env that ever answered ``observation_space``
    (with its scenario, state and renderer) for the life of the process."""
    env = lagav_env.parallel_env("circle", N=3)
    for agent in env.possible_agents:
        env.observation_space(agent)
        env.action_space(agent)
    ref = weakref.ref(env)
    del env, agent
    gc.collect()
    assert ref() is None, "the env is still referenced after del + gc.collect()"


def test_unknown_agent_in_space_lookup_is_a_value_error():
    env = lagav_env.parallel_env("circle", N=3)
    for lookup in (env.observation_space, env.action_space, env.observation_layout):
        with pytest.raises(ValueError, match=r"unknown agent 'agent_3'"):
            lookup("agent_3")


# -- Gymnasium's checker --------------------------------------------------------------------------


def test_every_preset_is_registered():
    assert IDS == sorted(set(IDS))
    for id_ in IDS:
        assert id_.startswith("lagav/") and id_.endswith("-v0")
        assert id_ in gymnasium.registry


@needs_pz_registry
def test_every_preset_is_in_pettingzoos_registries():
    for id_ in IDS:
        assert id_ in pettingzoo.parallel_registry
        assert id_ in pettingzoo.aec_registry


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_unwrapped(env_id):
    env = gymnasium.make(env_id).unwrapped
    assert isinstance(env, CentralizedEnv)
    check_env(env)


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_wrapped_with_rendering(env_id, headless):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    # the environment truncates itself at its own max_cycles (no TimeLimit that could disagree)
    assert env.spec.max_episode_steps is None
    assert env.unwrapped.par.max_cycles == PRESETS[env.unwrapped.par.scenario.name].env_defaults["max_cycles"]
    check_env(env)
    check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_view_matches_parallel_env(env_id):
    """The centralized view is the parallel env's joint observation, summed reward and cost."""
    genv = gymnasium.make(env_id).unwrapped
    preset = genv.par.scenario.name
    par = lagav_env.parallel_env(preset)
    gobs, ginfo = genv.reset(seed=4)
    pobs, _ = par.reset(seed=4)
    np.testing.assert_array_equal(gobs, np.concatenate([pobs[a] for a in par.possible_agents]))
    assert genv.observation_space.contains(gobs)
    rng = np.random.default_rng(4)
    for _ in range(5):
        action = rng.uniform(-1, 1, genv.action_space.shape).astype(np.float32)
        gobs, grew, gterm, gtrunc, ginfo = genv.step(action)
        split = {a: action[i * par.n : (i + 1) * par.n] for i, a in enumerate(par.possible_agents)}
        pobs, prew, pterm, ptrunc, pinfo = par.step(split)
        np.testing.assert_array_equal(gobs, np.concatenate([pobs[a] for a in par.possible_agents]))
        assert grew == pytest.approx(sum(prew.values()))
        assert ginfo["cost"] == sum(i["cost"] for i in pinfo.values())
        assert ginfo["agents"] == pinfo
        assert (gterm, gtrunc) == (any(pterm.values()), any(ptrunc.values()))


# -- registries in a fresh interpreter ------------------------------------------------------------

_FRESH = """
import json, sys
import numpy as np
import lagav_env
import gymnasium, pettingzoo
kind = sys.argv[1]
out = {}
for name in sorted(lagav_env.scenarios.PRESETS):
    id_ = lagav_env.env_id(name)
    if kind == "gymnasium":
        env = gymnasium.make(id_)
        obs, info = env.reset(seed=0)
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        out[id_] = [type(env.unwrapped).__name__, env.unwrapped.par.scenario.name,
                    env.unwrapped.par.max_cycles, obs.shape[0], bool(term or trunc)]
    else:
        env = pettingzoo.make(kind, id_)
        env.reset(seed=0)
        if kind == "parallel":
            env.step({a: env.action_space(a).sample() for a in env.agents})
        else:
            for agent in env.agent_iter(len(env.possible_agents)):
                env.step(env.action_space(agent).sample())
        base = env.unwrapped
        out[id_] = [type(base).__name__, base.scenario.name, base.max_cycles, len(base.possible_agents),
                    isinstance(env, pettingzoo.AECEnv if kind == "aec" else pettingzoo.ParallelEnv)]
print(json.dumps(out))
"""


@pytest.mark.parametrize(
    "kind", [pytest.param("parallel", marks=needs_pz_registry), pytest.param("aec", marks=needs_pz_registry),
             "gymnasium"]
)  # fmt: skip
def test_make_works_right_after_import_in_a_fresh_interpreter(kind):
    proc = subprocess.run(
        [sys.executable, "-c", _FRESH, kind], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    made = json.loads(proc.stdout.strip().splitlines()[-1])
    assert sorted(made) == sorted(IDS)
    for name in PRESET_NAMES:
        cls, scenario, max_cycles, size, flag = made[lagav_env.env_id(name)]
        assert scenario == name
        assert max_cycles == PRESETS[name].env_defaults["max_cycles"]
        if kind == "gymnasium":
            assert cls == "CentralizedEnv"
            assert flag is False  # one step does not end the episode
        else:
            assert cls == "LagavParallelEnv"
            assert size == lagav_env.parallel_env(name).N
            assert flag is True


def test_gymnasium_max_cycles_override_is_the_episode_length():
    env = gymnasium.make(lagav_env.env_id("circle"), max_cycles=7)
    env.reset(seed=0)
    for step in range(1, 8):
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert truncated == (step == 7) and not terminated


@needs_pz_registry
def test_make_passes_overrides_and_max_cycles():
    par = pettingzoo.make("parallel", lagav_env.env_id("random"), N=5, max_cycles=7)
    assert (par.N, par.max_cycles) == (5, 7)
    aec = pettingzoo.make("aec", lagav_env.env_id("circle"), N=4, max_cycles=3)
    assert (aec.unwrapped.N, aec.unwrapped.max_cycles) == (4, 3)
    genv = gymnasium.make(lagav_env.env_id("crossing"), N=4)
    assert genv.unwrapped.par.N == 4
    assert genv.observation_space.shape == (4 * genv.unwrapped.par.layout.size,)
