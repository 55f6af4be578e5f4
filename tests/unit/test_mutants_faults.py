"""Known answers of the sensor model (lagav_env.control.faults), written to kill the mutants the
statistical tests of test_faults.py leave: every draw is a function of its documented coordinates
(so a seed reproduces the same faults in every release), the error is subtracted, a delayed
reading takes the ring's oldest entry for velocities too, and the perceived avoidance term is the
sum of eq. (11) over exactly the readings that arrive within R."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lagav_env.control.avoidance import avoidance_scale
from lagav_env.control.faults import (
    PERFECT,
    ball_sample,
    perceived_avoidance,
    read_pair,
    record,
    sensor_faults,
    uniform,
)

POSITION_STREAM, VELOCITY_STREAM, DROPOUT_STREAM = 1, 8, 0


def _ball_reference(seed, tick, i, j, stream, radius, n):
    """Box-Muller directions from streams ``stream + 2k``, ``stream + 2k + 1``, radius
    ``radius U^(1/n)`` from stream ``stream + 2n``: the documented draw, in plain Python."""
    g = [
        math.sqrt(-2.0 * math.log(1.0 - uniform(seed, tick, i, j, stream + 2 * k)))
        * math.cos(2.0 * math.pi * uniform(seed, tick, i, j, stream + 2 * k + 1))
        for k in range(n)
    ]
    norm = math.sqrt(sum(x * x for x in g))
    return np.array(g) * radius * uniform(seed, tick, i, j, stream + 2 * n) ** (1.0 / n) / norm


def _swarm():
    """Four agents in the plane (N != n, so a loop over the wrong axis shows)."""
    q = np.array([[0.0, 0.0], [3.0, 1.0], [-2.5, 4.0], [20.0, 20.0]])
    v = np.array([[1.0, 0.0], [-2.0, 0.5], [0.3, -0.7], [0.0, 1.0]])
    return q, v


def test_the_defaults_are_perfect_sensing():
    assert sensor_faults() == PERFECT


@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_ball_sample_is_the_documented_draw(n):
    out = np.empty(n)
    for tick in range(5):
        ball_sample(7, tick, 2, 1, POSITION_STREAM, 0.4, out)
        np.testing.assert_allclose(out, _ball_reference(7, tick, 2, 1, POSITION_STREAM, 0.4, n), rtol=1e-13)


def test_a_noisy_reading_subtracts_its_own_position_and_velocity_draws():
    q, v = _swarm()
    sensor = sensor_faults(noise=0.3, vel_noise=0.2, seed=11)
    history = np.empty((1, 1, 1))
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    for tick, (i, j) in enumerate([(0, 1), (2, 0), (1, 3)]):
        assert read_pair(q, v, history, history, tick, sensor, i, j, dp, dv, e)
        e_pos = _ball_reference(11, tick, i, j, POSITION_STREAM, 0.3, 2)
        e_vel = _ball_reference(11, tick, i, j, VELOCITY_STREAM, 0.2, 2)
        np.testing.assert_allclose(dp, q[i] - q[j] - e_pos, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(dv, v[i] - v[j] - e_vel, rtol=1e-13, atol=1e-15)


def test_dropout_uses_its_own_stream():
    q, v = _swarm()
    sensor = sensor_faults(dropout=0.5, noise=0.1, seed=5)
    history = np.empty((1, 1, 1))
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    for tick in range(200):
        arrives = read_pair(q, v, history, history, tick, sensor, 0, 1, dp, dv, e)
        assert arrives == (uniform(5, tick, 0, 1, DROPOUT_STREAM) >= 0.5)


def test_one_step_late_reads_the_previous_state_of_position_and_velocity():
    q, v = _swarm()
    qh, vh = np.repeat(q[None], 2, axis=0), np.repeat(v[None], 2, axis=0)
    sensor = sensor_faults(delay=1)
    dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
    record(q, v, qh, vh, 0)
    q1, v1 = q + 1.5, v - 0.25
    record(q1, v1, qh, vh, 1)
    assert read_pair(q1, v1, qh, vh, 1, sensor, 2, 1, dp, dv, e)
    np.testing.assert_array_equal(dp, q1[2] - q[1])  # own state now, the neighbour's one step back
    np.testing.assert_array_equal(dv, v1[2] - v[1])


def test_perceived_avoidance_sums_eq11_over_the_readings_within_R():
    q, v = _swarm()
    R, h = 6.0, 5.0
    sensor = sensor_faults(noise=0.5, dropout=0.3, seed=3)
    history = np.empty((1, 1, 1))
    for tick in range(6):
        expected = np.zeros_like(q)
        dp, dv, e = np.empty(2), np.empty(2), np.empty(2)
        for i in range(4):
            for j in range(4):
                if j != i and read_pair(q, v, history, history, tick, sensor, i, j, dp, dv, e):
                    d = math.sqrt(dp[0] ** 2 + dp[1] ** 2)
                    if d < R:
                        expected[i] += avoidance_scale(d, R, h) * dp
        grad_sum = np.full_like(q, 7.0)  # stale values must be cleared
        perceived_avoidance(q, v, history, history, tick, sensor, R, h, grad_sum)
        np.testing.assert_allclose(grad_sum, expected, rtol=1e-13, atol=1e-15)
        assert np.all(grad_sum[3] == 0.0)  # the far agent reads no one
    # a reading exactly R away is outside (eq. (11) vanishes there, the sum skips it)
    q2 = np.array([[0.0, 0.0], [R, 0.0]])
    grad_sum = np.empty_like(q2)
    perceived_avoidance(q2, q2 * 0, history, history, 0, PERFECT, R, h, grad_sum)
    np.testing.assert_array_equal(grad_sum, 0.0)
