"""Frames and videos of a running swarm, for ``render_mode="rgb_array"`` and ``"human"``.

:class:`SwarmRenderer` draws one frame of the swarm as an RGB ``uint8`` array, seen from above in
a fixed square view (metres, x to the right, y up):

* each agent is a filled disk of radius ``r / 2`` with an outline: its physical footprint under the
  avoidance guarantee (two disks overlap exactly when the pair is closer than ``r``);
* a faint circle of radius ``R`` around each agent marks its sensing region;
* each goal is a small cross in its agent's colour, joined to the agent by a thin light line;
* a line through each agent's last ``trail`` positions shows where it has been (the renderer keeps
  this history itself between calls; :meth:`SwarmRenderer.reset` clears it);
* agents flagged as collided are drawn in red with a thicker outline;
* a small text in the upper-left corner gives the time, and for ``n = 3`` says that the picture is
  the x-y projection.

The frame is drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, never through
``pyplot``, so ``rgb_array`` works headless (no display, no ``DISPLAY``, whatever ``MPLBACKEND``
says) and leaves the global backend alone. The figure and its artists are built once; later frames
only move them (``set_offsets`` / ``set_segments``), so a frame costs a few milliseconds for a
dozen agents and stays usable for hundreds. Only :meth:`SwarmRenderer.show` (``"human"`` mode)
imports ``pyplot``, and it refuses with a clear error when there is no display.

:func:`write_video` turns a sequence of frames into a looping GIF, or an MP4 when
``imageio-ffmpeg`` is installed.

matplotlib and imageio are optional dependencies (``pip install lagav_env[render]``). This module
imports only numpy at import time; the environment imports it lazily, the first time it renders,
so that a simulation or a training run never loads matplotlib.
"""

from __future__ import annotations

import math
import os
import sys
from collections import deque
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Default agent palette: matplotlib's ``tab10`` without its red, which marks collisions.
DEFAULT_COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
#: Fill and outline of an agent flagged as collided.
COLLIDED_FACE = "#ff0000"
COLLIDED_EDGE = "#7a0000"
#: Outline of an agent that has not collided.
AGENT_EDGE = "#202020"
#: Dots per inch of the off-screen figure; sizes in points are scaled by ``size / 512`` on top.
DPI = 100
#: Suffixes :func:`write_video` can write.
VIDEO_SUFFIXES = (".gif", ".mp4")

_INSTALL_HINT = "install it with `pip install lagav_env[render]`"


