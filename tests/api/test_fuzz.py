"""API fuzzing: random sequences of valid and invalid calls on every view of the env and every shield.

Properties, for the parallel env (four presets), each shield mode, the AEC view and the Gymnasium view:

* an invalid call raises a ValueError/TypeError/RuntimeError (or Gymnasium's seed/order error)
  whose message names what was wrong, and leaves the state untouched (swarm, diagnostics, agents,
  step count, random generator);
* a valid call returns well-formed results: an observation per live agent of the space's shape and
  dtype, finite; finite rewards; one info dict per agent;
* whatever came before, ``reset(seed=s)`` and a fixed sequence of valid actions replay, bit for bit,
  the episode (observations, rewards, terminations, truncations, infos) of a fresh env.

The CI run is derandomized (the same examples every run) and takes well under a minute. A long
campaign: ``LAGAV_FUZZ_EXAMPLES=2000 LAGAV_FUZZ_STEPS=60 python -m pytest tests/api/test_fuzz.py``
(random, with Hypothesis' example database so that a failure replays).

The tests at the end are the bugs the fuzzing found, each as its minimal example (now fixed).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from typing import ClassVar

import fuzz_strategies as fs
import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    invariant,
    precondition,
    rule,
    run_state_machine_as_test,
)
from pettingzoo.utils.env_logger import EnvLogger

import lagav_env

_LONG = "LAGAV_FUZZ_EXAMPLES" in os.environ


def _settings(examples: int, steps: int = 0) -> settings:
    """CI: derandomized, no database, ``examples`` runs. Long campaign: the env vars' sizes, random."""
    return settings(
        max_examples=int(os.environ["LAGAV_FUZZ_EXAMPLES"]) if _LONG else examples,
        stateful_step_count=int(os.environ.get("LAGAV_FUZZ_STEPS", 60 if _LONG else steps or 1)),
        deadline=None,
        derandomize=not _LONG,
        database=settings.default.database if _LONG else None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
    )


pytestmark = [
    pytest.mark.filterwarnings("ignore::lagav_env.shield.CertificateWarning"),
    pytest.mark.filterwarnings("ignore:The `infos` dictionary returned by `env.reset`"),
    pytest.mark.filterwarnings("ignore:.*value is (-)?infinity"),
]

MAX_CYCLES = 6  # short episodes, so that sequences often run into the end of one
REPLAY_STEPS = 4
#: Step-info keys of the bare env; shields add their own.
STEP_INFO_KEYS = {"cost", "min_distance", "arrived", "saturated", "control_ratio", "neighbors_in_range"}
#: What a rejected seed's error is: Gymnasium's seeding raises its own ``error.Error``.
SEED_ERRORS = (ValueError, TypeError, gymnasium.error.Error)


def _parallel(preset: str, **kwargs):
    return lambda: lagav_env.parallel_env(preset, max_cycles=MAX_CYCLES, **kwargs)


def _shielded(mode: str, preset: str = "circle", **kwargs):
    return lambda: lagav_env.shield(lagav_env.parallel_env(preset, max_cycles=MAX_CYCLES, **kwargs), mode)


PARALLEL_TARGETS = {
    "circle": _parallel("circle", N=3),
    "circle-noisy": _parallel("circle", N=3, obs_noise=0.1, obs_dropout=0.3),
    "sphere3d-terminating": _parallel("sphere3d", N=3, terminate_on_collision=True),
    "random-newton": _parallel("random", N=3, action_mode="newton"),
    "shield-setpoint": _shielded("setpoint", "random", N=3),
    "shield-tank": _shielded("tank", N=3),
    "shield-tank-3d": _shielded("tank", "sphere3d", N=3),
    "shield-additive": _shielded("additive", N=3),
    "shield-cbf": _shielded("cbf", N=3, obs_noise=0.05),
}


# -- helpers ------------------------------------------------------------------------------------------


def raises(errors, pattern: str):
    """``pytest.raises`` with the message checked against ``pattern`` (a regex, searched)."""
    return pytest.raises(errors, match=pattern)


