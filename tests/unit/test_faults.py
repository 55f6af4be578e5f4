"""Imperfect sensing inside the kernel (lagav_env.control.faults) and its robust margin
(lagav_env.robust): the readings, the generator, the bound on W's rise, the shield options."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

import lagav_env
from lagav_env.baselines.registry import make_policy
from lagav_env.control.faults import (
    PERFECT,
    ball_sample,
    is_perfect,
    read_pair,
    record,
    sensor_faults,
    uniform,
)
from lagav_env.control.packing import nbar_valid
from lagav_env.robust import fault_premises, fault_reserve, reading_error, rise_rate, speed_bound
from lagav_env.shield import CertificateWarning, shield
from lagav_env.sim import run_steps
from lagav_env.state import MODE_TANK, Diagnostics, SwarmState, kernel_config


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        ({"noise": -0.1}, "noise must be a finite number >= 0"),
        ({"noise": math.nan}, "noise must be a finite number >= 0"),
        ({"vel_noise": math.inf}, "vel_noise must be a finite number >= 0"),
        ({"delay": 1.5}, "delay must be an integer >= 0"),
        ({"delay": -1}, "delay must be an integer >= 0"),
        ({"delay": True}, "delay must be an integer >= 0"),
        ({"dropout": 1.0}, "sensor dropout must lie in [0, 1) (a probability), got 1.0"),
        ({"seed": -3}, "sensor seed must be an integer in [0, 9223372036854775807], got -3"),
    ],
)
def test_bad_fault_bounds_are_refused(kwargs, says):
    with pytest.raises(ValueError, match=re.escape(says)):
        sensor_faults(**kwargs)


def test_generator_depends_only_on_its_coordinates_and_is_uniform():
    assert uniform(5, 7, 1, 2, 0) == uniform(5, 7, 1, 2, 0)
    draws = {uniform(5, 7, 1, 2, 0), uniform(6, 7, 1, 2, 0), uniform(5, 8, 1, 2, 0), uniform(5, 7, 2, 1, 0)}
    assert len(draws) == 4  # seed, step and the pair's order all matter
    u = np.array([uniform(11, t, 0, 1, 3) for t in range(20000)])
    assert 0.0 <= u.min() and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.var() - 1 / 12) < 0.003


_U64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15


def _splitmix64_finaliser(z: int) -> int:
    """The published splitmix64 output function (Steele, Lea, Flood 2014), on Python ints."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _U64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _U64
    return z ^ (z >> 31)


