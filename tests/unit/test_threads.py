"""One swarm's agents on several threads: the same bits as on one, in every kernel mode."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lagav_env
from lagav_env.control.faults import PERFECT
from lagav_env.control.law import avoidance_sum_cells, avoidance_sum_threaded
from lagav_env.neighbors import build_grid
from lagav_env.sim import advance, agent_threads
from lagav_env.state import (
    MAX_CLOSE,
    MODE_ADDITIVE,
    MODE_CBF,
    MODE_FORCE,
    MODE_LAW,
    MODE_TANK,
    Diagnostics,
    kernel_config,
)

R, H, RMIN = 6.0, 4.0, 2.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), N=st.integers(2, 200), n=st.sampled_from([2, 3]), far=st.booleans(),
       threads=st.integers(2, 5))  # fmt: skip
def test_the_threaded_pair_sum_is_the_serial_one_bitwise(seed, N, n, far, threads):
    """Forces, nearest, close counts and the pair sum: identical bits for any number of threads,
    in swarms dense enough for many pairs within R."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.5, 0.5, (N, n)) * R * N ** (1.0 / n)
    q[: N // 10] *= 1e4  # far-out agents: the box of cells is capped, the hashed grid keeps cells of R
    out = []
    for fn, extra in ((avoidance_sum_cells, ()), (avoidance_sum_threaded, (threads,))):
        grad, nearest, close = np.full((N, n), np.nan), np.full(N, np.nan), np.full(N, -1, dtype=np.int64)
        pair_sum = fn(q, R, H, RMIN, grad, nearest, close, build_grid(q, R, not far), far, *extra)
        out.append((pair_sum, grad, nearest, close))
    assert out[0][0] == out[1][0]
    for a, b in zip(out[0][1:], out[1][1:], strict=True):
        np.testing.assert_array_equal(a, b)


def _run(params, cfg, state, goal, u_ext, threads):
    """``advance`` of 40 steps of 0.01 s from a copy of ``state`` on ``threads`` threads."""
    s, d = state.copy(), Diagnostics(params.N)
    zeros = np.zeros_like(s.q)
    advance(
        s.q, s.v, s.qo, s.store, goal, zeros, u_ext, 0.0, 0.01, 40, params.kernel, cfg, s.store_cap, d.diag,
        d.counts, d.window, PERFECT, s.qh, s.vh, s.clock, threads,
    )  # fmt: skip
    return s, d


@pytest.mark.parametrize(
    ("shield", "mode", "speed"),
    [
        ("setpoint", MODE_LAW, 1.0),
        ("tank", MODE_TANK, 1.0),
        ("additive", MODE_ADDITIVE, 1.0),
        ("additive", MODE_ADDITIVE, 100.0),  # too fast for a pair list: lonely agents skipped
        ("cbf", MODE_CBF, 1.0),
        (None, MODE_FORCE, 1.0),
    ],
)
def test_a_swarm_on_threads_steps_as_on_one(shield, mode, speed):
    """Every mode's step (the law with its banked set-points, the tank, the additive filter, the
    CBF-QP, a held force), 120 agents crowded so that many pairs interact: threads change no bit."""
    env = lagav_env.parallel_env("random", N=120, shield=shield)
    env.reset(seed=1)
    params, state = env.scenario.params, env.unwrapped._state.copy()
    rng = np.random.default_rng(0)
    state.q *= 0.3  # crowd them (the preset keeps them R apart): pairs inside R and inside r
    state.qo[:] = state.q
    state.v[:] = rng.normal(0.0, speed, state.v.shape)
    goal = state.q + rng.normal(0.0, 10.0, state.q.shape)
    u_ext = rng.normal(0.0, 1.0, state.q.shape) * params.column("mu")[:, None]
    cfg = kernel_config(params, mode=mode)
    one = _run(params, cfg, state, goal, u_ext, 1)
    for threads in (2, 3):
        many = _run(params, cfg, state, goal, u_ext, threads)
        for a, b in zip(
            (one[0].q, one[0].v, one[0].qo, one[0].store),
            (many[0].q, many[0].v, many[0].qo, many[0].store),
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(
            (one[1].diag, one[1].counts, one[1].window),
            (many[1].diag, many[1].counts, many[1].window),
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)
    assert one[1].window[:, MAX_CLOSE].max() > 0  # agents came inside each other's avoidance region


def test_threads_only_for_large_swarms_on_the_cell_list():
    assert agent_threads(12, 2) == 1
    assert agent_threads(10_000, 4) == 1  # n > 3 has no cell list
    assert agent_threads(10_000, 2) >= 1