def snapshot(env) -> tuple:
    """Everything a rejected call must leave as it was, as bytes and plain values."""
    base = env.unwrapped
    s = base._state
    swarm = None if s is None else (s.q, s.v, s.qo, s.store, s.store_cap, s.t)
    diag = getattr(base, "_diag", None)
    diag = None if diag is None else (diag.diag, diag.counts, diag.ratio_max)
    shield = (
        (vars(env).get("certified"), env._infeasible_total)
        if isinstance(env, lagav_env.ShieldedEnv)
        else None
    )
    values = (tuple(base.agents), getattr(base, "num_steps", None), swarm, diag, shield)
    return repr(base.np_random.bit_generator.state), _bytes(values)


def _bytes(value):
    if isinstance(value, np.ndarray):
        return value.dtype.str, value.shape, value.tobytes()
    if isinstance(value, tuple):
        return tuple(_bytes(v) for v in value)
    return value


def check_observations(env, observations, agents) -> None:
    assert isinstance(observations, dict) and list(observations) == list(agents)
    for agent, obs in observations.items():
        space = env.observation_space(agent)
        assert isinstance(obs, np.ndarray) and obs.shape == space.shape and obs.dtype == space.dtype, agent
        assert np.isfinite(obs).all(), (agent, obs)


def check_infos(infos, agents, step: bool) -> None:
    assert isinstance(infos, dict) and set(infos) == set(agents)
    for agent, info in infos.items():
        assert isinstance(info, dict), agent
        if not step:
            continue  # reset infos: only "a dict per agent" (their keys are changing)
        assert STEP_INFO_KEYS <= set(info), (agent, sorted(info))
        for key, value in info.items():
            assert isinstance(value, (bool, int, float)) and np.isfinite(value), (agent, key, value)
        assert info["cost"] >= 0 and info["min_distance"] > 0 and info["control_ratio"] >= 0


def check_step(env, result, agents) -> None:
    observations, rewards, terminations, truncations, infos = result
    check_observations(env, observations, agents)
    check_infos(infos, agents, step=True)
    for table in (rewards, terminations, truncations):
        assert isinstance(table, dict) and list(table) == list(agents)
    assert all(isinstance(r, float) and np.isfinite(r) for r in rewards.values()), rewards
    ended = {bool(terminations[a]) or bool(truncations[a]) for a in agents}
    assert len(ended) == 1  # agents stay until the episode ends, all together
    assert env.agents == ([] if ended == {True} else list(agents))


def fixed_actions(env, seed: int | None) -> list[dict[str, np.ndarray]]:
    """The replay's actions: a deterministic function of the seed, some outside the action box."""
    rng = np.random.default_rng(0 if seed is None else seed % 2**32)
    return [
        {
            a: (rng.uniform(-1.3, 1.3, env.action_space(a).shape) * env.action_space(a).high)
            for a in env.agents
        }
        for _ in range(REPLAY_STEPS)
    ]


def parallel_episode(env, seed: int) -> list:
    """``reset(seed)`` and the fixed actions until the episode ends: every result, as returned."""
    record = [env.reset(seed=seed)]
    for actions in fixed_actions(env, seed):
        if not env.agents:
            break
        record.append(env.step({a: actions[a] for a in env.agents}))
    return record


def assert_identical(got, want, where: str = "") -> None:
    """Equal structure, equal plain values and bit-identical arrays (dtype and shape included)."""
    assert type(got) is type(want), (where, type(got), type(want))
    if isinstance(got, np.ndarray):
        assert got.dtype == want.dtype and got.shape == want.shape and got.tobytes() == want.tobytes(), where
    elif isinstance(got, dict):
        assert list(got) == list(want), (where, list(got), list(want))
        for key in got:
            assert_identical(got[key], want[key], f"{where}[{key!r}]")
    elif isinstance(got, (tuple, list)):
        assert len(got) == len(want), (where, len(got), len(want))
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_identical(g, w, f"{where}[{i}]")
    else:
        assert got == want, (where, got, want)


