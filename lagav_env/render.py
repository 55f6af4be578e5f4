"""Frames and videos of a running swarm, for ``render_mode="rgb_array"`` and ``"human"``.

:class:`SwarmRenderer` draws one frame of the swarm as an RGB ``uint8`` array, seen from above in
a fixed square view (metres, x to the right, y up):

* each agent is a filled disk of radius ``r / 2`` with an outline: its physical footprint under the
  avoidance guarantee (two disks overlap exactly when the pair is closer than ``r``); when there are
  at most :data:`LABEL_MAX_AGENTS` agents, each disk carries the agent's number ``1 ... N``;
* a faint circle of radius ``R`` around each agent marks its sensing region;
* each goal is a small cross in its agent's colour, joined to the agent by a thin light line;
* a line through each agent's last ``trail`` positions shows where it has been (the renderer keeps
  this history itself between calls; :meth:`SwarmRenderer.reset` clears it);
* agents flagged as collided are drawn in red with a thicker outline;
* every agent has its own colour (:func:`agent_palette`: 24 hand-checked distinct colours, then
  colours spread by hue for larger swarms); none of them is the red of a collision.

A frame of at least :data:`MIN_DECORATED_SIZE` pixels has axes with ticks in metres (``x (m)``,
``y (m)``), a light grid, a header with the time (``t = 12.3 s``) and a legend of the marks; a
smaller frame (or ``axes=False``) spends every pixel on the view and writes the time in a corner.
For ``n = 3`` the picture is the x-y projection, and the x-axis label (or corner text) says so.

The frame is drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, never through
``pyplot``, so ``rgb_array`` works headless (no display, no ``DISPLAY``, whatever ``MPLBACKEND``
says) and leaves the global backend alone. The figure and its artists are built once; the static
part (axes, ticks, grid, legend) is drawn once per view and restored from a pixel copy, and later
frames only move the agents' artists and draw those (``set_offsets`` / ``set_segments`` and
blitting), so a frame costs a few tens of milliseconds or less. Only :meth:`SwarmRenderer.show`
(``"human"`` mode) imports ``pyplot``, and it refuses with a clear error when there is no display.

:func:`write_video` turns a sequence (or a generator) of frames into a looping GIF with one shared
palette and only the changed pixels stored per frame, or into an MP4 when ``imageio-ffmpeg`` is
installed, with a progress bar.

matplotlib and imageio are optional dependencies (``pip install lagav_env[render]``). This module
imports only numpy at import time; the environment imports it lazily, the first time it renders,
so that a simulation or a training run never loads matplotlib.
"""

from __future__ import annotations

import colorsys
import itertools
import math
import os
import sys
from collections import deque
from collections.abc import Iterable, Iterator, Sequence, Sized
from pathlib import Path
from typing import Any

import numpy as np

from lagav_env import checks

#: Default agent palette: matplotlib's ``tab10`` without its red (which marks collisions), then 15
#: colours picked greedily to be as far as possible (in CIELAB) from those, white, black and red.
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
    "#1a4d1a",
    "#ffbf80",
    "#00e6b3",
    "#806600",
    "#99b373",
    "#800d59",
    "#0080ff",
    "#bfbfff",
    "#f2b3b3",
    "#594066",
    "#2633a6",
    "#004d4d",
    "#008c73",
    "#8c1a99",
    "#a6e673",
)
#: Fill and outline of an agent flagged as collided.
COLLIDED_FACE = "#ff0000"
COLLIDED_EDGE = "#7a0000"
#: Outline of an agent that has not collided.
AGENT_EDGE = "#202020"
#: Dots per inch of the off-screen figure; sizes in points are scaled by ``size / 512`` on top.
DPI = 100
#: Frames at least this many pixels wide get axes, ticks, a header and a legend (``axes=None``).
MIN_DECORATED_SIZE = 200
#: Agents are numbered on the frame when there are at most this many (``labels=None``).
LABEL_MAX_AGENTS = 24
#: Suffixes :func:`write_video` can write.
VIDEO_SUFFIXES = (".gif", ".mp4")
#: Default frame stride of the video commands: every 3rd environment step (6x real time at 20 fps),
#: which keeps the README's twelve-agent GIF near 3 MB.
DEFAULT_EVERY = 3
#: Most colours of a GIF's shared palette (one index more is kept free for "unchanged" pixels).
GIF_COLORS = 127

