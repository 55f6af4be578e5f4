"""The renderer of :mod:`lagav_env.render`: real, headless frames and videos, without pyplot."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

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


@pytest.mark.parametrize("axes", [True, False])
def test_frame_is_not_blank_and_draws_each_agent_where_it_is(axes: bool) -> None:
    q, goals = ring(12)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, axes=axes, labels=False)
    img = ren.frame(q, goals, t=12.3)
    assert img.std() > 10.0
    assert np.all(img[0, -1] == 255) and np.all(img[-1, 0] == 255), "background must be white"
    px = ren.to_pixel(q)
    for i in range(len(q)):
        centre = window(img, px[i], half=1)
        assert np.all(centre.min(axis=1) < 230), f"agent {i} is not drawn at its position"
    # the disk has radius r/2: just inside it is ink, just outside (away from everything) is white
    lone_ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0, axes=axes, labels=False)
    lone = lone_ren.frame(np.array([[1.0, 1.0]]), np.array([[1.0, 1.0]]))
    row, col = lone_ren.to_pixel(np.array([1.0, 1.0]))
    scale = lone_ren.to_pixel(np.array([2.0, 1.0]))[1] - col  # pixels per metre
    assert scale == pytest.approx(lone_ren.to_pixel(np.array([1.0, 0.0]))[0] - row), "a metre is square"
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
    ren = SwarmRenderer(R_SENSE / 3, R_AVOID / 4, 2, bounds=(-10, 10, -10, 10), trail=50, axes=False)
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
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, labels=False)
    px = ren.to_pixel(q)
    calm = ren.frame(q, goals)
    top, left, bottom, right = ren.view_pixels
    view = calm[top:bottom, left:right].reshape(-1, 3)
    assert not is_red(view).any(), "the default palette must leave red to collisions"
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
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, colors=["#0000ff"], trail=0, labels=False)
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


# ---------------------------------------------------------------------- what a reader sees


def disk_colour(img: np.ndarray, ren: SwarmRenderer, q: np.ndarray) -> np.ndarray:
    """The colour of each agent's disk, sampled half-way between its centre and its rim (left)."""
    px = ren.to_pixel(q)
    rho = (ren.to_pixel(np.array([R_AVOID / 2, 0.0]))[1] - ren.to_pixel(np.zeros(2))[1]) / 2
    return np.array([img[round(r), round(c - rho)] for r, c in px], dtype=int)


def test_twelve_agents_get_twelve_distinct_colours() -> None:
    q, goals = ring(12)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0)
    colours = disk_colour(ren.frame(q, goals), ren, q)
    diff = np.abs(colours[:, None, :] - colours[None, :, :]).max(axis=-1)
    np.fill_diagonal(diff, 255)
    assert diff.min() >= 30, f"two agents look alike: {colours.tolist()}"


def test_palette_is_distinct_for_24_agents_and_works_for_many() -> None:
    pal24 = render.agent_palette(24)
    assert pal24.shape == (24, 3) and np.all((pal24 >= 0) & (pal24 <= 1))
    diff = np.abs(pal24[:, None] - pal24[None]).max(axis=-1) + np.eye(24)
    assert diff.min() > 0.15, "the 24 default colours must be tellable apart"
    pal = render.agent_palette(150)
    assert pal.shape == (150, 3) and np.array_equal(pal[:24], pal24)
    assert np.all(np.abs(np.diff(pal, axis=0)).max(axis=-1) > 0.1), "neighbours must differ"
    for colour in pal:  # none is the red of a collision
        assert not (colour[0] > 0.8 and colour[1] < 0.25 and colour[2] < 0.25), colour
    assert render.agent_palette(0).shape == (0, 3)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2)
    rng = np.random.default_rng(5)
    img = ren.frame(rng.uniform(-60, 60, (120, 2)), rng.uniform(-60, 60, (120, 2)), t=0.0)
    assert img.shape == (512, 512, 3)


def test_axes_with_ticks_in_metres_surround_the_view() -> None:
    q, goals = ring(6)
    deco = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS)
    bare = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, axes=False)
    assert deco.decorated and not bare.decorated
    assert not SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, size=128).decorated
    assert bare.view_pixels == (0, 0, 512, 512)
    top, left, bottom, right = deco.view_pixels
    assert bottom - top == right - left >= 0.75 * 512, "the view must stay square and large"
    assert top > 0 and left > 0 and bottom < 512
    img = deco.frame(q, goals, t=3.0)
    # tick labels and the axis titles are ink below and left of the view
    assert (img[bottom + 2 :, left:right].min(axis=-1) < 128).sum() > 50
    assert (img[top:bottom, : left - 2].min(axis=-1) < 128).sum() > 50
    ax = deco._ax
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    ticks = ax.get_xticks()
    assert len(ticks[(ticks >= BOUNDS[0]) & (ticks <= BOUNDS[1])]) >= 4
    # the corners of the view are where to_pixel says: the frame of the axes is drawn there
    corner = deco.to_pixel(np.array([BOUNDS[0], BOUNDS[2]]))
    assert corner == pytest.approx([bottom, left], abs=1.0)


def test_time_stamp_changes_only_in_the_header() -> None:
    q, goals = ring(5)
    a = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0)
    b = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0)
    one, two = a.frame(q, goals, t=1.0), b.frame(q, goals, t=12.3)
    changed = np.flatnonzero(np.any(one != two, axis=(1, 2)))
    assert changed.size > 0, "the time stamp must be drawn"
    assert changed.max() < a.view_pixels[0], "the time stamp belongs above the view"
    none = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, trail=0).frame(q, goals)
    assert not np.array_equal(none[: a.view_pixels[0]], one[: a.view_pixels[0]])