def _matplotlib() -> tuple[Any, Any]:
    """``(Figure, FigureCanvasAgg)``, or an ImportError that says how to install matplotlib."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(f"lagav_env.render needs matplotlib; {_INSTALL_HINT}") from exc
    return Figure, FigureCanvasAgg


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return value


def _square(xmin: float, xmax: float, ymin: float, ymax: float) -> tuple[float, float, float, float]:
    """Widen the shorter side of a box about its centre so that the box is square."""
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    half = max(xmax - xmin, ymax - ymin) / 2
    return (cx - half, cx + half, cy - half, cy + half)


class SwarmRenderer:
    """Draw frames of a swarm of ``N`` agents in ``n`` dimensions as RGB arrays.

    The figure is created once, in the constructor; each :meth:`frame` moves its artists and
    redraws the Agg canvas. Nothing here needs a display or imports ``pyplot`` except
    :meth:`show`.

    Parameters
    ----------
    R : float
        Sensing radius (m): a faint circle of this radius surrounds each agent.
    r : float
        Avoidance radius (m): each agent is a disk of radius ``r / 2``.
    n : int
        Dimension of the positions, 2 or more; for ``n > 2`` the x-y projection is drawn and the
        corner text says so.
    bounds : (xmin, xmax, ymin, ymax) or None
        The view in metres. The shorter side is widened about its centre so that the view is square
        (one metre is the same number of pixels both ways). ``None``: the first frame fits the view
        to its positions and goals with a margin of ``R`` and keeps it until :meth:`reset`.
    size : int, default 512
        The frame is ``size x size`` pixels; line widths and fonts scale with it.
    colors : sequence of colours, optional
        matplotlib colours of the agents, cycled if fewer than ``N`` are given; by default
        :data:`DEFAULT_COLORS` (``tab10`` without red, which marks collisions).
    trail : int, default 50
        How many past positions (the current one included) each agent's trail shows; 0 for none.

    Raises
    ------
    ValueError
        If a radius, ``n``, ``bounds``, ``size``, ``colors`` or ``trail`` is malformed.
    ImportError
        If matplotlib is not installed.

    Examples
    --------
    >>> renderer = SwarmRenderer(R=6.0, r=4.0, n=2, bounds=(-30, 30, -30, 30))
    >>> rgb = renderer.frame(q, goals, t=env_time)  # doctest: +SKIP
    >>> rgb.shape, rgb.dtype  # doctest: +SKIP
    ((512, 512, 3), dtype('uint8'))
    """

    def __init__(
        self,
        R: float,
        r: float,
        n: int,
        bounds: tuple[float, float, float, float] | None = None,
        size: int = 512,
        colors: Sequence[Any] | None = None,
        trail: int = 50,
    ) -> None:
        self.R = _positive("R", R)
        self.r = _positive("r", r)
        if int(n) != n or n < 2:
            raise ValueError(f"n must be an integer >= 2 (the paper uses 2 or 3), got {n!r}")
        self.n = int(n)
        if int(size) != size or size < 16:
            raise ValueError(f"size must be an integer number of pixels >= 16, got {size!r}")
        self.size = int(size)
        if int(trail) != trail or trail < 0:
            raise ValueError(f"trail must be an integer >= 0 (0 draws no trail), got {trail!r}")
        self.trail = int(trail)
        if bounds is not None:
            b = tuple(float(v) for v in bounds)
            if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[1] <= b[0] or b[3] <= b[2]:
                raise ValueError(
                    f"bounds must be finite (xmin, xmax, ymin, ymax) with xmin < xmax and ymin < ymax, "
                    f"got {bounds!r}"
                )
            bounds = _square(*b)
        self._fixed_bounds = bounds
        self._bounds: tuple[float, float, float, float] | None = bounds

        Figure, FigureCanvasAgg = _matplotlib()
        from matplotlib.colors import to_rgba_array

        palette = DEFAULT_COLORS if colors is None else list(colors)
        if len(palette) == 0:
            raise ValueError("colors must hold at least one colour (or be None for the default palette)")
        try:
            self._palette = to_rgba_array(palette)
        except ValueError as exc:
            raise ValueError(f"colors must be matplotlib colours: {exc}") from exc
        self._collided_face = to_rgba_array([COLLIDED_FACE])[0]
        self._collided_edge = to_rgba_array([COLLIDED_EDGE])[0]
        self._agent_edge = to_rgba_array([AGENT_EDGE])[0]

        # Figure of exactly size x size pixels: Agg truncates the width in pixels to an integer.
        inches = self.size / DPI
        while inches * DPI < self.size:
            inches = float(np.nextafter(inches, np.inf))
        self._fig = Figure(figsize=(inches, inches), dpi=DPI, facecolor="white")
        self._canvas = FigureCanvasAgg(self._fig)
        ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        ax.set_autoscale_on(False)
        ax.set_facecolor("white")
        self._ax = ax
        self._scale = self.size / 512
        self._text = ax.text(
            0.015,
            0.985,
            "",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=max(5.0, 9.0 * self._scale),
            color="#202020",
            family="monospace",
            zorder=10,
            bbox={"boxstyle": "round,pad=0.25", "facecolor": "white", "alpha": 0.8, "lw": 0},
        )
        self._N: int | None = None
        self._artists: list[Any] = []
        self._history: deque[np.ndarray] = deque(maxlen=max(self.trail, 1))
        self._human: tuple[Any, Any] | None = None  # (pyplot figure, image) of show()
        if self._bounds is not None:
            self._apply_bounds()

    # ------------------------------------------------------------------ geometry

    @property
    def bounds(self) -> tuple[float, float, float, float] | None:
        """The square view ``(xmin, xmax, ymin, ymax)`` in metres; ``None`` until fitted."""
        return self._bounds

    @property
    def history_length(self) -> int:
        """How many positions the trails currently hold (at most ``trail``)."""
        return len(self._history) if self.trail else 0

    def to_pixel(self, q: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(row, col)`` of positions ``q`` (shape ``(..., n)`` or ``(..., 2)``).

        Row 0 is the top of the frame. Only the x-y components are used. The view must be known
        (``bounds`` given, or one frame drawn).
        """
        if self._bounds is None:
            raise RuntimeError("the view is not fitted yet: pass bounds or draw a frame first")
        xmin, xmax, ymin, ymax = self._bounds
        q = np.asarray(q, dtype=float)
        col = (q[..., 0] - xmin) / (xmax - xmin) * self.size
        row = (ymax - q[..., 1]) / (ymax - ymin) * self.size
        return np.stack([row, col], axis=-1)

    def _fit(self, xy: np.ndarray, goals_xy: np.ndarray) -> None:
        pts = np.concatenate([xy, goals_xy])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if pts.size == 0:
            raise ValueError("cannot fit the view: no finite position or goal; pass bounds explicitly")
        lo, hi = pts.min(axis=0) - self.R, pts.max(axis=0) + self.R
        self._bounds = _square(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        self._apply_bounds()

    def _apply_bounds(self) -> None:
        xmin, xmax, ymin, ymax = self._bounds
        self._ax.set_xlim(xmin, xmax)
        self._ax.set_ylim(ymin, ymax)

    # ------------------------------------------------------------------ artists

    def _build(self, N: int) -> None:
        """(Re)create the artists for ``N`` agents; runs on the first frame and when ``N`` changes."""
        from matplotlib.collections import EllipseCollection, LineCollection

        for artist in self._artists:
            artist.remove()
        self._history.clear()
        ax, s = self._ax, self._scale
        colors = self._palette[np.arange(N) % len(self._palette)]
        self._colors = colors
        faint, light = colors.copy(), colors.copy()
        faint[:, 3], light[:, 3] = 0.28, 0.35
        zeros = np.zeros((N, 2))
        self._sensing = EllipseCollection(
            np.full(N, 2 * self.R),
            np.full(N, 2 * self.R),
            np.zeros(N),
            units="xy",
            offsets=zeros,
            offset_transform=ax.transData,
            facecolors="none",
            edgecolors=faint,
            linewidths=0.6 * s,
            zorder=1,
        )
        self._goal_lines = LineCollection(
            np.zeros((N, 2, 2)), colors=light, linewidths=0.7 * s, zorder=2, capstyle="round"
        )
        self._trails = LineCollection(
            np.zeros((N, 1, 2)), colors=colors, linewidths=1.3 * s, alpha=0.75, zorder=3, joinstyle="round"
        )
        self._goals = ax.scatter(
            zeros[:, 0], zeros[:, 1], s=(5.0 * s) ** 2, c=colors, marker="x", linewidths=1.4 * s, zorder=4
        )
        self._disks = EllipseCollection(
            np.full(N, self.r),
            np.full(N, self.r),
            np.zeros(N),
            units="xy",
            offsets=zeros,
            offset_transform=ax.transData,
            facecolors=colors,
            edgecolors=self._agent_edge,
            linewidths=0.9 * s,
            zorder=5,
        )
        for coll in (self._sensing, self._goal_lines, self._trails, self._disks):
            ax.add_collection(coll, autolim=False)
        self._trails.set_visible(self.trail > 0)
        self._artists = [self._sensing, self._goal_lines, self._trails, self._goals, self._disks]
        self._N = N

    # ------------------------------------------------------------------ API

    def reset(self) -> None:
        """Forget the trails and, if the view was fitted automatically, the view too.

        Call it at the start of each episode; the next frame then starts fresh trails (and re-fits
        the view when no ``bounds`` were given).
        """
        self._history.clear()
        if self._fixed_bounds is None:
            self._bounds = None

    def frame(
        self,
        q: np.ndarray,
        goals: np.ndarray,
        t: float | None = None,
        collided: np.ndarray | None = None,
    ) -> np.ndarray:
        """Draw the swarm at positions ``q`` and return the frame.

        Parameters
        ----------
        q : array_like, shape (N, n)
            Positions (m). The current positions are appended to the trails; if ``N`` differs
            from the previous frame's, the trails start afresh.
        goals : array_like, shape (N, n)
            Each agent's goal (m).
        t : float, optional
            Time (s), written as ``t = 12.3 s`` in the upper-left corner.
        collided : array_like of bool, shape (N,), optional
            Agents to draw in red with a thicker outline.

        Returns
        -------
        numpy.ndarray, shape (size, size, 3), dtype uint8
            The RGB frame, a fresh array the caller may keep.

        Raises
        ------
        ValueError
            If the shapes do not match ``(N, n)`` / ``(N,)``, or the view must be fitted and no
            position or goal is finite.
        """
        q = np.asarray(q, dtype=float)
        goals = np.asarray(goals, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.n or q.shape[0] < 1:
            raise ValueError(f"q must have shape (N, n) with N >= 1 and n = {self.n}, got {q.shape}")
        if goals.shape != q.shape:
            raise ValueError(f"goals must have the shape of q {q.shape}, got {goals.shape}")
        N = q.shape[0]
        if collided is None:
            hit = np.zeros(N, dtype=bool)
        else:
            hit = np.asarray(collided)
            if hit.shape != (N,):
                raise ValueError(f"collided must be a boolean array of shape ({N},), got {hit.shape}")
            hit = hit.astype(bool)
        if t is not None and not math.isfinite(float(t)):
            raise ValueError(f"t must be a finite time or None, got {t!r}")

        xy, goals_xy = q[:, :2], goals[:, :2]
        if self._N != N:
            self._build(N)
        if self._bounds is None:
            self._fit(xy, goals_xy)

        self._sensing.set_offsets(xy)
        self._disks.set_offsets(xy)
        self._goals.set_offsets(goals_xy)
        self._goal_lines.set_segments(np.stack([xy, goals_xy], axis=1))
        if self.trail:
            self._history.append(xy.copy())
            self._trails.set_segments(np.stack(self._history, axis=1))

        faces = self._colors.copy()
        edges = np.repeat(self._agent_edge[None, :], N, axis=0)
        widths = np.full(N, 0.9 * self._scale)
        faces[hit], edges[hit], widths[hit] = self._collided_face, self._collided_edge, 2.6 * self._scale
        self._disks.set_facecolor(faces)
        self._disks.set_edgecolor(edges)
        self._disks.set_linewidth(widths)

        lines = [] if t is None else [f"t = {float(t):.1f} s"]
        if self.n > 2:
            lines.append(f"x-y projection (n = {self.n})")
        self._text.set_text("\n".join(lines))
        self._text.set_visible(bool(lines))

        self._canvas.draw()
        rgb = np.asarray(self._canvas.buffer_rgba())[..., :3].copy()
        if rgb.shape != (self.size, self.size, 3):  # pragma: no cover - guarded by the figure size
            raise RuntimeError(f"the canvas is {rgb.shape[:2]} pixels, expected {(self.size, self.size)}")
        return rgb

    def show(self, frame: np.ndarray) -> None:
        """Display ``frame`` in a pyplot window ("human" mode), reusing one window across calls.

        Raises
        ------
        RuntimeError
            If there is no display (Linux without ``DISPLAY`` or ``WAYLAND_DISPLAY``) or matplotlib's
            backend is non-interactive (such as Agg): use ``render_mode="rgb_array"`` instead.
        ValueError
            If ``frame`` is not an (H, W, 3) uint8 array.
        """
        frame = _check_frame(frame, None, 0)
        advice = (
            'use render_mode="rgb_array" to get frames as arrays (and write_video to save them), '
            "or run where a display is available"
        )
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise RuntimeError(
                f"render_mode='human' needs a display, but neither DISPLAY nor "
                f"WAYLAND_DISPLAY is set; {advice}"
            )
        try:
            import matplotlib
            import matplotlib.pyplot as plt
        except ImportError as exc:
            raise ImportError(f"render_mode='human' needs matplotlib; {_INSTALL_HINT}") from exc
        backend = matplotlib.get_backend()
        if not _is_interactive(backend):
            raise RuntimeError(
                f"render_mode='human' needs an interactive matplotlib backend, but the backend is "
                f"{backend!r} (set MPLBACKEND, e.g. to TkAgg or QtAgg); {advice}"
            )
        if self._human is None or not plt.fignum_exists(self._human[0].number):
            height, width = frame.shape[:2]
            fig = plt.figure("lagav_env", figsize=(width / DPI, height / DPI), dpi=DPI)
            fig.clear()
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            image = ax.imshow(frame, interpolation="nearest")
            self._human = (fig, image)
            plt.show(block=False)
        else:
            fig, image = self._human
            image.set_data(frame)
            fig.canvas.draw_idle()
        plt.pause(1e-3)

    def close(self) -> None:
        """Close the window of :meth:`show`, if any. Frames can still be drawn afterwards."""
        if self._human is not None:
            import matplotlib.pyplot as plt

            plt.close(self._human[0])
            self._human = None


def _is_interactive(backend: str) -> bool:
    """Whether matplotlib's ``backend`` can open windows."""
    name = backend.lower()
    try:  # matplotlib >= 3.9
        from matplotlib.backends import BackendFilter, backend_registry

        non_interactive = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    except ImportError:  # pragma: no cover - matplotlib 3.8
        from matplotlib import rcsetup

        non_interactive = rcsetup.non_interactive_bk
    return name not in {b.lower() for b in non_interactive}


def _check_frame(frame: Any, shape: tuple[int, ...] | None, index: int) -> np.ndarray:
    arr = np.asarray(frame)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(
            f"frame {index} must be an (H, W, 3) uint8 RGB array such as SwarmRenderer.frame returns, "
            f"got shape {arr.shape} and dtype {arr.dtype}"
        )
    if shape is not None and arr.shape != shape:
        raise ValueError(
            f"all frames must have the same shape: frame 0 is {shape}, frame {index} is {arr.shape}"
        )
    return arr


def write_video(
    frames: Sequence[np.ndarray] | Iterable[np.ndarray],
    path: str | os.PathLike[str],
    fps: int = 20,
) -> Path:
    """Write frames to a GIF that loops forever (``.gif``) or to an H.264 MP4 (``.mp4``).

    Parameters
    ----------
    frames : sequence or iterable of numpy.ndarray
        RGB frames, each ``(H, W, 3)`` uint8 and all of one shape, such as
        :meth:`SwarmRenderer.frame` returns. An iterable is consumed once.
    path : str or path-like
        Output file; its suffix picks the format. Missing parent folders are created.
    fps : int, default 20
        Frames per second. A GIF stores delays in hundredths of a second, and many viewers slow
        down delays below 0.02 s, so keep ``fps <= 50`` for GIFs. Identical consecutive frames
        may be merged in a GIF (their delays add up, so the timing is kept).

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        If the suffix is not ``.gif`` or ``.mp4``, ``fps`` is not positive, there is no frame, or a
        frame is not an (H, W, 3) uint8 array of the first frame's shape.
    ImportError
        If imageio is missing, or for ``.mp4`` if imageio-ffmpeg is missing.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"cannot write {out.name!r}: the suffix must be .gif or .mp4, got {out.suffix!r}")
    fps = _positive("fps", fps)
    checked: list[np.ndarray] = []
    for k, frame in enumerate(frames):
        checked.append(_check_frame(frame, checked[0].shape if checked else None, k))
    if not checked:
        raise ValueError("frames is empty: write_video needs at least one frame")
    try:
        import imageio.v2 as iio2
        import imageio.v3 as iio3
    except ImportError as exc:
        raise ImportError(f"write_video needs imageio; {_INSTALL_HINT}") from exc

    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise ImportError(
                "writing .mp4 needs imageio-ffmpeg: install it with `pip install imageio-ffmpeg`, "
                "or write a .gif instead"
            ) from exc
        out.parent.mkdir(parents=True, exist_ok=True)
        with iio2.get_writer(
            out,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=16,
        ) as writer:
            for frame in checked:
                writer.append_data(frame)
        return out

    out.parent.mkdir(parents=True, exist_ok=True)
    iio3.imwrite(out, np.stack(checked), plugin="pillow", extension=".gif", duration=1000.0 / fps, loop=0)
    return out