def test_generator_is_splitmix64_keyed_by_its_coordinates():
    # the first outputs of splitmix64 seeded with 0, as published with the algorithm
    reference = [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    assert [_splitmix64_finaliser(k * _GOLDEN & _U64) for k in (1, 2, 3)] == reference
    for seed, tick, i, j, stream in [(0, 0, 0, 0, 0), (5, 7, 1, 2, 0), (2**63 - 1, 10**9, 49, 3, 8)]:
        z = _splitmix64_finaliser((seed + _GOLDEN) & _U64)
        for key in (tick, i, j, stream):
            z = _splitmix64_finaliser(((z ^ key) + _GOLDEN) & _U64)
        assert uniform(seed, tick, i, j, stream) == (z >> 11) / 2.0**53


@pytest.mark.parametrize("n", [1, 2, 3])
def test_noise_is_uniform_in_its_ball(n):
    out = np.empty(n)
    radii = []
    for t in range(4000):
        ball_sample(2, t, 0, 1, 1, 0.3, out)
        radii.append(np.linalg.norm(out))
    radii = np.array(radii)
    assert radii.max() <= 0.3 * (1 + 1e-12)
    # uniform in the n-ball: P(||e|| <= s) = (s / 0.3)^n
    assert abs(np.mean(radii <= 0.15) - 0.5**n) < 0.03


def _two_agents():
    q = np.array([[0.0, 0.0], [3.0, 1.0]])
    v = np.array([[1.0, 0.0], [-2.0, 0.5]])
    return q, v


def test_perfect_reading_is_the_true_offset():
    q, v = _two_agents()
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    history = np.empty((1, 1, 1))
    assert read_pair(q, v, history, history, 0, PERFECT, 0, 1, dp, dv, e)
    np.testing.assert_array_equal(dp, q[0] - q[1])
    np.testing.assert_array_equal(dv, v[0] - v[1])


def test_delayed_reading_is_the_neighbour_k_steps_back_and_own_state_is_current():
    k = 3
    sensor = sensor_faults(delay=k)
    q0, v0 = _two_agents()
    state = SwarmState(q0.copy(), v0.copy(), q0.copy())
    state.start_sensing(k)
    past = []
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    for tick in range(8):
        record(state.q, state.v, state.qh, state.vh, tick)
        past.append(state.q.copy())
        assert read_pair(state.q, state.v, state.qh, state.vh, tick, sensor, 0, 1, dp, dv, e)
        seen = past[max(tick - k, 0)]  # before the start, the swarm reads as it started
        np.testing.assert_array_equal(dp, state.q[0] - seen[1])
        state.q += 0.1 * (tick + 1)  # any motion
        state.v += 1.0


def test_noisy_reading_errs_by_at_most_the_bound():
    sensor = sensor_faults(noise=0.25, vel_noise=0.5, seed=9)
    q, v = _two_agents()
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    history = np.empty((1, 1, 1))
    errors = []
    for tick in range(500):
        assert read_pair(q, v, history, history, tick, sensor, 0, 1, dp, dv, e)
        errors.append((np.linalg.norm(dp - (q[0] - q[1])), np.linalg.norm(dv - (v[0] - v[1]))))
    errors = np.array(errors)
    assert errors[:, 0].max() <= 0.25 * (1 + 1e-12) and errors[:, 0].max() > 0.2
    assert errors[:, 1].max() <= 0.5 * (1 + 1e-12) and errors[:, 1].max() > 0.4


@pytest.mark.parametrize("fault", [{"noise": 0.1}, {"vel_noise": 0.1}, {"delay": 1}, {"dropout": 0.2}])
def test_each_fault_alone_makes_the_sensor_imperfect(fault):
    # the kernel skips the fault code for a perfect sensor: a fault it missed would go unread
    assert is_perfect(PERFECT) and is_perfect(sensor_faults(seed=3))
    assert not is_perfect(sensor_faults(**fault))


def test_dropout_misses_a_reading_at_its_rate():
    sensor = sensor_faults(dropout=0.3, seed=4)
    q, v = _two_agents()
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    history = np.empty((1, 1, 1))
    missed = [not read_pair(q, v, history, history, t, sensor, 0, 1, dp, dv, e) for t in range(5000)]
    assert abs(np.mean(missed) - 0.3) < 0.02


def test_a_delayed_sensor_needs_its_history():
    env = lagav_env.parallel_env("circle", N=3)
    env.reset(seed=0)
    params = env.scenario.params
    state = env.scenario.initial_state()
    cfg = kernel_config(params, mode=MODE_TANK)
    with pytest.raises(ValueError, match=r"start_sensing\(sensor.delay\)"):
        run_steps(
            params, state, 0.01, 1, Diagnostics(3), cfg, u_ext=np.zeros((3, 2)), sensor=sensor_faults(delay=2)
        )


def test_robust_margin_formulas():
    env = lagav_env.parallel_env("circle", N=8)
    env.reset(seed=0)
    params = env.scenario.params
    barrier = 0.5 * (params.R + params.h) - params.r
    np.testing.assert_allclose(speed_bound(params), np.sqrt(2 * params.mubar * barrier))  # lam_lo = 1
    sensor = sensor_faults(noise=0.01, delay=2)
    eps = 0.01 + 2 * 0.01 * speed_bound(params).max()
    assert reading_error(params, sensor, 0.01) == pytest.approx(eps)
    # refill 1: sum_i vbar_i K min(2, L eps), L = max(1/(R - h), 1/(r - eps))
    K = min(nbar_valid(params.R + eps, params.r, 2), params.N - 1)
    slope = max(1 / (params.R - params.h), 1 / (params.r - eps))
    expected = float(np.sum(speed_bound(params) * K * min(2.0, slope * eps)))
    assert rise_rate(params, sensor, 0.01, 1.0) == pytest.approx(expected)
    # refill < 1: never above the refill-1 rate, and quadratic in the error for small errors
    small = [rise_rate(params, sensor_faults(noise=s), 0.01, 0.5) for s in (1e-4, 2e-4)]
    assert small[1] / small[0] == pytest.approx(4.0)
    assert rise_rate(params, sensor, 0.01, 0.5) <= rise_rate(params, sensor, 0.01, 1.0)
    assert fault_reserve(params, sensor, 0.01, 1.0, 20.0) == pytest.approx(20 * expected)
    assert rise_rate(params, PERFECT, 0.01, 1.0) == 0.0 == fault_reserve(params, PERFECT, 0.01, 1.0, 20.0)
    assert rise_rate(params, sensor_faults(dropout=0.1), 0.01, 1.0) == math.inf
    assert rise_rate(params, sensor_faults(noise=params.r), 0.01, 1.0) == math.inf
    premises = fault_premises(params, sensor_faults(noise=0.01, dropout=0.1), 0.01)
    assert premises == {
        "no sensing dropout": False,
        "reading error eps < r": True,
        "mubar valid for the neighbours read within R": True,
    }


def _episode(sensing, seed, mode="tank", steps=60, **options):
    env = shield(lagav_env.parallel_env("circle", N=8, max_cycles=steps), mode, sensing=sensing, **options)
    observations, _ = env.reset(seed=seed)
    policy = make_policy("adv-nearest", env, seed=seed)
    trajectory = []
    while env.agents:
        observations, _, _, _, infos = env.step(policy(observations))
        trajectory.append(env.env._state.q.copy())
    return env, np.array(trajectory), next(iter(infos.values()))


def test_faults_reach_the_shield_seeded_per_episode():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)
        _, perfect, _ = _episode(None, 1)
        _, noisy, _ = _episode({"noise": 0.3}, 1)
        _, again, _ = _episode({"noise": 0.3}, 1)
        _, other, _ = _episode({"noise": 0.3}, 2)
        _, late, _ = _episode({"delay": 10}, 1)
    assert not np.array_equal(perfect, noisy) and not np.array_equal(perfect, late)
    np.testing.assert_array_equal(noisy, again)  # the same seed: the same faults
    assert not np.array_equal(noisy[:, :1], other[:, :1])