_INSTALL_HINT = "install it with `pip install lagav_env[render]`"
_GOLDEN = 0.6180339887498949


def _matplotlib() -> tuple[Any, Any]:
    """``(Figure, FigureCanvasAgg)``, or an ImportError that says how to install matplotlib."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(f"lagav_env.render needs matplotlib; {_INSTALL_HINT}") from exc
    return Figure, FigureCanvasAgg


def _square(xmin: float, xmax: float, ymin: float, ymax: float) -> tuple[float, float, float, float]:
    """Widen the shorter side of a box about its centre so that the box is square."""
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    half = max(xmax - xmin, ymax - ymin) / 2
    return (cx - half, cx + half, cy - half, cy + half)


def _hex_to_rgb(color: str) -> tuple[float, float, float]:
    return tuple(int(color[k : k + 2], 16) / 255 for k in (1, 3, 5))  # type: ignore[return-value]


def agent_palette(N: int) -> np.ndarray:
    """Distinct RGB colours for ``N`` agents, shape ``(N, 3)``, values in ``[0, 1]``.

    The first 24 are :data:`DEFAULT_COLORS` (any two differ by at least 27 in CIELAB, none is the
    red of a collision). Agents beyond the 24th get colours spread around the hue circle by the
    golden angle, at three lightness levels in turn, skipping the reds: neighbours in the
    numbering always differ, and any ``N`` works (a hundred colours cannot all be told apart, but
    nearby numbers are never alike).

    Parameters
    ----------
    N : int
        Number of agents, ``>= 0``.
    """
    N = checks.integer("N", N, 0)
    out = [_hex_to_rgb(c) for c in DEFAULT_COLORS[:N]]
    for i in range(len(DEFAULT_COLORS), N):
        k = i - len(DEFAULT_COLORS)
        hue = 0.05 + 0.88 * ((k * _GOLDEN) % 1.0)  # hues 0.05 ... 0.93: no red
        lightness = (0.45, 0.62, 0.32)[k % 3]
        out.append(colorsys.hls_to_rgb(hue, lightness, 0.75))
    return np.asarray(out, dtype=float).reshape(int(N), 3)


def _luminance(rgba: np.ndarray) -> np.ndarray:
    return rgba[..., :3] @ np.array([0.299, 0.587, 0.114])


class SwarmRenderer:
    """Draw frames of a swarm of ``N`` agents in ``n`` dimensions as RGB arrays.

    The figure is created once, in the constructor; each :meth:`frame` moves its artists and
    redraws them over a saved copy of the static part. Nothing here needs a display or imports
    ``pyplot`` except :meth:`show`.

    Parameters
    ----------
    R : float
        Sensing radius (m): a faint circle of this radius surrounds each agent.
    r : float
        Avoidance radius (m): each agent is a disk of radius ``r / 2``.
    n : int
        Dimension of the positions, 2 or more; for ``n > 2`` the x-y projection is drawn and the
        x-axis label (or corner text) says so.
    bounds : (xmin, xmax, ymin, ymax) or None
        The view in metres. The shorter side is widened about its centre so that the view is square
        (one metre is the same number of pixels both ways). ``None``: the first frame fits the view
        to its positions and goals with a margin of ``R`` and keeps it until :meth:`reset`.
    size : int, default 512
        The frame is ``size x size`` pixels; line widths and fonts scale with it.
    colors : sequence of colours, optional
        matplotlib colours of the agents, cycled if fewer than ``N`` are given; by default
        :func:`agent_palette` (a distinct colour per agent, never the red of a collision).
    trail : int, default 50
        How many past positions (the current one included) each agent's trail shows; 0 for none.
    axes : bool or None, default None
        Draw axes with ticks in metres, a grid, a header with the time and a legend around a
        smaller view. ``None``: when ``size >= MIN_DECORATED_SIZE``.
    labels : bool or None, default None
        Write each agent's number ``1 ... N`` on (or, when the disk is too small, beside) its disk.
        ``None``: when ``N <= LABEL_MAX_AGENTS``.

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
        axes: bool | None = None,
        labels: bool | None = None,
    ) -> None:
        self.R = checks.positive("R", R)
        self.r = checks.positive("r", r)
        self.n = checks.integer("n", n, 2, note="(the paper uses 2 or 3)")
        self.size = checks.integer("size", size, 16, note="(pixels)")
        self.trail = checks.integer("trail", trail, 0, note="(0 draws no trail)")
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
        self.decorated = self.size >= MIN_DECORATED_SIZE if axes is None else bool(axes)
        self._labels_wanted = labels

        Figure, FigureCanvasAgg = _matplotlib()
        from matplotlib.colors import to_rgba_array

        self._palette: np.ndarray | None = None  # None: agent_palette(N)
        if colors is not None:
            palette = list(colors)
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
        self._scale = self.size / 512
        self._ax = self._fig.add_axes(self._axes_rect())
        self._ax.set_autoscale_on(False)
        self._ax.set_facecolor("white")
        if self.decorated:
            self._decorate()
        else:
            self._ax.set_axis_off()
            self._text = self._ax.text(
                0.015,
                0.985,
                "",
                transform=self._ax.transAxes,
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
        self._labels: list[str] = []  # agent numbers, drawn as cached glyph bitmaps
        self._sprites: dict[str, np.ndarray] = {}
        self._labels_inside = True
        self._label_px = 10.0
        self._background: Any = None  # pixels of the static part, saved by the first frame of a view
        self._history: deque[np.ndarray] = deque(maxlen=max(self.trail, 1))
        self._human: tuple[Any, Any] | None = None  # (pyplot figure, image) of show()
        if self._bounds is not None:
            self._apply_bounds()

    # ------------------------------------------------------------------ layout

    def _axes_rect(self) -> tuple[float, float, float, float]:
        """The view's square in figure fractions, on whole pixels so that a metre is square."""
        if not self.decorated:
            return (0.0, 0.0, 1.0, 1.0)
        S = self.size
        top, bottom, left = round(0.075 * S), round(0.075 * S), round(0.1 * S)
        side = S - top - bottom
        return (left / S, bottom / S, side / S, side / S)

    def _decorate(self) -> None:
        """Ticks, axis labels, grid, the header's time text and the legend of the marks."""
        from matplotlib.lines import Line2D

        ax, s = self._ax, self._scale
        small = max(5.0, 7.5 * s)
        ax.tick_params(labelsize=small, length=3 * s, width=0.6 * s, pad=1.5 * s)
        xlabel = "x (m)" if self.n == 2 else f"x (m)    [x-y projection of n = {self.n} positions]"
        ax.set_xlabel(xlabel, fontsize=small, labelpad=1.0 * s)
        ax.set_ylabel("y (m)", fontsize=small, labelpad=1.0 * s)
        ax.grid(True, lw=0.5 * s, color="#d8d8d8", zorder=0)
        ax.set_axisbelow(True)
        for spine in ax.spines.values():
            spine.set_linewidth(0.7 * s)
            spine.set_color("#606060")
        x0, _, w, h = self._axes_rect()
        top = 1.0 - (self._axes_rect()[1] + h)
        self._text = self._fig.text(
            x0,
            1.0 - top / 2,
            "",
            ha="left",
            va="center",
            fontsize=max(5.0, 10.0 * s),
            color="#101010",
            family="monospace",
            weight="bold",
        )
        grey = "#9a9a9a"
        ms = max(3.0, 7.0 * s)
        handles = [
            Line2D([], [], ls="none", marker="o", ms=ms, mfc=grey, mec=AGENT_EDGE, mew=0.7 * s),
            Line2D([], [], ls="none", marker="o", ms=ms * 1.3, mfc="none", mec=grey, mew=0.7 * s),
            Line2D([], [], ls="none", marker="x", ms=ms * 0.8, mec=grey, mew=1.2 * s),
            Line2D([], [], color=grey, lw=1.3 * s),
            Line2D([], [], ls="none", marker="o", ms=ms, mfc=COLLIDED_FACE, mec=COLLIDED_EDGE, mew=1.2 * s),
        ]
        names = [
            f"agent, radius r/2 = {self.r / 2:g} m",
            f"sensing R = {self.R:g} m",
            "goal",
            "trail",
            "collided",
        ]
        self._fig.legend(
            handles,
            names,
            loc="center right",
            bbox_to_anchor=(x0 + w, 1.0 - top / 2),
            ncol=3,
            fontsize=max(4.5, 6.5 * s),
            frameon=False,
            handlelength=1.4,
            handletextpad=0.4,
            columnspacing=0.9,
            labelspacing=0.25,
            borderaxespad=0.0,
            borderpad=0.0,
        )

    # ------------------------------------------------------------------ geometry

    @property
    def bounds(self) -> tuple[float, float, float, float] | None:
        """The square view ``(xmin, xmax, ymin, ymax)`` in metres; ``None`` until fitted."""
        return self._bounds

    @property
    def history_length(self) -> int:
        """How many positions the trails currently hold (at most ``trail``)."""
        return len(self._history) if self.trail else 0

    @property
    def view_pixels(self) -> tuple[int, int, int, int]:
        """The pixels of the view (inside the axes) as ``(top, left, bottom, right)``, bottom and
        right exclusive: ``frame[top:bottom, left:right]``. The whole frame when not decorated."""
        x0, y0, w, h = (v * self.size for v in self._axes_rect())
        return (round(self.size - y0 - h), round(x0), round(self.size - y0), round(x0 + w))

    def to_pixel(self, q: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(row, col)`` of positions ``q`` (shape ``(..., n)`` or ``(..., 2)``).

        Row 0 is the top of the frame. Only the x-y components are used. The view must be known
        (``bounds`` given, or one frame drawn).
        """
        if self._bounds is None:
            raise RuntimeError("the view is not fitted yet: pass bounds or draw a frame first")
        xmin, xmax, ymin, ymax = self._bounds
        x0, y0, w, h = (v * self.size for v in self._axes_rect())
        q = np.asarray(q, dtype=float)
        col = x0 + (q[..., 0] - xmin) / (xmax - xmin) * w
        row = self.size - y0 - (q[..., 1] - ymin) / (ymax - ymin) * h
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
        self._background = None
        self._style_labels()

    def _disk_pixels(self) -> float:
        """Radius of an agent's disk in pixels in the current view."""
        xmin, xmax = self._bounds[:2]
        return self.r / 2 / (xmax - xmin) * self._axes_rect()[2] * self.size

    # ------------------------------------------------------------------ artists

    def _build(self, N: int) -> None:
        """(Re)create the artists for ``N`` agents; runs on the first frame and when ``N`` changes."""
        from matplotlib.collections import EllipseCollection, LineCollection
        from matplotlib.colors import to_rgba_array

        for artist in self._artists:
            artist.remove()
        self._history.clear()
        ax, s = self._ax, self._scale
        if self._palette is None:
            colors = to_rgba_array(agent_palette(N))
        else:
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
        show = N <= LABEL_MAX_AGENTS if self._labels_wanted is None else self._labels_wanted
        self._labels = [str(i + 1) for i in range(N)] if show else []
        self._N = N
        if self._bounds is not None:
            self._style_labels()

    def _style_labels(self) -> None:
        """Size the agent numbers for the current view: inside the disks when they fit, else beside."""
        self._sprites.clear()
        if not self._labels or self._bounds is None:
            return
        rho = self._disk_pixels()
        digits = len(self._labels[-1])
        # the number's box, about 0.62 x 0.75 of the font size per digit, must fit in the disk
        inside_px = 2 * rho / math.hypot(0.62 * digits, 0.75)
        self._labels_inside = inside_px >= 7.5
        if self._labels_inside:
            self._label_px = min(inside_px, 13.0 * self._scale)
        else:
            self._label_px = max(8.0, 10.0 * self._scale)

    def _sprite(self, text: str) -> np.ndarray:
        """Coverage (H, W) in [0, 1] of ``text`` in bold at the label size, cropped to its ink."""
        sprite = self._sprites.get(text)
        if sprite is None:
            from matplotlib.font_manager import FontProperties, findfont, get_font

            font = get_font(findfont(FontProperties(family="DejaVu Sans", weight="bold")))
            font.clear()
            font.set_size(self._label_px * 72 / DPI, DPI)
            font.set_text(text, 0.0)
            font.draw_glyphs_to_bitmap(antialiased=True)
            image = np.asarray(font.get_image(), dtype=float) / 255.0
            rows, cols = np.flatnonzero(image.any(axis=1)), np.flatnonzero(image.any(axis=0))
            if rows.size:
                image = image[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
            sprite = self._sprites[text] = image
        return sprite

    def _stamp_labels(self, rgb: np.ndarray, xy: np.ndarray, faces: np.ndarray) -> None:
        """Blend the agent numbers into ``rgb`` (in place), clipped to the view."""
        if self._labels_inside:  # black on light disks, white on dark ones
            ink = np.where(_luminance(faces) > 0.55, 0.0, 255.0)[:, None].repeat(3, axis=1)
        else:
            ink = self._colors[:, :3] * 0.7 * 255.0
        centres = self.to_pixel(xy)
        top, left, bottom, right = self.view_pixels
        pad = self._disk_pixels() * 0.72 + 1.0
        for i, text in enumerate(self._labels):
            if not np.all(np.isfinite(centres[i])):
                continue
            sprite = self._sprite(text)
            sh, sw = sprite.shape
            if self._labels_inside:
                r0, c0 = round(centres[i, 0] - sh / 2), round(centres[i, 1] - sw / 2)
            else:  # above and to the right of the disk
                r0, c0 = round(centres[i, 0] - pad - sh), round(centres[i, 1] + pad)
            r1, c1 = r0 + sh, c0 + sw
            ra, ca, rb, cb = max(r0, top), max(c0, left), min(r1, bottom), min(c1, right)
            if ra >= rb or ca >= cb:
                continue
            alpha = sprite[ra - r0 : rb - r0, ca - c0 : cb - c0, None]
            patch = rgb[ra:rb, ca:cb]
            patch[...] = np.rint(patch * (1.0 - alpha) + ink[i] * alpha).astype(np.uint8)

    # ------------------------------------------------------------------ API

    def reset(self) -> None:
        """Forget the trails and, if the view was fitted automatically, the view too.

        Call it at the start of each episode; the next frame then starts fresh trails (and re-fits
        the view when no ``bounds`` were given).
        """
        self._history.clear()
        if self._fixed_bounds is None:
            self._bounds = None
            self._background = None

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
            Time (s), written as ``t = 12.3 s`` in the header (or the upper-left corner).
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
        if self.n > 2 and not self.decorated:  # a decorated frame says so under the x axis
            lines.append(f"x-y projection (n = {self.n})")
        self._text.set_text("\n".join(lines))
        self._text.set_visible(bool(lines))
        rgb = self._draw()
        if self._labels:
            self._stamp_labels(rgb, xy, faces)
        return rgb

    def _draw(self) -> np.ndarray:
        """Restore the static part (drawing it first if the view is new), draw the moving artists."""
        dynamic = [*self._artists, self._text]
        if self._background is None:
            shown = [a.get_visible() for a in dynamic]
            for artist in dynamic:
                artist.set_visible(False)
            self._canvas.draw()
            self._background = self._canvas.copy_from_bbox(self._fig.bbox)
            for artist, visible in zip(dynamic, shown, strict=True):
                artist.set_visible(visible)
        else:
            self._canvas.restore_region(self._background)
        for artist in dynamic:
            if artist.get_visible():
                artist.draw(self._canvas.get_renderer())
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


def _checked_frames(frames: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
    """The frames, each checked against the first one's shape."""
    shape = None
    for k, frame in enumerate(frames):
        arr = _check_frame(frame, shape, k)
        shape = arr.shape
        yield arr


def write_video(
    frames: Sequence[np.ndarray] | Iterable[np.ndarray],
    path: str | os.PathLike[str],
    fps: int = 20,
    progress: bool = True,
    total: int | None = None,
    colors: int = GIF_COLORS,
) -> Path:
    """Write frames to a GIF that loops forever (``.gif``) or to an H.264 MP4 (``.mp4``).

    Frames are consumed one at a time, so a generator that renders them as it goes (see
    :func:`episode_frames`) keeps memory low and the progress bar then tracks the rendering too.

    A GIF gets one palette of at most ``colors`` colours for all frames, taken from frames spread
    over the sequence (for an iterator without a length, from its first frames) plus white, black
    and the collision reds; each pixel takes the nearest of them (no dithering, so flat areas stay
    flat), and each frame stores only the box of pixels that changed, with the unchanged ones in it
    transparent. Identical consecutive frames are merged (their delays add up, so the timing is
    kept).

    Parameters
    ----------
    frames : sequence or iterable of numpy.ndarray
        RGB frames, each ``(H, W, 3)`` uint8 and all of one shape, such as
        :meth:`SwarmRenderer.frame` returns. An iterable is consumed once.
    path : str or path-like
        Output file; its suffix picks the format. Missing parent folders are created. The file is
        written under a temporary name and renamed at the end, so a failure leaves no file.
    fps : int, default 20
        Frames per second. A GIF stores delays in hundredths of a second, and many viewers slow
        down delays below 0.02 s, so keep ``fps <= 50`` for GIFs, ideally a divisor of 100.
    progress : bool, default True
        Show a tqdm progress bar on stderr while the frames are consumed.
    total : int, optional
        Number of frames, for the progress bar, when ``frames`` has no ``len``.
    colors : int, default :data:`GIF_COLORS`
        Most colours of the GIF palette, 2 ... 255 (fewer colours, smaller file). Ignored for MP4.

    Returns
    -------
    pathlib.Path
        The written file.

    Raises
    ------
    ValueError
        If the suffix is not ``.gif`` or ``.mp4``, ``fps`` is not positive, ``colors`` is out of
        range, there is no frame, or a frame is not an (H, W, 3) uint8 array of the first frame's
        shape.
    ImportError
        For ``.gif`` if Pillow is missing, for ``.mp4`` if imageio or imageio-ffmpeg is missing (the
        message says to install ``imageio-ffmpeg`` or to write a ``.gif``).
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"cannot write {out.name!r}: the suffix must be .gif or .mp4, got {out.suffix!r}")
    fps = checks.positive("fps", fps)
    colors = checks.integer("colors", colors, 2, 255)
    if suffix == ".mp4":
        try:
            import imageio.v2 as iio2
            import imageio_ffmpeg  # noqa: F401
        except ImportError as exc:
            raise ImportError(
                "writing .mp4 needs imageio and imageio-ffmpeg: install them with "
                "`pip install imageio imageio-ffmpeg`, or write a .gif instead"
            ) from exc
    else:
        try:
            from PIL import Image  # noqa: F401
        except ImportError as exc:
            raise ImportError(f"writing a GIF needs Pillow; {_INSTALL_HINT}") from exc

    from tqdm.auto import tqdm

    if total is None and isinstance(frames, Sized):
        total = len(frames)
    sample = _palette_sample(frames) if suffix == ".gif" and isinstance(frames, Sequence) else None
    bar = tqdm(
        _checked_frames(frames),
        total=total,
        disable=not progress,
        unit="frame",
        desc=f"writing {out.name}",
        leave=False,
        dynamic_ncols=True,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(f".{out.stem}.part{suffix}")
    try:
        if suffix == ".mp4":
            _write_mp4(iter(bar), part, fps, iio2)
        else:
            _write_gif(iter(bar), part, fps, int(colors), sample)
        os.replace(part, out)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    finally:
        bar.close()
    return out


def _palette_sample(frames: Sequence[np.ndarray]) -> list[np.ndarray] | None:
    """Up to six frames spread over ``frames`` (valid ones only), to build a GIF's palette from."""
    if len(frames) == 0:
        return None
    picks = sorted({round(k * (len(frames) - 1) / 5) for k in range(6)})
    sample = [np.asarray(frames[k]) for k in picks]
    shape = np.shape(frames[0])
    if not all(f.dtype == np.uint8 and f.ndim == 3 and f.shape == shape and f.shape[2] == 3 for f in sample):
        return None  # the checks of the frames will say what is wrong
    return sample


def _write_mp4(frames: Iterator[np.ndarray], path: Path, fps: float, iio2: Any) -> None:
    first = next(frames, None)
    if first is None:
        raise ValueError("frames is empty: write_video needs at least one frame")
    with iio2.get_writer(
        path, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=16
    ) as writer:
        writer.append_data(first)
        for frame in frames:
            writer.append_data(frame)


#: Colours every GIF palette keeps: white, black, the collision reds, the agents' outline.
_GIF_FIXED = np.array(
    [[255, 255, 255], [0, 0, 0], [255, 0, 0], [122, 0, 0], [32, 32, 32]],
    dtype=np.uint8,
)


def _gif_palette(sample: list[np.ndarray], colors: int) -> np.ndarray:
    """A palette (K, 3) uint8 with K <= ``colors``: median cut of ``sample``, plus :data:`_GIF_FIXED`."""
    from PIL import Image

    fixed = _GIF_FIXED[: max(0, min(len(_GIF_FIXED), colors - 1))]
    mosaic = Image.fromarray(np.concatenate(sample, axis=0))
    quantized = mosaic.quantize(colors=colors - len(fixed), method=Image.Quantize.MEDIANCUT)
    used = len(quantized.getcolors(maxcolors=256) or ())
    found = np.asarray(quantized.getpalette()[: 3 * used], dtype=np.uint8).reshape(-1, 3)
    palette = np.concatenate([fixed, found])
    _, keep = np.unique(palette, axis=0, return_index=True)
    return palette[np.sort(keep)][:colors]


def _nearest_lut(palette: np.ndarray, bits: int = 5) -> np.ndarray:
    """Index of the nearest palette colour for every cell of a ``2**bits`` RGB cube."""
    levels = 1 << bits
    step = 256 // levels
    axis = np.arange(levels) * step + step // 2
    cube = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 1, 3).astype(np.int32)
    pal = palette.astype(np.int32)[None]
    lut = np.empty(cube.shape[0], dtype=np.uint8)
    for start in range(0, cube.shape[0], 4096):
        chunk = cube[start : start + 4096]
        lut[start : start + 4096] = np.argmin(((chunk - pal) ** 2).sum(axis=-1), axis=1)
    return lut.reshape(levels, levels, levels)


def _write_gif(
    frames: Iterator[np.ndarray], path: Path, fps: float, colors: int, sample: list[np.ndarray] | None
) -> None:
    from PIL import Image

    head: list[np.ndarray] = []
    if sample is None:  # an iterator: take the palette from its first frames
        for frame in frames:
            head.append(frame)
            if len(head) == 10:
                break
        if not head:
            raise ValueError("frames is empty: write_video needs at least one frame")
        sample = [head[0], head[len(head) // 2], head[-1]]
    palette = _gif_palette(sample, colors)
    lut = _nearest_lut(palette)
    flat = palette.ravel().tolist()

    def indexed(frame: np.ndarray) -> Image.Image:
        shifted = frame >> 3
        image = Image.fromarray(lut[shifted[..., 0], shifted[..., 1], shifted[..., 2]], mode="P")
        image.putpalette(flat)
        return image

    stream = (indexed(f) for f in itertools.chain(head, frames))
    first = next(stream, None)
    if first is None:
        raise ValueError("frames is empty: write_video needs at least one frame")
    first.save(
        path,
        format="GIF",
        save_all=True,
        append_images=stream,
        duration=round(1000.0 / fps),
        loop=0,
        optimize=True,
        disposal=1,
    )


def episode_frames(
    env: Any,
    policy: Any,
    observations: Any,
    every: int = 1,
    steps: int | None = None,
    on_step: Any = None,
) -> Iterator[np.ndarray]:
    """Frames of one episode of a parallel env, rendered as it runs: a generator for :func:`write_video`.

    ``env`` must have been reset (``observations`` is what ``reset`` returned) and have
    ``render_mode="rgb_array"``. Yields the first frame, then one every ``every`` steps while the
    episode lasts (and, with ``steps``, for at most that many steps); the final state is always the
    last frame. ``policy(observations)`` gives the actions. ``on_step(step, observations, rewards,
    terminations, truncations, infos)``, if given, is called after each step (to count collisions,
    say).
    """
    every = max(1, int(every))
    yield env.render()
    step = 0
    while env.agents and (steps is None or step < steps):
        observations, rewards, terms, truncs, infos = env.step(policy(observations))
        step += 1
        if on_step is not None:
            on_step(step, observations, rewards, terms, truncs, infos)
        if step % every == 0:
            yield env.render()
    if step % every:  # the final state too
        yield env.render()


def record_episode(
    env: Any,
    policy: Any,
    observations: Any,
    path: str | os.PathLike[str],
    every: int = DEFAULT_EVERY,
    steps: int | None = None,
    fps: int = 20,
    progress: bool = True,
) -> tuple[Path, int, int]:
    """Run one episode of ``env`` (reset, ``render_mode="rgb_array"``) under ``policy`` and write it
    to ``path`` with :func:`write_video`, rendering as it goes (the progress bar covers both).

    Returns ``(path, steps taken, collision agent-steps)``, the last counting agent-steps with a
    positive ``info["cost"]``.
    """
    every = max(1, int(every))
    counts = {"steps": 0, "collisions": 0}

    def note(step, _obs, _rewards, _terms, _truncs, infos):
        counts["steps"] = step
        counts["collisions"] += sum(info["cost"] > 0 for info in infos.values())

    max_cycles = env.unwrapped.max_cycles
    limit = max_cycles if steps is None else min(steps, max_cycles)
    frames = episode_frames(env, policy, observations, every=every, steps=steps, on_step=note)
    out = write_video(frames, path, fps=fps, progress=progress, total=2 + limit // every)
    return out, counts["steps"], counts["collisions"]
