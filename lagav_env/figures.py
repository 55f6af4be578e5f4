"""Figures of a recorded run: the paper's Fig. 3 and a diagnostics summary.

Both functions draw on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, never through
``pyplot``: they work headless (no display, no ``DISPLAY``) and leave the global backend alone.
matplotlib is an optional dependency (``pip install lagav_env[render]``) and is imported only when
a figure is drawn.
"""

from __future__ import annotations

import math
import os
import string
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lagav_env import paper

if TYPE_CHECKING:
    from lagav_env.rollout import Trajectory

#: Colour of the paper's odd agents 1, 3, ..., 11 (0-based even indices).
ODD_AGENT_COLOR = "#8b0000"
#: Colour of the paper's even agents 2, 4, ..., 12 (0-based odd indices).
EVEN_AGENT_COLOR = "#006400"
#: Resolution of the saved images, dots per inch.
DPI = 110


def _matplotlib() -> tuple[Any, Any]:
    """``(Figure, FigureCanvasAgg)``, or an ImportError that says how to install matplotlib."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            "lagav_env.figures needs matplotlib; install it with `pip install lagav_env[render]`"
        ) from exc
    return Figure, FigureCanvasAgg


def _new_figure(figsize: tuple[float, float]) -> Any:
    Figure, FigureCanvasAgg = _matplotlib()
    fig = Figure(figsize=figsize, facecolor="white", layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt = out.suffix.lstrip(".").lower() or "png"
    fig.savefig(out, format=fmt, dpi=DPI, facecolor="white")
    return out


def _seconds(value: float) -> str:
    """A time for a title: ``300 s``, ``0.5 s``."""
    return f"{value:g} s"


def agent_colors(N: int) -> list[str]:
    """Fig. 3's colours: the paper's odd agents (0-based even index) dark red, even agents dark green.

    Parameters
    ----------
    N : int
        Number of agents.

    Returns
    -------
    list of str
        One colour per agent.
    """
    return [ODD_AGENT_COLOR if i % 2 == 0 else EVEN_AGENT_COLOR for i in range(N)]


def _check_positions(traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(traj.t, dtype=float)
    q = np.asarray(traj.q, dtype=float)
    goals = np.asarray(traj.goals, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"traj.t must be a non-empty 1-D array, got shape {t.shape}")
    if q.ndim != 3 or q.shape[0] != t.size:
        raise ValueError(f"traj.q must have shape (T, N, n) with T = {t.size}, got {q.shape}")
    if q.shape[2] < 2:
        raise ValueError(f"plotting needs positions of dimension n >= 2, got n = {q.shape[2]}")
    if goals.shape != q.shape:
        raise ValueError(f"traj.goals must have the shape of traj.q {q.shape}, got {goals.shape}")
    return t, q, goals


def _window_mask(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """Samples with ``start <= t <= end``, up to rounding of the recorded times."""
    tol = 1e-9 * max(1.0, abs(start), abs(end))
    return (t >= start - tol) & (t <= end + tol)


def _agent_list(numbers: Sequence[int]) -> str:
    """``1, 3, ..., 11`` for a long list, ``1, 3, 5`` for a short one."""
    numbers = list(numbers)
    if len(numbers) > 4:
        return f"{numbers[0]}, {numbers[1]}, ..., {numbers[-1]}"
    return ", ".join(str(k) for k in numbers)


def _panel_samples(t: np.ndarray, windows: np.ndarray) -> list[tuple[np.ndarray, str]]:
    """For each panel, the indices of the samples it draws and its title."""
    t_end = float(t[-1])
    tol = 1e-9 * max(1.0, abs(t_end))
    out = []
    for k in range(len(windows)):
        letter = string.ascii_lowercase[k]
        if k == 0:
            start = end = float(windows[0])
            title = f"({letter}) t = {_seconds(end)}"
            idx = np.array([int(np.argmin(np.abs(t - start)))])
        else:
            start, end = float(windows[k - 1]), float(windows[k])
            title = f"({letter}) t ∈ [{_seconds(start)}, {_seconds(end)}]"
            idx = np.flatnonzero(_window_mask(t, start, end))
            if idx.size == 0:  # the window lies wholly after the run (or between two samples)
                idx = np.array([int(np.argmin(np.abs(t - min(end, t_end))))])
        if end > t_end + tol:
            title += f" (run ends at {_seconds(t_end)})"
        out.append((idx, title))
    return out


def _fit_limits(
    boxes: np.ndarray, r: float, lim: float | None
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Common x and y limits holding every box ``(xmin, ymin, xmax, ymax)`` with a margin."""
    lo, hi = boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)
    span = float(np.max(hi - lo)) if np.all(np.isfinite(hi - lo)) else 0.0
    margin = r / 2 + max(0.06 * span, r / 2)  # the circles, then room for the labels
    lo, hi = lo - margin, hi + margin
    if lim is not None:  # the paper's frame, widened where the data go beyond it
        lo, hi = np.minimum(lo, -lim), np.maximum(hi, lim)
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def _place_labels(
    ends: np.ndarray,
    sizes: np.ndarray,
    rho: float,
    xlim: tuple[float, float],
    ylim: tuple[float, float],
    obstacles: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Centres of label boxes next to circles, greedily avoiding each other, circles and trails.

    Parameters
    ----------
    ends : (N, 2)
        Circle centres (m); the label of agent ``i`` goes just outside circle ``i``.
    sizes : (N, 2)
        Half-width and half-height of each label's box (m).
    rho : float
        Circle radius (m).
    xlim, ylim : pair of float
        The panel; boxes should stay inside it.
    obstacles : (M, 2)
        Points that labels should not cover (trail samples, goals).

    Returns
    -------
    centres : (N, 2)
        Box centres (m).
    far : (N,) bool
        Labels placed on the outer ring, which get a leader line to their circle.
    """
    N = len(ends)
    angles = np.deg2rad(np.arange(16) * 22.5 + 45.0)  # upper right first
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    gx, gy = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 3))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)  # sample points of a box, in half-sizes
    finite = np.all(np.isfinite(ends), axis=1)
    crowd = np.array(
        [
            np.sum(np.linalg.norm(ends[finite] - e, axis=1) < 4 * rho + 2 * sizes[i].max())
            for i, e in enumerate(ends)
        ]
    )
    order = np.argsort(-crowd, kind="stable")
    placed: list[tuple[np.ndarray, np.ndarray]] = []  # (centre, half-size) of the labels so far
    centres = np.array(ends, dtype=float)
    far = np.zeros(N, dtype=bool)
    area_scale = np.prod(sizes.max(axis=0)) * 4
    for i in order:
        if not finite[i]:
            continue
        hw, hh = sizes[i]
        cands, ring = [], []
        for level, gap in enumerate((0.25 * rho, 1.6 * rho + 2 * hh)):
            d = rho + gap + np.abs(u[:, 0]) * hw + np.abs(u[:, 1]) * hh
            cands.append(ends[i] + u * d[:, None])
            ring.append(np.full(len(u), level))
        cand, level = np.concatenate(cands), np.concatenate(ring)
        pts = cand[:, None, :] + grid[None] * np.array([hw, hh])  # (C, 15, 2)
        cost = 0.6 * level + 0.02 * (np.arange(len(cand)) % len(u)) / len(u)
        # outside the panel
        outside = (
            (pts[..., 0] < xlim[0])
            | (pts[..., 0] > xlim[1])
            | (pts[..., 1] < ylim[0])
            | (pts[..., 1] > ylim[1])
        )
        cost = cost + 20.0 * outside.mean(axis=1)
        # on a circle (the own one included)
        d_circ = np.linalg.norm(pts[:, :, None, :] - ends[finite][None, None], axis=-1)
        cost = cost + 4.0 * (d_circ < rho * 1.05).any(axis=2).mean(axis=1)
        # on another label
        for c, s in placed:
            ox = np.clip(
                np.minimum(cand[:, 0] + hw, c[0] + s[0]) - np.maximum(cand[:, 0] - hw, c[0] - s[0]), 0, None
            )
            oy = np.clip(
                np.minimum(cand[:, 1] + hh, c[1] + s[1]) - np.maximum(cand[:, 1] - hh, c[1] - s[1]), 0, None
            )
            cost = cost + 12.0 * ox * oy / area_scale + 3.0 * (ox * oy > 0)
        # nearer another agent's circle than its own: the reader would pair it with the wrong one
        others = finite.copy()
        others[i] = False
        if others.any():
            d_own = np.linalg.norm(cand - ends[i], axis=1)
            d_other = np.linalg.norm(cand[:, None] - ends[others][None], axis=-1).min(axis=1)
            cost = cost + 2.0 * np.clip((d_own - d_other) / rho + 0.75, 0.0, 2.0)
        # on a trail or a goal
        if obstacles.size:
            inside = (np.abs(obstacles[None, :, 0] - cand[:, None, 0]) < hw) & (
                np.abs(obstacles[None, :, 1] - cand[:, None, 1]) < hh
            )
            cost = cost + 0.25 * np.minimum(inside.sum(axis=1), 8)
        best = int(np.argmin(cost))
        centres[i], far[i] = cand[best], level[best] > 0
        placed.append((cand[best], sizes[i]))
    return centres, far


def plot_fig3(
    traj: Trajectory,
    r: float,
    path: str | os.PathLike[str],
    windows: Sequence[float] = paper.FIG3_WINDOWS,
    colors: Sequence[Any] | None = None,
    labels: Sequence[str] | None = None,
    lim: float | None = None,
    note: str | None = None,
) -> Path:
    """Draw a run the way the paper's Fig. 3 does and save it.

    Panel (a) shows the positions at ``windows[0]``; panel ``k >= 1`` shows every recorded sample
    with ``windows[k-1] <= t <= windows[k]`` as one line per agent, from a dot at the window's start.
    Each panel marks the positions at the end of its window by circles of radius ``r / 2`` (two
    circles overlap exactly when the pair is closer than ``r``), the goals at that time by small
    crosses, and writes each agent's number next to its circle, where its trail ends; the labels
    are placed so as not to cover each other, the circles or the trails where that can be helped
    (a label pushed further out gets a thin leader line). A legend above the panels explains the
    colours and marks. All panels share one frame, fitted to everything drawn with a margin and
    equal scales on both axes, so no trail is cut off. Panels are laid out two per row, so the
    default windows give the paper's 4 x 2 grid.

    A window that ends after the run is clipped to the last sample and says so in its title; a
    window that starts after the run shows the final state. For ``n > 2`` the x-y projection is
    drawn and the title says so.

    Parameters
    ----------
    traj : Trajectory
        A recorded run (only ``t``, ``q`` and ``goals`` are read).
    r : float
        Avoidance radius (m); the circles have radius ``r / 2``.
    path : str or path-like
        Where to save the figure; the format follows the suffix (PNG if there is none).
    windows : sequence of float, default :data:`lagav_env.paper.FIG3_WINDOWS`
        Non-decreasing window ends (s): ``windows[0]`` is the snapshot of panel (a).
    colors : sequence of colours, optional
        One matplotlib colour per agent; by default :func:`agent_colors` (the paper's two teams:
        odd agents dark red, even agents dark green).
    labels : sequence of str, optional
        Agent labels written in every panel; by default the paper's numbers ``1 ... N``.
    lim : float or None, default None
        ``None`` fits the frame to the data. A number asks for at least ``[-lim, lim]`` metres on
        both axes (the paper's frame is 30), widened where the data go beyond it.
    note : str, optional
        Text set in a box below the panels, in a monospaced font; it may hold several lines
        (a comparison with the paper's account, say). Lines longer than 110 characters are wrapped.

    Returns
    -------
    pathlib.Path
        The saved file.

    Raises
    ------
    ValueError
        If the arrays, ``r``, ``windows``, ``colors``, ``labels`` or ``lim`` are malformed.
    ImportError
        If matplotlib is not installed.
    """
    t, q, goals = _check_positions(traj)
    N, n = q.shape[1], q.shape[2]
    r = float(r)
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"r must be a finite positive radius, got {r!r}")
    windows = np.asarray(windows, dtype=float)
    if windows.ndim != 1 or windows.size < 1:
        raise ValueError("windows must hold at least one time")
    if not np.all(np.isfinite(windows)) or np.any(np.diff(windows) < 0):
        raise ValueError(f"windows must be finite and non-decreasing, got {windows.tolist()}")
    if len(windows) > len(string.ascii_lowercase):
        raise ValueError(f"at most {len(string.ascii_lowercase)} panels, got {len(windows)}")
    paper_colours = colors is None
    colors = agent_colors(N) if colors is None else list(colors)
    if len(colors) != N:
        raise ValueError(f"colors must give one colour per agent ({N}), got {len(colors)}")
    labels = [str(i + 1) for i in range(N)] if labels is None else [str(s) for s in labels]
    if len(labels) != N:
        raise ValueError(f"labels must give one label per agent ({N}), got {len(labels)}")
    if lim is not None and not (math.isfinite(lim) and lim > 0):
        raise ValueError(f"lim must be a finite positive half-width or None, got {lim!r}")

    from matplotlib import patheffects
    from matplotlib.collections import PatchCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    xy, goals_xy = q[:, :, :2], goals[:, :, :2]
    panels = _panel_samples(t, windows)
    boxes = []
    for idx, _ in panels:
        pts = np.concatenate([xy[idx].reshape(-1, 2), goals_xy[idx[-1]]])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if pts.size:
            boxes.append(np.concatenate([pts.min(axis=0), pts.max(axis=0)]))
    boxes_arr = np.array(boxes) if boxes else np.array([[-1.0, -1.0, 1.0, 1.0]])
    xlim, ylim = _fit_limits(boxes_arr, r, lim)
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])

    note_lines: list[str] = []
    if note:
        for line in str(note).splitlines():
            indent = len(line) - len(line.lstrip())
            note_lines += textwrap.wrap(line, 110, subsequent_indent=" " * (indent + 2)) or [""]
    n_panels = len(windows)
    n_rows, n_cols = math.ceil(n_panels / 2), min(2, n_panels)
    panel_w = 4.4
    panel_h = min(max(panel_w * aspect, 2.2), 6.0) + 0.45
    note_h = 0.16 * len(note_lines) + 0.3 if note_lines else 0.0
    key_h = 0.55 if n_cols > 1 else 0.95
    fig = _new_figure((panel_w * n_cols + 0.5, panel_h * n_rows + key_h + 0.45 + note_h))
    ratios = [key_h] + [panel_h] * n_rows + ([note_h] if note_lines else [])
    grid = fig.add_gridspec(len(ratios), n_cols, height_ratios=ratios)
    axes = []
    for k in range(n_panels):
        share = axes[0] if axes else None
        axes.append(fig.add_subplot(grid[1 + k // n_cols, k % n_cols], sharex=share, sharey=share))

    label_font = {"fontsize": 8, "fontweight": "bold"}
    halo = [patheffects.withStroke(linewidth=2.2, foreground="white")]
    panel_data = []
    for k, (ax, (idx, title)) in enumerate(zip(axes, panels, strict=True)):
        last = idx[-1]
        if idx.size > 1:
            for i in range(N):
                ax.plot(xy[idx, i, 0], xy[idx, i, 1], color=colors[i], lw=1.0, zorder=2)
            ax.scatter(xy[idx[0], :, 0], xy[idx[0], :, 1], s=9, c=colors, lw=0, zorder=3)
        circles = [Circle((xy[last, i, 0], xy[last, i, 1]), r / 2) for i in range(N)]
        ax.add_collection(
            PatchCollection(circles, facecolors="none", edgecolors=colors, linewidths=1.2, zorder=3)
        )
        ax.scatter(goals_xy[last, :, 0], goals_xy[last, :, 1], marker="x", s=22, c=colors, lw=1.0, zorder=4)
        ax.set_title(title, fontsize=9.5)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, lw=0.4, alpha=0.4)
        ax.tick_params(labelsize=8)
        if k % n_cols == 0:
            ax.set_ylabel(r"$y_i$ (m)", fontsize=9)
        else:
            ax.tick_params(labelleft=False)
        if k + n_cols >= n_panels:
            ax.set_xlabel(r"$x_i$ (m)", fontsize=9)
            ax.tick_params(labelbottom=True)
        else:
            ax.tick_params(labelbottom=False)
        step = max(1, idx.size // 150)
        trail = xy[idx[::step]].reshape(-1, 2)
        obstacles = np.concatenate([trail, goals_xy[last]])
        panel_data.append((ax, xy[last], obstacles[np.all(np.isfinite(obstacles), axis=1)]))

    handles: list[Any] = []
    if paper_colours:
        odd, even = list(range(1, N + 1, 2)), list(range(2, N + 1, 2))
        handles.append(Line2D([], [], color=ODD_AGENT_COLOR, lw=1.6, label=f"odd agents {_agent_list(odd)}"))
        if even:
            handles.append(
                Line2D([], [], color=EVEN_AGENT_COLOR, lw=1.6, label=f"even agents {_agent_list(even)}")
            )
    grey = "#555555"
    handles += [
        Line2D(
            [],
            [],
            ls="none",
            marker="o",
            ms=3.5,
            mfc=grey,
            mec="none",
            label="position at the window's start",
        ),
        Line2D(
            [],
            [],
            ls="none",
            marker="o",
            ms=9,
            mfc="none",
            mec=grey,
            mew=1.2,
            label=f"position at its end (circle of radius r/2 = {r / 2:g} m)",
        ),
        Line2D([], [], ls="none", marker="x", ms=5, mec=grey, mew=1.0, label="goal at the window's end"),
        Line2D(
            [],
            [],
            ls="none",
            marker="$7$",
            ms=7,
            mfc=grey,
            mec=grey,
            mew=0.3,
            label="agent number, at the trail's end",
        ),
    ]
    ax_key = fig.add_subplot(grid[0, :])
    ax_key.set_axis_off()
    ax_key.legend(
        handles=handles,
        loc="center",
        ncol=3 if n_cols > 1 else 2,
        fontsize=8,
        frameon=False,
        columnspacing=1.4,
    )
    suptitle = f"{N} agents: trajectories over the time windows of the paper's Fig. 3"
    if n > 2:
        suptitle += f" (x-y projection of an n = {n} run)"
    fig.suptitle(suptitle, fontsize=11)
    if note_lines:
        ax_note = fig.add_subplot(grid[n_rows + 1, :])
        ax_note.set_axis_off()
        ax_note.text(
            0.0,
            0.5,
            "\n".join(note_lines),
            transform=ax_note.transAxes,
            ha="left",
            va="center",
            family="monospace",
            fontsize=8,
            linespacing=1.35,
            bbox={"boxstyle": "round,pad=0.6", "facecolor": "#f4f4f4", "edgecolor": "#b0b0b0", "lw": 0.6},
        )
    # labels last: their boxes in metres need the panels' final size
    fig.draw_without_rendering()
    fig.set_layout_engine("none")  # keep that layout: the labels do not take part in it
    renderer = fig.canvas.get_renderer()
    probe = axes[0].text(0, 0, "", **label_font)
    extent: dict[str, tuple[float, float]] = {}
    for s in set(labels):
        probe.set_text(s)
        bb = probe.get_window_extent(renderer)
        extent[s] = (bb.width, bb.height)
    probe.remove()
    for ax, ends, obstacles in panel_data:
        per_px = (xlim[1] - xlim[0]) / ax.bbox.width  # metres per pixel, both axes
        sizes = np.array(
            [[(extent[s][0] / 2 + 1.5) * per_px, (extent[s][1] / 2 + 1.0) * per_px] for s in labels]
        )
        centres, far = _place_labels(ends, sizes, r / 2, xlim, ylim, obstacles)
        for i in range(N):
            if not np.all(np.isfinite(ends[i])):
                continue
            ax.text(
                centres[i, 0],
                centres[i, 1],
                labels[i],
                color=colors[i],
                ha="center",
                va="center",
                zorder=6,
                clip_on=True,
                path_effects=halo,
                **label_font,
            ).set_in_layout(False)
            if far[i]:  # a leader line from the circle to the label's box
                d = centres[i] - ends[i]
                unit = d / max(float(np.linalg.norm(d)), 1e-12)
                into_box = min(sizes[i, 0] / max(abs(unit[0]), 1e-12), sizes[i, 1] / max(abs(unit[1]), 1e-12))
                a, b = ends[i] + unit * r / 2, centres[i] - unit * into_box
                ax.plot([a[0], b[0]], [a[1], b[1]], color=colors[i], lw=0.6, alpha=0.8, zorder=5)[
                    0
                ].set_in_layout(False)
    return _save(fig, path)


#: Default arrival tolerance of :func:`plot_diagnostics` (m): ``lagav_env.reproduce.ARRIVAL_TOLERANCE``.
ARRIVAL_TOLERANCE = 0.5


def plot_diagnostics(
    traj: Trajectory,
    r: float,
    mu: np.ndarray,
    path: str | os.PathLike[str],
    barrier: float | None = None,
    tolerance: float = ARRIVAL_TOLERANCE,
    time_scale: str = "auto",
) -> Path:
    """Plot the safety, progress, energy and actuation record of a run against time and save it.

    Four stacked panels sharing the time axis:

    1. the smallest pair distance over each recording interval, with the avoidance radius ``r``
       and the overall minimum marked;
    2. each agent's distance to its goal ``||q_i - q*_i||`` (one line per agent, log scale when
       it spans more than two decades), with the arrival ``tolerance`` as a dashed line and each
       agent's first arrival marked by a dot and given in the legend;
    3. ``V(t)`` of eq. (18), and ``W = V + banks`` when the banks are not all zero, with ``V(0)``
       (and ``W(0)``) marked and written, and the certificate's ``barrier`` if given, with the
       margin between it and the start value (the certificate needs the margin positive);
    4. the largest ``||u_i|| / mu_i`` over each interval per agent (before the actuator limit), with
       the limit 1 marked.

    Panels 2 and 4 give each agent the same distinct colour (:func:`lagav_env.render.agent_palette`).

    Parameters
    ----------
    traj : Trajectory
        A recorded run (reads ``t``, ``V``, ``interval_min_distance``, ``interval_max_ratio``, and
        ``q``, ``goals`` and ``W`` where present).
    r : float
        Avoidance radius (m).
    mu : array_like, shape (N,)
        Actuation limits ``mu_i`` (N), used in the legend of panel 4.
    path : str or path-like
        Where to save the figure; the format follows the suffix (PNG if there is none).
    barrier : float, optional
        The right side of the certificate's inequality (eq. (17): ``(R + h)/2 - r``,
        :func:`lagav_env.certificate.barrier`), drawn as a line in panel 3.
    tolerance : float, default 0.5
        Arrival tolerance (m) drawn in panel 2.
    time_scale : {"auto", "linear", "symlog"}, default "auto"
        The time axis: ``"symlog"`` is linear up to 10 s and logarithmic beyond, so that the
        first minutes and the hours after them are both legible; ``"auto"`` picks it for runs
        longer than 1000 s.

    Returns
    -------
    pathlib.Path
        The saved file.

    Raises
    ------
    ValueError
        If the arrays, ``r``, ``mu``, ``barrier`` or ``tolerance`` are malformed.
    ImportError
        If matplotlib is not installed.
    """
    t = np.asarray(traj.t, dtype=float)
    V = np.asarray(traj.V, dtype=float)
    d_min = np.asarray(traj.interval_min_distance, dtype=float)
    ratio = np.asarray(traj.interval_max_ratio, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"traj.t must be a non-empty 1-D array, got shape {t.shape}")
    if V.shape != t.shape:
        raise ValueError(f"traj.V must have the shape of traj.t {t.shape}, got {V.shape}")
    if d_min.shape != (t.size - 1,):
        raise ValueError(f"traj.interval_min_distance must have shape ({t.size - 1},), got {d_min.shape}")
    if ratio.ndim != 2 or ratio.shape[0] != t.size - 1:
        raise ValueError(f"traj.interval_max_ratio must have shape ({t.size - 1}, N), got {ratio.shape}")
    N = ratio.shape[1]
    mu = np.asarray(mu, dtype=float).reshape(-1)
    if mu.shape != (N,):
        raise ValueError(f"mu must have shape ({N},), got {mu.shape}")
    r = float(r)
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"r must be a finite positive radius, got {r!r}")
    if barrier is not None and not math.isfinite(float(barrier)):
        raise ValueError(f"barrier must be a finite number or None, got {barrier!r}")
    if time_scale not in ("auto", "linear", "symlog"):
        raise ValueError(f"time_scale must be 'auto', 'linear' or 'symlog', got {time_scale!r}")
    tolerance = float(tolerance)
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a finite positive distance, got {tolerance!r}")
    dist = None
    if getattr(traj, "q", None) is not None and getattr(traj, "goals", None) is not None:
        q, goals = np.asarray(traj.q, dtype=float), np.asarray(traj.goals, dtype=float)
        if q.ndim == 3 and q.shape[:2] == (t.size, N) and goals.shape == q.shape:
            dist = np.linalg.norm(q - goals, axis=-1)

    from lagav_env.render import agent_palette

    palette = [tuple(c) for c in agent_palette(N)]
    fig = _new_figure((9.5, 12.5))
    ax_d, ax_g, ax_v, ax_u = fig.subplots(4, 1, sharex=True)
    t_int = t[1:]
    legend_right = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 7}

    # (1) smallest pair distance per interval
    finite = np.isfinite(d_min)
    if np.any(finite):
        ax_d.plot(t_int[finite], d_min[finite], color="tab:blue", lw=1.0, label="min pair distance")
        k = int(np.argmin(np.where(finite, d_min, np.inf)))
        ax_d.plot(t_int[k], d_min[k], "o", color="tab:blue", ms=5)
        ax_d.text(
            0.01,
            0.04,
            f"overall min {d_min[k]:.4g} m, over the interval ending at {_seconds(t_int[k])}",
            transform=ax_d.transAxes,
            fontsize=9,
            bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85, "lw": 0.5},
        )
        top = float(np.max(d_min[finite]))
        ax_d.set_ylim(0.0, max(top, r) * 1.08)
    else:
        msg = "no pair distance recorded" if d_min.size == 0 else "no pairs (fewer than two agents)"
        ax_d.text(0.5, 0.5, msg, transform=ax_d.transAxes, ha="center", va="center")
        ax_d.set_ylim(0.0, 2 * r)
    ax_d.axhline(r, color="tab:red", ls="--", lw=1.0, label=f"r = {r:g} m (collision below)")
    ax_d.set_ylabel("distance (m)")
    ax_d.set_title("(1) smallest pair distance over each recording interval", fontsize=10)
    ax_d.legend(**legend_right)

    # (2) distance to goal per agent
    ax_g.set_title(f"(2) distance to goal per agent (arrived: within {tolerance:g} m)", fontsize=10)
    if dist is not None:
        floor = tolerance / 5  # below it only the jitter about the goal: drawn at the floor
        shown = np.maximum(dist, floor)
        positive = shown[np.isfinite(shown)]
        log = positive.size > 0 and positive.max() / positive.min() > 100.0
        for i in range(N):
            hit = np.flatnonzero(dist[:, i] <= tolerance)
            arrival = (
                f"arrives at {_seconds(round(float(t[hit[0]]), 1))}"
                if hit.size
                else f"never within {tolerance:g} m"
            )
            ax_g.plot(
                t, shown[:, i] if log else dist[:, i], color=palette[i], lw=1.0, label=f"{i + 1}: {arrival}"
            )
            if hit.size:
                ax_g.plot(
                    t[hit[0]], shown[hit[0], i] if log else dist[hit[0], i], "o", color=palette[i], ms=4
                )
        if t.size == 1:
            for i in range(N):
                ax_g.plot(t, shown[:, i], "o", color=palette[i])
        ax_g.axhline(tolerance, color="tab:red", ls="--", lw=1.0, label=f"tolerance {tolerance:g} m")
        if log:
            ax_g.set_yscale("log")
            ax_g.set_ylim(floor * 0.8, max(float(positive.max()), tolerance) * 1.5)
            if float(positive.min()) <= floor:
                ax_g.text(
                    0.99,
                    0.04,
                    f"distances below {floor:g} m are drawn at {floor:g} m",
                    transform=ax_g.transAxes,
                    ha="right",
                    fontsize=8,
                    color="#404040",
                    bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85, "lw": 0.5},
                )
        else:
            ax_g.set_ylim(0.0, max(float(np.nanmax(dist)) if dist.size else 1.0, tolerance) * 1.08)
        if N <= 24:
            ax_g.legend(**legend_right, ncol=1 if N <= 12 else 2)
    else:
        ax_g.text(0.5, 0.5, "no positions recorded", transform=ax_g.transAxes, ha="center", va="center")
    ax_g.set_ylabel(r"$\|q_i - q_i^*\|$ (m)")

    # (3) V(t) of eq. (18), W = V + banks, V(0) and the barrier
    finite_v = np.isfinite(V)
    ax_v.plot(t[finite_v], V[finite_v], color="tab:purple", lw=1.0, label="V, eq. (18)")
    W = np.asarray(getattr(traj, "W", V), dtype=float)
    banked = W.shape == V.shape and not np.allclose(W, V)
    if banked:  # the banked set-point rule: W = V + banks is what must stay below the barrier
        ax_v.plot(t[finite_v], W[finite_v], color="tab:green", lw=1.0, label="W = V + banks")
    start = float(W[0]) if banked else float(V[0])  # what the certificate compares with the barrier
    if finite_v[0]:
        v0 = float(V[0])
        text = f"V(0) = {v0:.5g}"
        if banked and f"{float(W[0]):.5g}" != f"{v0:.5g}":
            text += f"\nW(0) = {float(W[0]):.5g}"
            ax_v.plot(t[0], float(W[0]), "s", color="tab:green", mec="black", ms=6, zorder=5)
        elif banked:
            text = f"V(0) = W(0) = {v0:.5g}"
        if barrier is not None and math.isfinite(start):
            margin = float(barrier) - start
            text += (
                f"\nbarrier {float(barrier):.5g}: margin {margin:+.4g} ({'holds' if margin > 0 else 'fails'})"
            )
        ax_v.plot(t[0], v0, "D", color="black", ms=6, zorder=5, label=text.split("\n")[0])
        ax_v.annotate(
            text,
            (t[0], v0),
            xytext=(14, -4),
            textcoords="offset points",
            fontsize=9,
            va="top",
            arrowprops={"arrowstyle": "-", "color": "black", "lw": 0.6},
            bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.9, "lw": 0.5},
        )
    if barrier is not None:
        ax_v.axhline(
            float(barrier), color="tab:red", ls="--", lw=1.0, label=f"barrier of eq. (17) = {barrier:.5g}"
        )
    pos = V[finite_v]
    if banked:
        pos = np.concatenate([pos, W[finite_v]])
    if pos.size and np.all(pos > 0) and pos.max() / pos.min() > 100.0:
        ax_v.set_yscale("log")
    elif pos.size and np.all(pos >= 0):
        top = max(float(pos.max()), float(barrier) if barrier is not None else 0.0)
        ax_v.set_ylim(0.0, top * 1.12 if top > 0 else 1.0)
    ax_v.set_ylabel("V, W")
    title = "(3) V(t), eq. (18)" + (", and W = V + banks" if banked else "")
    if barrier is not None:
        title += "; the certificate needs the start value below the barrier"
    ax_v.set_title(title, fontsize=10)
    ax_v.legend(**legend_right)

    # (4) largest ||u_i|| / mu_i per interval; log scale when the values sit far below the limit
    if ratio.size:
        for i in range(N):
            ax_u.plot(t_int, ratio[:, i], lw=0.9, color=palette[i], label=f"{i + 1} (μ = {mu[i]:g} N)")
    else:
        ax_u.text(0.5, 0.5, "no interval recorded", transform=ax_u.transAxes, ha="center", va="center")
    ax_u.axhline(1.0, color="tab:red", ls="--", lw=1.0)
    positive = ratio[np.isfinite(ratio) & (ratio > 0)]
    top = float(positive.max()) if positive.size else 1.0
    if positive.size and (top < 0.2 or top / float(positive.min()) > 100.0):
        ax_u.set_yscale("log")
        # an agent at rest has ratio ~1e-160; six decades below the top are enough to read
        ax_u.set_ylim(max(float(positive.min()) / 2, top * 1e-6), max(2.0, top * 2))
    else:
        ax_u.set_ylim(0.0, max(1.1, top * 1.08))
    ax_u.set_ylabel(r"max $\|u_i\| / \mu_i$")
    ax_u.set_xlabel("t (s)")
    ax_u.set_title(r"(4) largest $\|u_i\| / \mu_i$ over each interval per agent (limit = 1)", fontsize=10)
    if 0 < N <= 24 and ratio.size:
        ax_u.legend(**legend_right, ncol=1 if N <= 12 else 2)
    for ax in (ax_d, ax_g, ax_v, ax_u):
        ax.grid(True, lw=0.4, alpha=0.4)
    if t.size > 1:
        ax_u.set_xlim(float(t[0]), float(t[-1]))
        span = float(t[-1] - t[0])
        if time_scale == "symlog" or (time_scale == "auto" and span > 1000.0):
            # what happens in the first minutes and over hours, on one axis: linear up to 10 s
            linthresh = max(10.0, 5 * float(np.median(np.diff(t))))
            ax_u.set_xscale("symlog", linthresh=linthresh, linscale=0.4)
            from matplotlib.ticker import FixedLocator, FuncFormatter

            decades = 10.0 ** np.arange(0, math.ceil(math.log10(max(float(t[-1]), 10.0))) + 1)
            ticks = [0.0] + [v for v in np.outer(decades, (1, 2, 5)).ravel() if linthresh <= v <= t[-1]]
            ax_u.xaxis.set_major_locator(FixedLocator(ticks))
            ax_u.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax_u.set_xlabel(f"t (s; linear up to {linthresh:g} s, logarithmic beyond)")
    return _save(fig, path)