#: Replay seeds: a few small ones (their fresh-env episodes are cached) and a huge one.
replay_seeds = st.sampled_from([0, 1, 7, 2**200 + 3])


# -- the parallel env and the shields ----------------------------------------------------------------


class ParallelMachine(RuleBasedStateMachine):
    """One env, driven through any sequence of valid and invalid calls; ``make`` builds it."""

    make: ClassVar = None  # the target's factory, set by test_parallel_env_and_shields
    references: ClassVar[dict] = {}  # seed -> a fresh env's episode (one dict per target)

    def __init__(self):
        super().__init__()
        self.env = self.make()
        self.n = self.env.unwrapped.n
        self.started = False  # a reset has succeeded
        self.live = False  # the episode has agents

    # -- resets

    @rule(seed=fs.valid_seeds)
    def reset(self, seed):
        observations, infos = self.env.reset(seed=seed)
        check_observations(self.env, observations, self.env.possible_agents)
        check_infos(infos, self.env.possible_agents, step=False)
        self.started = self.live = True

    @rule(seed=fs.invalid_seeds)
    def reset_with_a_bad_seed(self, seed):
        before = snapshot(self.env)
        with raises(SEED_ERRORS, r"(?i)seed"):
            self.env.reset(seed=seed)
        assert snapshot(self.env) == before

    @rule(seed=replay_seeds, options=fs.reset_options)
    def reset_with_options(self, seed, options):
        """Options that are not a mapping are rejected by name; a mapping changes nothing."""
        before = snapshot(self.env)
        try:
            result = self.env.reset(seed=seed, options=options)
        except (ValueError, TypeError) as err:
            assert "options" in str(err)
            assert snapshot(self.env) == before
            return
        assert_identical(result, self.reference(seed)[0], "reset")
        self.started = self.live = True

    # -- steps

    @rule(data=st.data())
    def step(self, data):
        agents = list(self.env.agents)
        actions = {a: data.draw(fs.valid_action(self.n), label=a) for a in agents}
        if not self.live:
            self.expect_phase_error(actions or {a: np.zeros(self.n) for a in self.env.possible_agents})
            return
        check_step(self.env, self.env.step(actions), agents)
        self.live = bool(self.env.agents)

    @rule(data=st.data())
    def step_with_a_bad_action(self, data):
        agents = list(self.env.agents or self.env.possible_agents)
        actions = {a: data.draw(fs.valid_action(self.n)) for a in agents}
        victim = data.draw(st.sampled_from(agents), label="victim")
        actions[victim], message = data.draw(fs.invalid_action(self.n), label="bad action")
        self.expect_rejection(actions, rf"action of {victim} {message}")

    @rule(data=st.data())
    def step_with_wrong_agents(self, data):
        agents = list(self.env.agents or self.env.possible_agents)
        actions = {a: np.zeros(self.n) for a in agents}
        dropped = data.draw(st.lists(st.sampled_from(agents), unique=True, max_size=len(agents)))
        for agent in dropped:
            del actions[agent]
        extra = data.draw(st.lists(fs.junk_keys, unique=True, max_size=3, min_size=0 if dropped else 1))
        for key in extra:
            actions[key] = np.zeros(self.n)
        self.expect_rejection(actions, r"actions must name exactly the live agents; missing \[.*\], unknown")

    @rule(actions=fs.non_mappings)
    def step_with_a_non_mapping(self, actions):
        self.expect_rejection(actions, r"actions must be a mapping from agent name to action, got")

    def expect_rejection(self, actions, pattern: str) -> None:
        if not self.live:
            self.expect_phase_error(actions)
            return
        before = snapshot(self.env)
        with raises(ValueError, pattern):
            self.env.step(actions)
        assert snapshot(self.env) == before

    def expect_phase_error(self, actions) -> None:
        """Before any reset, or after the episode ended, every step is refused, whatever its actions."""
        before = snapshot(self.env)
        pattern = r"called on a finished episode" if self.started else r"step\(\) called before reset\(\)"
        with raises(RuntimeError, pattern + r"; call reset\(\) first"):
            self.env.step(actions)
        assert snapshot(self.env) == before

    # -- the rest of the API

    @rule()
    def state(self):
        if not self.started:
            with raises(RuntimeError, r"state\(\) called before reset\(\)"):
                self.env.state()
            return
        s = self.env.state()
        space = self.env.unwrapped.state_space
        assert s.shape == space.shape and s.dtype == space.dtype and np.isfinite(s).all()

    @rule()
    def render_without_a_render_mode(self):
        before = snapshot(self.env)
        with pytest.warns(UserWarning, match=r"render\(\) called without a render_mode"):
            assert self.env.render() is None
        assert snapshot(self.env) == before

    @rule()
    def close(self):
        before = snapshot(self.env)
        self.env.close()
        assert snapshot(self.env) == before

    @rule(agent=fs.junk_keys)
    def spaces_of_an_unknown_agent(self, agent):
        calls = [self.env.observation_space, self.env.action_space]
        calls += [self.env.observation_layout] if agent is not None else []  # None: any agent's layout
        for space in calls:
            with raises(ValueError, rf"unknown agent {re.escape(repr(agent))}; agents are \['agent_0'"):
                space(agent)

    @rule(data=st.data())
    def spaces_of_a_known_agent(self, data):
        agent = data.draw(st.sampled_from(self.env.possible_agents))
        assert self.env.action_space(agent).shape == (self.n,)
        size = self.env.observation_space(agent).shape
        assert size == (max(s.stop for s in self.env.observation_layout(agent).values()),)

    # -- the replay

    @rule(seed=replay_seeds)
    def replay(self, seed):
        """After anything at all, a seeded episode is a fresh env's, bit for bit."""
        assert_identical(parallel_episode(self.env, seed), self.reference(seed))
        self.started, self.live = True, bool(self.env.agents)

    def reference(self, seed: int) -> list:
        if seed not in self.references:
            self.references[seed] = parallel_episode(self.make(), seed)
        return self.references[seed]

    @invariant()
    def agents_follow_the_phase(self):
        assert self.env.agents == (list(self.env.possible_agents) if self.live else [])


