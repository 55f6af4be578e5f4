"""Rendering headless: rgb_array frames from the parallel, AEC and Gymnasium views."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import lagav_env
from lagav_env.scenarios import PRESETS

pytestmark = pytest.mark.usefixtures("headless")


def assert_frame(frame, shape=None):
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.max() > 0, "black frame"
    assert frame.std() > 0, "blank frame"
    if shape is not None:
        assert frame.shape == shape


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_rgb_array_frames(preset):
    env = lagav_env.parallel_env(preset, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert_frame(first)
    rng = np.random.default_rng(0)
    for _ in range(3):
        env.step({a: rng.uniform(-1, 1, env.n) for a in env.agents})
        frame = env.render()
        assert_frame(frame, first.shape)
    assert not np.array_equal(first, frame), "the picture did not change as the agents moved"
    env.close()
    env.close()  # idempotent


def test_rgb_array_after_the_episode_and_after_close():
    env = lagav_env.parallel_env("circle", N=4, render_mode="rgb_array", max_cycles=2)
    env.reset(seed=0)
    for _ in range(2):
        env.step({a: np.zeros(2) for a in env.agents})
    assert env.agents == []
    assert_frame(env.render())
    env.close()
    assert_frame(env.render())  # a closed renderer is rebuilt on demand
    env.reset(seed=0)
    assert_frame(env.render())


def test_aec_rgb_array():
    env = lagav_env.env("sphere3d", render_mode="rgb_array")
    env.reset(seed=0)
    assert_frame(env.render())


@pytest.mark.parametrize("preset", ["circle", "sphere3d"])
def test_gymnasium_view_renders(preset):
    env = gymnasium.make(lagav_env.env_id(preset), render_mode="rgb_array")
    assert env.render_mode == "rgb_array"
    env.reset(seed=0)
    frame = env.render()
    assert_frame(frame)
    env.step(env.action_space.sample())
    assert_frame(env.render(), frame.shape)
    env.close()


def test_no_render_mode_returns_none_with_a_warning():
    env = lagav_env.parallel_env("circle", N=3)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match=r"render\(\) called without a render_mode"):
        assert env.render() is None


def test_human_mode_without_display_warns_once_and_keeps_running():
    env = lagav_env.parallel_env("circle", N=3, render_mode="human")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match=r"render_mode='human' needs a display") as record:
        for _ in range(3):
            env.step({a: np.zeros(2) for a in env.agents})
            assert env.render() is None
    assert len([w for w in record if "needs a display" in str(w.message)]) == 1
    env.close()


def test_each_of_twelve_agents_has_its_own_colour_on_the_frame():
    from lagav_env.render import agent_palette

    env = lagav_env.parallel_env("circle", N=12, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert_frame(frame, (512, 512, 3))
    pixels = frame.reshape(-1, 3).astype(int)
    palette = np.rint(agent_palette(12) * 255).astype(int)
    for i, colour in enumerate(palette):
        count = int(np.sum(np.all(np.abs(pixels - colour) <= 2, axis=1)))
        assert count >= 20, f"agent {i + 1}'s colour {colour.tolist()} is not on the frame"
    env.close()


def test_frames_carry_the_time_in_the_header():
    env = lagav_env.parallel_env("circle", N=4, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(5):
        env.step({a: np.zeros(env.n, dtype=np.float32) for a in env.agents})
    later = env.render()
    rows = np.flatnonzero(np.any(first != later, axis=(1, 2)))
    assert rows.size and rows.min() < 0.1 * first.shape[0], "the time stamp above the view must change"
    env.close()
