"""The renderer of :mod:`lagav_env.render`: real, headless frames and videos, without pyplot."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from lagav_env import render
from lagav_env.render import SwarmRenderer, write_video

R_SENSE, R_AVOID = 6.0, 4.0
BOUNDS = (-30.0, 30.0, -30.0, 30.0)
RED = np.array([255, 0, 0])


@pytest.fixture(autouse=True)
def no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test runs as on a headless machine."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def ring(N: int, radius: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """``N`` agents on a circle, each with the antipodal goal."""
    ang = np.linspace(0.0, 2 * np.pi, N, endpoint=False)
    q = radius * np.c_[np.cos(ang), np.sin(ang)]
    return q, -q


def window(img: np.ndarray, rc: np.ndarray, half: int = 2) -> np.ndarray:
    """The pixels within ``half`` of pixel ``rc = (row, col)``."""
    row, col = (int(np.rint(v)) for v in rc)
    return img[max(row - half, 0) : row + half + 1, max(col - half, 0) : col + half + 1].reshape(-1, 3)


def is_red(pixels: np.ndarray) -> np.ndarray:
    return np.all(np.abs(pixels.astype(int) - RED) <= 10, axis=-1)


@pytest.mark.parametrize("size", [64, 333, 512])
def test_frame_is_rgb_uint8_of_the_requested_size(size: int) -> None:
    q, goals = ring(5)
    img = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, size=size).frame(q, goals, t=1.0)
    assert img.shape == (size, size, 3)
    assert img.dtype == np.uint8
    assert img.flags.c_contiguous and img.flags.writeable


def test_frame_is_not_blank_and_draws_each_agent_where_it_is() -> None:
    q, goals = ring(12)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS)
    img = ren.frame(q, goals, t=12.3)
    assert img.std() > 10.0
    assert np.all(img[0, -1] == 255) and np.all(img[-1, 0] == 255), "background must be white"
    px = ren.to_pixel(q)
    for i in range(len(q)):
        centre = window(img, px[i], half=1)
        assert np.all(centre.min(axis=1) < 230), f"agent {i} is not drawn at its position"
    # the disk has radius r/2: just inside it is ink, just outside (away from everything) is white
    scale = ren.size / (BOUNDS[1] - BOUNDS[0])
    lone = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0).frame(
        np.array([[0.0, 0.0]]), np.array([[0.0, 0.0]])
    )
    row = col = ren.size / 2
    inside = lone[int(row), int(col + 0.8 * R_AVOID / 2 * scale)]
    outside = lone[int(row), int(col + 1.3 * R_AVOID / 2 * scale)]
    assert inside.min() < 230 and outside.min() > 240


def test_different_positions_give_different_frames_and_equal_ones_equal() -> None:
    q, goals = ring(6)
    a = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0)
    b = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0)
    first = a.frame(q, goals)
    assert np.array_equal(first, b.frame(q, goals))
    assert not np.array_equal(first, a.frame(q + 3.0, goals))
    assert np.array_equal(first, a.frame(q, goals)), "a frame must not depend on the previous one"


def test_trails_accumulate_and_reset_clears_them() -> None:
    ren = SwarmRenderer(R_SENSE / 3, R_AVOID / 4, 2, bounds=(-10, 10, -10, 10), trail=50)
    goal = np.array([[8.0, -8.0]])
    ys = np.linspace(-8.0, 0.0, 17)
    for y in ys:
        img = ren.frame(np.array([[-8.0, y]]), goal)
    assert ren.history_length == len(ys)
    old = ren.to_pixel(np.array([-8.0, -5.0]))  # on the trail, far from the agent, goal and line
    assert window(img, old, half=1).min() < 200, "the trail is not drawn"

    ren.reset()
    assert ren.history_length == 0
    img = ren.frame(np.array([[-8.0, 0.0]]), goal)
    assert ren.history_length == 1
    assert window(img, old, half=1).min() == 255, "reset() must clear the trail"


def test_trail_keeps_only_the_last_positions() -> None:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=5)
    q, goals = ring(3)
    for k in range(9):
        ren.frame(q + 0.1 * k, goals)
    assert ren.history_length == 5
    assert SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0).history_length == 0


def test_collided_agents_are_red() -> None:
    q, goals = ring(8)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS)
    px = ren.to_pixel(q)
    calm = ren.frame(q, goals)
    assert not is_red(calm.reshape(-1, 3)).any(), "the default palette must leave red to collisions"
    collided = np.zeros(8, dtype=bool)
    collided[[2, 5]] = True
    img = ren.frame(q, goals, collided=collided)
    for i in range(8):
        assert is_red(window(img, px[i])).all() == collided[i]


def test_auto_fit_contains_every_agent_and_goal_and_stays_fixed() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform([-40, 5], [-10, 60], size=(10, 2))
    goals = rng.uniform([0, -20], [90, 0], size=(10, 2))
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2)
    assert ren.bounds is None
    ren.frame(q, goals)
    xmin, xmax, ymin, ymax = ren.bounds
    assert xmax - xmin == pytest.approx(ymax - ymin), "the view must be square"
    pts = np.concatenate([q, goals])
    assert np.all(pts[:, 0] - R_SENSE >= xmin - 1e-9) and np.all(pts[:, 0] + R_SENSE <= xmax + 1e-9)
    assert np.all(pts[:, 1] - R_SENSE >= ymin - 1e-9) and np.all(pts[:, 1] + R_SENSE <= ymax + 1e-9)
    px = ren.to_pixel(pts)
    assert np.all((px >= 0) & (px < ren.size))

    fitted = ren.bounds
    ren.frame(q + 100.0, goals)
    assert ren.bounds == fitted, "the fitted view must stay fixed during an episode"
    ren.reset()
    ren.frame(q + 100.0, goals + 100.0)
    assert ren.bounds != fitted, "reset() must let the next frame fit the view again"


def test_given_bounds_are_kept_and_squared() -> None:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=(0.0, 40.0, -10.0, 10.0))
    assert ren.bounds == (0.0, 40.0, -20.0, 20.0)
    ren.frame(np.array([[100.0, 100.0]]), np.array([[0.0, 0.0]]))
    ren.reset()
    assert ren.bounds == (0.0, 40.0, -20.0, 20.0)


def test_three_dimensional_input_draws_the_xy_projection() -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(-20, 20, size=(7, 3))
    goals = rng.uniform(-20, 20, size=(7, 3))
    a = SwarmRenderer(R_SENSE, R_AVOID, 3, bounds=BOUNDS)
    b = SwarmRenderer(R_SENSE, R_AVOID, 3, bounds=BOUNDS)
    img = a.frame(q, goals, t=4.0)
    assert img.shape == (512, 512, 3) and img.std() > 10.0
    lifted = q.copy()
    lifted[:, 2] += 50.0
    assert np.array_equal(img, b.frame(lifted, goals, t=4.0)), "z must not change the picture"
    assert a.to_pixel(q).shape == (7, 2)


def test_two_hundred_agents() -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(-100, 100, size=(200, 2))
    goals = rng.uniform(-100, 100, size=(200, 2))
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2)
    for _ in range(3):
        q = q + rng.normal(0.0, 0.5, size=q.shape)
        img = ren.frame(q, goals, t=0.5)
    assert img.shape == (512, 512, 3) and img.std() > 10.0


def test_the_number_of_agents_may_change() -> None:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS)
    q, goals = ring(6)
    ren.frame(q, goals)
    ren.frame(q, goals)
    img = ren.frame(q[:4], goals[:4])
    assert img.shape == (512, 512, 3)
    assert ren.history_length == 1, "a new number of agents restarts the trails"


def test_custom_colours_are_cycled() -> None:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, colors=["#0000ff"], trail=0)
    q, goals = ring(3)
    img = ren.frame(q, goals)
    for rc in ren.to_pixel(q):
        assert np.all(window(img, rc, half=1) == [0, 0, 255])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"R": 0.0}, "R must"),
        ({"r": float("nan")}, "r must"),
        ({"n": 1}, "n must"),
        ({"size": 8}, "size must"),
        ({"trail": -1}, "trail must"),
        ({"bounds": (1.0, 0.0, 0.0, 1.0)}, "bounds must"),
        ({"colors": []}, "colors must"),
        ({"colors": ["not-a-colour"]}, "colors must"),
    ],
)
def test_constructor_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    args = {"R": R_SENSE, "r": R_AVOID, "n": 2} | kwargs
    with pytest.raises(ValueError, match=match):
        SwarmRenderer(**args)


def test_frame_rejects_bad_shapes() -> None:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS)
    q, goals = ring(4)
    with pytest.raises(ValueError, match="q must have shape"):
        ren.frame(np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="goals must"):
        ren.frame(q, goals[:3])
    with pytest.raises(ValueError, match="collided must"):
        ren.frame(q, goals, collided=np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="no finite"):
        SwarmRenderer(R_SENSE, R_AVOID, 2).frame(np.full((2, 2), np.nan), np.full((2, 2), np.nan))
    with pytest.raises(RuntimeError, match="not fitted"):
        SwarmRenderer(R_SENSE, R_AVOID, 2).to_pixel(q)


def moving_frames(count: int, size: int = 96) -> list[np.ndarray]:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, size=size)
    q, goals = ring(4)
    return [ren.frame(q * (1 - k / count), goals, t=0.1 * k) for k in range(count)]


def test_write_video_writes_a_looping_gif(tmp_path) -> None:
    iio = pytest.importorskip("imageio.v3")
    frames = moving_frames(6)
    out = write_video(iter(frames), tmp_path / "deep" / "er" / "swarm.gif", fps=10)
    assert out == tmp_path / "deep" / "er" / "swarm.gif" and out.is_file()
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    back = iio.imread(out, index=None)
    assert back.shape[0] == len(frames)
    assert back.shape[1:3] == frames[0].shape[:2]
    meta = iio.immeta(out)
    assert meta.get("loop") == 0
    assert meta.get("duration") == pytest.approx(100, abs=10)
    # GIF quantises colours, but each frame must still look like the one written
    assert np.abs(back[2, ..., :3].astype(int) - frames[2]).mean() < 10


def test_write_video_mp4_needs_imageio_ffmpeg(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("imageio")
    frames = moving_frames(3, size=64)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if it were not installed
    with pytest.raises(ImportError, match=r"imageio-ffmpeg.*\.gif"):
        write_video(frames, tmp_path / "swarm.mp4")
    monkeypatch.undo()
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return
    out = write_video(frames, tmp_path / "swarm.mp4", fps=5)
    assert out.is_file() and out.stat().st_size > 0


@pytest.mark.parametrize(
    ("frames", "match"),
    [
        ([], "empty"),
        ([np.zeros((8, 8, 3))], "uint8"),
        ([np.zeros((8, 8, 4), dtype=np.uint8)], r"\(H, W, 3\)"),
        ([np.zeros((8, 8), dtype=np.uint8)], r"\(H, W, 3\)"),
        ([np.zeros((8, 8, 3), dtype=np.uint8), np.zeros((8, 9, 3), dtype=np.uint8)], "same shape"),
    ],
)
def test_write_video_rejects_bad_frames(tmp_path, frames: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        write_video(frames, tmp_path / "bad.gif")
    assert not (tmp_path / "bad.gif").exists()


def test_write_video_rejects_unknown_suffix_and_fps(tmp_path) -> None:
    frames = [np.zeros((8, 8, 3), dtype=np.uint8)]
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        write_video(frames, tmp_path / "swarm.avi")
    with pytest.raises(ValueError, match="fps"):
        write_video(frames, tmp_path / "swarm.gif", fps=0)


def test_show_without_a_display_raises_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(render.sys, "platform", "linux")
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, size=64)
    img = ren.frame(*ring(3))
    with pytest.raises(RuntimeError, match='render_mode="rgb_array"'):
        ren.show(img)
    with pytest.raises(ValueError, match="uint8"):
        ren.show(img.astype(float))
    ren.close()  # nothing to close: a no-op


def run_python(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    return env | extra


def test_frames_never_import_pyplot_even_with_an_interactive_backend_and_no_display() -> None:
    """TkAgg without a display would fail if ``frame`` went through pyplot."""
    code = """
        import sys
        import numpy as np
        import lagav_env.render as render
        assert "matplotlib" not in sys.modules, "importing lagav_env.render must not load matplotlib"
        ren = render.SwarmRenderer(6.0, 4.0, 3, size=128)
        for k in range(3):
            img = ren.frame(np.array([[k, 0.0, 1.0], [5.0, 5.0, 0.0]]), np.zeros((2, 3)), t=k)
        assert img.shape == (128, 128, 3) and img.std() > 5
        assert "matplotlib.pyplot" not in sys.modules, "frame() imported pyplot"
        try:
            ren.show(img)
        except RuntimeError as exc:
            assert "rgb_array" in str(exc), exc
        else:
            raise AssertionError("show() without a display must raise")
        assert "matplotlib.pyplot" not in sys.modules, "show() must refuse before importing pyplot"
        print("ok")
    """
    proc = run_python(code, clean_env(MPLBACKEND="TkAgg"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY is a Linux matter")
def test_show_with_a_non_interactive_backend_raises_a_clear_error() -> None:
    code = """
        import numpy as np
        import lagav_env.render as render
        ren = render.SwarmRenderer(6.0, 4.0, 2, size=64)
        img = ren.frame(np.zeros((1, 2)), np.ones((1, 2)))
        try:
            ren.show(img)
        except RuntimeError as exc:
            assert "agg" in str(exc).lower() and "rgb_array" in str(exc), exc
        else:
            raise AssertionError("show() with the Agg backend must raise")
        print("ok")
    """
    proc = run_python(code, clean_env(DISPLAY=":12345", MPLBACKEND="Agg"))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