@pytest.mark.parametrize("target", sorted(PARALLEL_TARGETS))
def test_parallel_env_and_shields(target):
    machine = type(
        f"Fuzz_{target}",
        (ParallelMachine,),
        {"make": staticmethod(PARALLEL_TARGETS[target]), "references": {}},
    )
    run_state_machine_as_test(machine, settings=_settings(examples=10, steps=25))


@pytest.mark.parametrize("target", sorted(PARALLEL_TARGETS))
@given(direction=fs.in_box(3), magnitude=st.floats(1.0, fs.EXTREME), seed=st.integers(0, 3))
@_settings(examples=8)
def test_saturation_keeps_the_direction(target, direction, magnitude, seed):
    """An action beyond the unit ball acts like its direction: ``k a`` and ``a / ||a||`` agree for k >= 1."""
    env = PARALLEL_TARGETS[target]()
    scale = env.action_space("agent_0").high[0]
    d = direction[: env.unwrapped.n].astype(float)
    assume(np.linalg.norm(d) > 0.1)
    d = d / np.linalg.norm(d)
    results = []
    for a in (d * scale, d * scale * magnitude):
        env.reset(seed=seed)
        results.append(env.step({agent: a for agent in env.agents}))
    for agent in env.possible_agents:
        np.testing.assert_allclose(results[1][0][agent], results[0][0][agent], rtol=1e-5, atol=1e-5)


@contextlib.contextmanager
def logged_warnings():
    """The messages PettingZoo's ``EnvLogger`` logs (it warns through ``logging``, not ``warnings``)."""
    messages: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda record: messages.append(record.getMessage())
    logger = EnvLogger.get_logger()
    logger.addHandler(handler)
    try:
        yield messages
    finally:
        logger.removeHandler(handler)


# -- the AEC view ---------------------------------------------------------------------------------------


AEC_ENV = dict(scenario="circle", N=3, max_cycles=3)


