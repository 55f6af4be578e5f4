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


def plot_fig3(
    traj: Trajectory,
    r: float,
    path: str | os.PathLike[str],
    windows: Sequence[float] = paper.FIG3_WINDOWS,
    colors: Sequence[Any] | None = None,
    labels: Sequence[str] | None = None,
    lim: float | None = 30.0,
    note: str | None = None,
) -> Path:
    """Draw a run the way the paper's Fig. 3 does and save it; ``note`` is added to the suptitle.

    Panel (a) shows the positions at ``windows[0]``; panel ``k >= 1`` shows every recorded sample
    with ``windows[k-1] <= t <= windows[k]`` as one line per agent. Each panel marks the positions
    at the end of its window by circles of radius ``r / 2`` (two circles overlap exactly when the
    pair is closer than ``r``) and the goals at that time by small crosses. Panels are laid out two
    per row, so the default windows give the paper's 4 x 2 grid.

    A window that ends after the run is clipped to the last sample and says so in its title; a
    window that starts after the run shows the final state. For ``n > 2`` the x-y projection is
    drawn and the suptitle says so.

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
        One matplotlib colour per agent; by default :func:`agent_colors` (the paper's two teams).
    labels : sequence of str, optional
        Agent labels written in panel (a); by default ``q1 ... qN``.
    lim : float or None, default 30
        Both axes span ``[-lim, lim]`` metres (the paper's frame); ``None`` fits the data.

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
    colors = agent_colors(N) if colors is None else list(colors)
    if len(colors) != N:
        raise ValueError(f"colors must give one colour per agent ({N}), got {len(colors)}")
    labels = [f"q{i + 1}" for i in range(N)] if labels is None else [str(s) for s in labels]
    if len(labels) != N:
        raise ValueError(f"labels must give one label per agent ({N}), got {len(labels)}")
    if lim is not None and not (math.isfinite(lim) and lim > 0):
        raise ValueError(f"lim must be a finite positive half-width or None, got {lim!r}")

    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    xy, goals_xy = q[:, :, :2], goals[:, :, :2]
    if lim is None:
        pts = np.concatenate([xy.reshape(-1, 2), goals_xy.reshape(-1, 2)])
        lo, hi = pts.min(axis=0) - r, pts.max(axis=0) + r
        centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, r)
        xlim = (centre[0] - half, centre[0] + half)
        ylim = (centre[1] - half, centre[1] + half)
    else:
        xlim = ylim = (-lim, lim)

    n_panels = len(windows)
    n_rows, n_cols = math.ceil(n_panels / 2), min(2, n_panels)
    fig = _new_figure((4.3 * n_cols, 4.3 * n_rows + 0.6))
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    t_end = float(t[-1])
    tol = 1e-9 * max(1.0, abs(t_end))

    for k in range(n_panels):
        ax = axes[k // n_cols, k % n_cols]
        letter = string.ascii_lowercase[k]
        if k == 0:
            start = end = float(windows[0])
            title = f"({letter}) t = {_seconds(end)}"
        else:
            start, end = float(windows[k - 1]), float(windows[k])
            title = f"({letter}) t ∈ [{_seconds(start)}, {_seconds(end)}]"
        if end > t_end + tol:
            title += f"\n(run ends at {_seconds(t_end)})"
        if k == 0:
            idx = np.array([int(np.argmin(np.abs(t - start)))])
        else:
            idx = np.flatnonzero(_window_mask(t, start, end))
            if idx.size == 0:  # the window lies wholly after the run (or between two samples)
                idx = np.array([int(np.argmin(np.abs(t - min(end, t_end))))])
        last = idx[-1]

        if idx.size > 1:
            for i in range(N):
                ax.plot(xy[idx, i, 0], xy[idx, i, 1], color=colors[i], lw=1.0, zorder=2)
        circles = [Circle((xy[last, i, 0], xy[last, i, 1]), r / 2) for i in range(N)]
        ax.add_collection(
            PatchCollection(circles, facecolors="none", edgecolors=colors, linewidths=1.2, zorder=3)
        )
        ax.scatter(goals_xy[last, :, 0], goals_xy[last, :, 1], marker="x", s=22, c=colors, lw=1.0, zorder=4)
        if k == 0:
            for i in range(N):
                ax.annotate(
                    labels[i],
                    (xy[last, i, 0], xy[last, i, 1] + r / 2),
                    xytext=(0, 1),
                    textcoords="offset points",
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    color=colors[i],
                    zorder=5,
                )
        ax.set_title(title, fontsize=10)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(r"$x_i$ (m)")
        ax.set_ylabel(r"$y_i$ (m)")
        ax.grid(True, lw=0.4, alpha=0.4)
        ax.tick_params(labelsize=8)
    for k in range(n_panels, n_rows * n_cols):
        axes[k // n_cols, k % n_cols].set_visible(False)

    suptitle = f"{N} agents; circles of radius r/2 = {r / 2:g} m at the end of each window, x = goals"
    if n > 2:
        suptitle += f"\nx-y projection of an n = {n} run"
    if note:
        suptitle += "\n" + "\n".join(textwrap.wrap(note, 100))
    fig.suptitle(suptitle, fontsize=10)
    return _save(fig, path)


def plot_diagnostics(
    traj: Trajectory,
    r: float,
    mu: np.ndarray,
    path: str | os.PathLike[str],
) -> Path:
    """Plot the safety and actuation record of a run against time and save it.

    Three stacked panels: (1) the smallest pair distance over each recording interval with the
    avoidance radius ``r`` and the overall minimum marked; (2) ``V(t)`` of eq. (18), on a log scale
    when it is positive and spans more than two decades; (3) the largest ``||u_i|| / mu_i`` over
    each interval per agent (before the actuator limit), with the limit 1 marked.

    Parameters
    ----------
    traj : Trajectory
        A recorded run (reads ``t``, ``V``, ``interval_min_distance``, ``interval_max_ratio``).
    r : float
        Avoidance radius (m).
    mu : array_like, shape (N,)
        Actuation limits ``mu_i`` (N), used in the legend of panel (3).
    path : str or path-like
        Where to save the figure; the format follows the suffix (PNG if there is none).

    Returns
    -------
    pathlib.Path
        The saved file.

    Raises
    ------
    ValueError
        If the arrays, ``r`` or ``mu`` are malformed.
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

    fig = _new_figure((9.0, 9.5))
    ax_d, ax_v, ax_u = fig.subplots(3, 1, sharex=True)
    t_int = t[1:]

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
    ax_d.axhline(r, color="tab:red", ls="--", lw=1.0, label=f"r = {r:g} m")
    ax_d.set_ylabel("distance (m)")
    ax_d.set_title("(1) smallest pair distance over each recording interval", fontsize=10)
    ax_d.legend(loc="best", fontsize=8)

    # (2) V(t) of eq. (18)
    finite_v = np.isfinite(V)
    ax_v.plot(t[finite_v], V[finite_v], color="tab:purple", lw=1.0)
    if t.size == 1:
        ax_v.plot(t, V, "o", color="tab:purple")
    W = np.asarray(getattr(traj, "W", V), dtype=float)
    banked = W.shape == V.shape and not np.allclose(W, V)
    if banked:  # the banked set-point rule: W = V + banks is what must stay below the barrier
        ax_v.plot(t[finite_v], W[finite_v], color="tab:green", lw=1.0, label="W = V + banks")
        ax_v.legend(loc="best", fontsize=8)
    pos = V[finite_v]
    if pos.size and np.all(pos > 0) and pos.max() / pos.min() > 100.0:
        ax_v.set_yscale("log")
    ax_v.set_ylabel("V")
    ax_v.set_title("(2) V(t), eq. (18)" + (", and W with the banks" if banked else ""), fontsize=10)

    # (3) largest ||u_i|| / mu_i per interval; log scale when the values sit far below the limit
    if ratio.size:
        for i in range(N):
            color = f"C{i}" if N <= 10 else _tab20(i)
            ax_u.plot(t_int, ratio[:, i], lw=0.9, color=color, label=f"q{i + 1} (μ = {mu[i]:g} N)")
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
    ax_u.set_title(r"(3) largest $\|u_i\| / \mu_i$ over each interval (limit = 1)", fontsize=10)
    if 0 < N <= 24 and ratio.size:
        ax_u.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, ncol=1 if N <= 12 else 2)
    for ax in (ax_d, ax_v, ax_u):
        ax.grid(True, lw=0.4, alpha=0.4)
    if t.size > 1:
        ax_u.set_xlim(float(t[0]), float(t[-1]))
    return _save(fig, path)


def _tab20(i: int) -> Any:
    from matplotlib import colormaps

    return colormaps["tab20"](i % 20)