@pytest.mark.parametrize(("N", "labelled"), [(3, True), (24, True), (25, False)])
def test_small_swarms_are_numbered(N: int, labelled: bool) -> None:
    q, goals = ring(N, radius=25.0)
    bounds = (-40.0, 40.0, -40.0, 40.0)
    auto = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=bounds, trail=0)
    plain = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=bounds, trail=0, labels=False)
    a, b = auto.frame(q, goals), plain.frame(q, goals)
    px = auto.to_pixel(q)
    marked = [not np.array_equal(window(a, p, half=2), window(b, p, half=2)) for p in px]
    assert all(marked) if labelled else not any(marked)
    forced = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=bounds, trail=0, labels=True).frame(q, goals)
    assert not np.array_equal(forced, b)


def test_labels_move_beside_disks_too_small_to_hold_them() -> None:
    q, goals = ring(4, radius=200.0)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, trail=0, labels=True)
    plain = SwarmRenderer(R_SENSE, R_AVOID, 2, trail=0, labels=False)
    a, b = ren.frame(q, goals), plain.frame(q, goals)
    assert not ren._labels_inside
    assert not np.array_equal(a, b)
    for p in ren.to_pixel(q):  # the disk itself is left alone
        assert np.array_equal(window(a, p, half=1), window(b, p, half=1))


def test_rendering_is_fast() -> None:
    q, goals = ring(12)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS)
    ren.frame(q, goals, t=0.0)
    start = time.perf_counter()
    for k in range(10):
        ren.frame(q * (1 - 0.01 * k), goals, t=0.1 * k)
    assert (time.perf_counter() - start) / 10 < 0.25, "a frame of 12 agents must take well under 0.25 s"


# ---------------------------------------------------------------------- videos


def episode(count: int, size: int = 128, N: int = 6) -> list[np.ndarray]:
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, size=size)
    q, goals = ring(N)
    return [ren.frame(q * (1 - k / count) + goals * (k / count), goals, t=0.5 * k) for k in range(count)]


def test_write_video_stays_small(tmp_path) -> None:
    frames = episode(30, size=256)
    out = write_video(frames, tmp_path / "small.gif", progress=False)
    raw = sum(f.nbytes for f in frames)
    assert out.stat().st_size < 400_000 and out.stat().st_size < raw / 10
    from PIL import Image

    with Image.open(out) as gif:
        assert gif.n_frames == len(frames)
        assert len(gif.getpalette()) // 3 <= render.GIF_COLORS + 1


def test_write_video_keeps_the_collision_red(tmp_path) -> None:
    iio = pytest.importorskip("imageio.v3")
    q, goals = ring(5)
    ren = SwarmRenderer(R_SENSE, R_AVOID, 2, bounds=BOUNDS, size=256, labels=False)
    frames = [ren.frame(q + 0.2 * k, goals) for k in range(12)]  # the palette's sample sees no red
    hit = np.zeros(5, dtype=bool)
    hit[1] = True
    frames.append(ren.frame(q + 3.0, goals, collided=hit))
    back = iio.imread(write_video(frames, tmp_path / "hit.gif", progress=False), index=None)
    assert is_red(window(back[-1, ..., :3], ren.to_pixel(q[1] + 3.0))).all()


def test_write_video_progress_bar_can_be_disabled(tmp_path, capsys) -> None:
    frames = episode(4, size=64)
    write_video(frames, tmp_path / "quiet.gif", progress=False)
    assert capsys.readouterr().err == ""
    write_video(iter(frames), tmp_path / "loud.gif", progress=True, total=len(frames))
    assert "loud.gif" in capsys.readouterr().err


def test_a_bad_frame_late_in_a_generator_leaves_no_file(tmp_path) -> None:
    def frames():
        yield from episode(3, size=64)
        yield np.zeros((8, 8, 3), dtype=np.uint8)

    for name in ("late.gif", "late.mp4"):
        try:
            with pytest.raises(ValueError, match="same shape"):
                write_video(frames(), tmp_path / name, progress=False)
        except ImportError:  # .mp4 without imageio-ffmpeg
            continue
    assert list(tmp_path.iterdir()) == []


def test_write_video_rejects_bad_colours(tmp_path) -> None:
    with pytest.raises(ValueError, match="colors"):
        write_video(episode(2, size=64), tmp_path / "x.gif", colors=300)


def test_episode_frames_renders_as_the_episode_runs() -> None:
    import lagav_env

    env = lagav_env.parallel_env("circle", N=4, render_mode="rgb_array", max_cycles=7)
    obs, _ = env.reset(seed=0)
    steps = []
    frames = render.episode_frames(
        env,
        lambda o: {a: np.zeros(env.n, dtype=np.float32) for a in o},
        obs,
        every=3,
        on_step=lambda step, *_: steps.append(step),
    )
    first = next(frames)
    assert steps == [], "the first frame is the reset state"
    rest = list(frames)
    assert steps == list(range(1, 8))
    assert len(rest) == 3  # after steps 3 and 6, and the final state after step 7
    assert all(f.shape == first.shape for f in rest)
    env.close()


def test_record_episode_writes_the_episode_it_counts(tmp_path):
    """record_episode runs the policy to the step limit, renders as it goes and counts collisions."""
    import lagav_env
    from lagav_env.render import record_episode

    iio = pytest.importorskip("imageio.v3")

    env = lagav_env.parallel_env("circle", N=3, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)

    def still(observations):
        return {a: np.zeros(env.n, dtype=np.float32) for a in observations}

    path, steps, collisions = record_episode(
        env, still, obs, tmp_path / "e.gif", every=2, steps=5, progress=False
    )
    assert (steps, collisions) == (5, 0)
    frames = iio.imread(path, index=None)
    assert 1 <= len(frames) <= 4  # the first, steps 2 and 4, the last (identical frames merge)