def aec_episode(aec, seed: int) -> list:
    """``reset(seed)`` then the fixed actions, agent by agent, done agents stepping with None."""
    aec.reset(seed=seed)
    cycles = fixed_actions(aec.unwrapped, seed)
    record, count = [], 0
    while aec.agents and count < REPLAY_STEPS * len(aec.possible_agents):
        agent = aec.agent_selection
        record.append((agent, aec.last()))
        done = aec.terminations[agent] or aec.truncations[agent]
        aec.step(None if done else cycles[count // len(aec.possible_agents)][agent])
        count += 1
    return record


class AECMachine(RuleBasedStateMachine):
    """The AEC view: actions are buffered and the swarm steps on each cycle's last agent."""

    references: ClassVar[dict] = {}

    def __init__(self):
        super().__init__()
        self.aec = lagav_env.env(**AEC_ENV)
        self.started = False
        self.bad = set()  # agents whose buffered action the cycle's end must reject

    def last_agent(self) -> bool:
        return self.aec.agent_selection == self.aec.agents[-1]

    def done(self) -> bool:
        agent = self.aec.agent_selection
        return self.aec.terminations[agent] or self.aec.truncations[agent]

    @rule(seed=fs.valid_seeds)
    def reset(self, seed):
        self.aec.reset(seed=seed)
        self.started, self.bad = True, set()
        self.check_last()

    @precondition(
        lambda self: self.started
    )  # before the first reset: test_aec_survives_a_rejected_first_reset
    @rule(seed=fs.invalid_seeds)
    def reset_with_a_bad_seed(self, seed):
        before = snapshot(self.aec)
        with raises(SEED_ERRORS, r"(?i)seed"):
            self.aec.reset(seed=seed)
        assert snapshot(self.aec) == before

    @rule(data=st.data(), valid=st.booleans())
    def step(self, data, valid):
        if not self.started:
            with raises((AssertionError, RuntimeError), r"reset\(\) needs to be called before step"):
                self.aec.step(np.zeros(2))
            return
        if not self.aec.agents:  # PettingZoo's convention: a logged warning, and nothing happens
            before = snapshot(self.aec)
            with logged_warnings() as messages:
                self.aec.step(None)
            assert any("step() called after all agents are terminated" in m for m in messages), messages
            assert snapshot(self.aec) == before
            return
        agent = self.aec.agent_selection
        if self.done():
            self.aec.step(None)
            self.check_last()
            return
        action = data.draw(fs.valid_action(2)) if valid else data.draw(fs.invalid_action(2))[0]
        (self.bad.discard if valid else self.bad.add)(agent)
        if self.last_agent() and self.bad:
            before = snapshot(self.aec)
            with raises(ValueError, r"action of agent_\d must (be|have)"):
                self.aec.step(action)
            assert snapshot(self.aec) == before and self.aec.agent_selection == agent
            return
        self.aec.step(action)
        self.check_last()

    @rule()
    def state(self):
        if not self.started:
            with raises(
                (AssertionError, RuntimeError), r"reset\(\) needs to be called before state|before reset"
            ):
                self.aec.state()
            return
        assert np.isfinite(self.aec.state()).all()

    @rule(seed=replay_seeds)
    def replay(self, seed):
        if seed not in self.references:
            self.references[seed] = aec_episode(lagav_env.env(**AEC_ENV), seed)
        assert_identical(aec_episode(self.aec, seed), self.references[seed])
        self.started, self.bad = True, set()

    def check_last(self) -> None:
        if not self.aec.agents:
            return
        agent = self.aec.agent_selection
        obs, reward, terminated, truncated, info = self.aec.last()
        check_observations(self.aec, {agent: obs}, [agent])
        assert np.isfinite(reward) and isinstance(info, dict)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)


def test_aec_view():
    run_state_machine_as_test(AECMachine, settings=_settings(examples=10, steps=30))


# -- the Gymnasium view ---------------------------------------------------------------------------------


def gym_episode(genv, seed: int) -> list:
    par = genv.unwrapped.par
    record = [genv.reset(seed=seed)]
    for actions in fixed_actions(par, seed):
        if not par.agents:
            break
        record.append(genv.step(np.concatenate([actions[a] for a in par.possible_agents]).astype(np.float32)))
    return record


def make_gym():
    return gymnasium.make(lagav_env.env_id("circle"), N=3, max_cycles=MAX_CYCLES)


class GymMachine(RuleBasedStateMachine):
    """The centralized Gymnasium view, as ``gymnasium.make`` returns it (with its checker wrappers)."""

    references: ClassVar[dict] = {}

    def __init__(self):
        super().__init__()
        self.genv = make_gym()
        self.size = self.genv.action_space.shape[0]
        self.started = self.live = False

    @rule(seed=fs.valid_seeds)
    def reset(self, seed):
        obs, info = self.genv.reset(seed=seed)
        assert obs.shape == self.genv.observation_space.shape and obs.dtype == np.float32
        assert np.isfinite(obs).all() and isinstance(info, dict)
        self.started = self.live = True

    @precondition(
        lambda self: self.started
    )  # before the first reset: test_gym_survives_a_rejected_first_reset
    @rule(seed=fs.invalid_seeds)
    def reset_with_a_bad_seed(self, seed):
        before = snapshot(self.genv.unwrapped.par)
        with raises(SEED_ERRORS, r"(?i)seed"):
            self.genv.reset(seed=seed)
        assert snapshot(self.genv.unwrapped.par) == before

    @rule(data=st.data())
    def step(self, data):
        action = data.draw(fs.valid_action(self.size))
        if not self.phase_ok(action):
            return
        obs, reward, terminated, truncated, info = self.genv.step(action)
        assert obs.shape == self.genv.observation_space.shape and np.isfinite(obs).all()
        assert isinstance(reward, float) and np.isfinite(reward) and isinstance(info["cost"], int)
        assert not (terminated and truncated)
        self.live = not (terminated or truncated)

    @rule(data=st.data())
    def step_with_a_bad_action(self, data):
        action, message = data.draw(fs.invalid_action(self.size))
        if not self.phase_ok(action):
            return
        before = snapshot(self.genv.unwrapped.par)
        shape = np.asarray(action, dtype=object).shape  # the view checks the shape first, then the env
        with raises(
            ValueError, rf"action must have shape \({self.size},\)" if shape != (self.size,) else message
        ):
            self.genv.step(action)
        assert snapshot(self.genv.unwrapped.par) == before

    def phase_ok(self, action) -> bool:
        """Check the refusal of a step before reset or after the end; True if the step may run."""
        if not self.started:
            with raises(
                gymnasium.error.ResetNeeded, r"Cannot call env.step\(\) before calling env.reset\(\)"
            ):
                self.genv.step(action)
        elif not self.live:
            with raises(RuntimeError, r"step\(\) called on a finished episode; call reset\(\) first"):
                self.genv.step(np.zeros(self.size))
        return self.started and self.live

    @rule(seed=replay_seeds)
    def replay(self, seed):
        if seed not in self.references:
            self.references[seed] = gym_episode(make_gym(), seed)
        assert_identical(gym_episode(self.genv, seed), self.references[seed])
        self.started, self.live = True, bool(self.genv.unwrapped.par.agents)


def test_gymnasium_view():
    run_state_machine_as_test(GymMachine, settings=_settings(examples=10, steps=25))


# -- bugs the fuzzing found: their minimal examples -------------------------------------------

SATURATION_TARGETS = ["circle", "shield-setpoint", "shield-tank", "shield-additive", "shield-cbf"]


# Was: ||a||^2 overflows past ~1e154 (|a| mu past ~1e151 in the kernel): the action's direction is
# lost and the force is zero (setpoint: the waypoint is q)
@pytest.mark.parametrize("target", SATURATION_TARGETS)
def test_a_huge_finite_action_keeps_its_direction(target):
    env = PARALLEL_TARGETS[target]()
    observations = []
    for a in ([1.0, 0.0], [1e200, 0.0]):
        env.reset(seed=0)
        observations.append(env.step({agent: np.array(a) for agent in env.agents})[0]["agent_0"])
    np.testing.assert_allclose(observations[1], observations[0], rtol=1e-5, atol=1e-5)


# Was: a finite action whose force a * mu overflows to inf reaches the kernel: FloatingPointError
# after the state turned NaN, and the episode goes on with it
def test_an_overflowing_action_is_rejected_before_it_touches_the_state():
    env = lagav_env.parallel_env("circle", N=3)
    env.reset(seed=0)
    before = snapshot(env)
    actions = {"agent_0": np.array([1e307, 0.0]), "agent_1": np.zeros(2), "agent_2": np.zeros(2)}
    try:
        check_step(env, env.step(actions), env.possible_agents)  # saturated to mu along +x: also fine
    except ValueError as err:
        assert "agent_0" in str(err) and snapshot(env) == before


# Was: an unhashable agent name raises TypeError('unhashable type: list'), which does not say that an
# agent name was wrong
@pytest.mark.parametrize("call", ["observation_space", "action_space", "observation_layout"])
def test_an_unhashable_agent_name_is_named(call):
    env = lagav_env.parallel_env("circle", N=3)
    with raises((ValueError, TypeError), r"unknown agent \['agent_0'\]"):
        getattr(env, call)(["agent_0"])


# Was: np.asarray of a ragged action raises numpy's own ValueError ('inhomogeneous shape'), which does
# not name the agent
def test_a_ragged_action_names_its_agent():
    env = lagav_env.parallel_env("circle", N=3)
    env.reset(seed=0)
    with raises(ValueError, r"action of agent_1 must"):
        env.step({"agent_0": np.zeros(2), "agent_1": [[1.0], [1.0, 2.0]], "agent_2": np.zeros(2)})


# Was: reset ignored options silently: options='x' was accepted, and options={'N': 5} looked like
# an override. PettingZoo's own checker passes unknown keys, so a mapping is accepted.
def test_reset_options_must_be_a_mapping_and_misplaced_overrides_warn():
    env = lagav_env.parallel_env("circle", N=3)
    with raises(ValueError, r"options must be a mapping or None"):
        env.reset(seed=0, options="x")
    with pytest.warns(UserWarning, match=r"reset\(\) ignores options \['N'\]"):
        env.reset(seed=0, options={"N": 5})
    assert env.N == 3


# Was: before the first reset a shield's num_steps and certified raise
# AttributeError("'LagavParallelEnv' object has no attribute ...") from the wrapped env
@pytest.mark.parametrize("name", ["num_steps", "certified"])
def test_shield_counters_exist_before_reset(name):
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=3), "tank")
    assert getattr(env, name) in (0, False)