@pytest.mark.parametrize(
    "sensing", [{"noise": 0.05}, {"noise": 0.5}, {"delay": 2}, {"noise": 0.1, "delay": 1}]
)
def test_measured_rise_of_w_stays_below_the_derived_bound(sensing):
    refill = 0.9
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)
        env, _, info = _episode(sensing, 3, steps=120, refill=refill)
    bound = rise_rate(env.env.scenario.params, env.sensor, 0.01, refill) * 0.01
    assert 0 < info["w_step_increase"] <= bound


def test_imperfect_sensing_is_certified_only_with_the_robust_margin():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)
        plain, _, info = _episode({"noise": 0.001}, 0, steps=20)
        robust, _, robust_info = _episode({"noise": 0.001}, 0, steps=20, robust=True, refill=0.9, margin=0.05)
        lossy, _, _ = _episode({"dropout": 0.1}, 0, steps=20, robust=True, refill=0.9)
    assert not info["certified"]
    assert plain.certificate.failed_premises == ("perfect sensing (or robust=True, with bounded faults)",)
    params = robust.env.scenario.params
    assert robust.certificate.reserve == pytest.approx(fault_reserve(params, robust.sensor, 0.01, 0.9, 2.0))
    assert robust.certificate.reserve > 0 and robust_info["certified"] and robust.certified
    assert "no sensing dropout" in lossy.certificate.failed_premises and not lossy.certified
    with pytest.raises(ValueError, match="perfect sensing"):
        _episode({"noise": 0.1}, 0, steps=5, strict=True)


@pytest.mark.parametrize(
    ("options", "says"),
    [
        ({"sensing": {"nosie": 0.1}}, r"unknown sensing option\(s\) \['nosie'\]"),
        ({"sensing": [0.1]}, "sensing must be a mapping"),
        ({"sensing": {"delay": -2}}, "delay must be an integer >= 0"),
        ({"robust": "yes"}, "robust must be True or False"),
    ],
)
def test_bad_sensing_options_are_refused(options, says):
    with pytest.raises(ValueError, match=says):
        shield(lagav_env.parallel_env("circle", N=3), "tank", **options)


@pytest.mark.parametrize("mode", ["additive", "cbf"])
def test_robust_needs_a_certificate(mode):
    with pytest.raises(ValueError, match="robust applies to the 'setpoint' and 'tank' shield only"):
        shield(lagav_env.parallel_env("circle", N=3), mode, robust=True)


def test_cbf_reads_through_the_faults():
    _, perfect, _ = _episode(None, 1, mode="cbf", steps=30)
    _, late, _ = _episode({"delay": 20}, 1, mode="cbf", steps=30)
    assert not np.array_equal(perfect, late)