# Was: PettingZoo's parallel_to_aec deletes the done agent's buffered action before its bare `assert
# action is None`: AssertionError('') and then a KeyError on step(None)
def test_aec_a_done_agent_given_an_action_is_a_clear_error():
    aec = lagav_env.env("circle", N=2, max_cycles=1)
    aec.reset(seed=0)
    aec.step(np.zeros(2))
    aec.step(np.zeros(2))  # truncated: each agent must now step with None
    with raises((ValueError, RuntimeError), r"agent_0"):
        aec.step(np.zeros(2))
    aec.step(None)
    aec.step(None)
    assert aec.agents == []


# Was: PettingZoo's OrderEnforcingWrapper marks the env reset before calling reset: after a rejected
# first reset, step raises AttributeError('... no attribute agents')
def test_aec_survives_a_rejected_first_reset():
    aec = lagav_env.env("circle", N=3)
    with raises(SEED_ERRORS, r"(?i)seed"):
        aec.reset(seed=-1)
    with raises((AssertionError, RuntimeError), r"reset"):
        aec.step(np.zeros(2))


# Was: Gymnasium's PassiveEnvChecker marks reset checked before calling it: after a rejected first
# reset every step raises TypeError('cannot unpack non-iterable NoneType')
def test_gym_survives_a_rejected_first_reset():
    genv = make_gym()
    with raises(SEED_ERRORS, r"(?i)seed"):
        genv.reset(seed=-1)
    genv.reset(seed=0)
    genv.step(np.zeros(6, dtype=np.float32))
