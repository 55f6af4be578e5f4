"""The figures of :mod:`lagav_env.figures`: valid, non-blank PNGs, headless, for any N and n."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread

from lagav_env import paper
from lagav_env.figures import agent_colors, plot_diagnostics, plot_fig3
from lagav_env.params import AgentParams, SwarmParams
from lagav_env.rollout import simulate
from lagav_env.scenario import Scenario
from lagav_env.vehicles import DoubleIntegrator

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
R_AVOID = 4.0


def assert_png(path: Path, min_bytes: int = 10_000) -> np.ndarray:
    """``path`` is a PNG of reasonable size on a white page with visible ink; returns the pixels."""
    assert path.is_file()
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > min_bytes
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    rgb = img[..., :3]
    assert rgb.std() > 0.02, "image is blank"
    assert rgb.mean() > 0.5, "image is mostly dark"
    # a real share of the pixels is ink, not background
    assert np.mean(rgb.min(axis=-1) < 0.6) > 0.005
    return img


def fake_trajectory(T: int = 41, N: int = 5, n: int = 2, t_end: float = 40.0) -> SimpleNamespace:
    """A Trajectory-like record of agents moving on straight lines (only the fields plotted)."""
    t = np.linspace(0.0, t_end, T)
    rng = np.random.default_rng(0)
    start = rng.uniform(-20, 20, (N, n))
    goal = rng.uniform(-20, 20, (N, n))
    s = (t / t_end)[:, None, None]
    q = start[None] * (1 - s) + goal[None] * s
    return SimpleNamespace(
        t=t,
        q=q,
        goals=np.broadcast_to(goal, q.shape).copy(),
        V=np.exp(-t / 5.0) + 1e-4,
        interval_min_distance=np.linspace(10.0, 5.0, T - 1),
        interval_max_ratio=rng.uniform(0.1, 1.2, (T - 1, N)),
    )


@pytest.fixture(scope="module")
def run60():
    """The Section VI example for 60 s, recorded every second."""
    return simulate(paper.section_vi(), 60.0, record_every=1.0)


@pytest.fixture(scope="module")
def run3d():
    """Four double integrators in 3-D, crossing through the origin."""
    agents = tuple(
        AgentParams(vehicle=DoubleIntegrator(mass=2.0), mu=800.0, kappa=8.0, alpha=0.688) for _ in range(4)
    )
    params = SwarmParams(agents=agents, R=6.0, r=R_AVOID, h=5.5, n=3)
    q0 = np.array([[-15.0, 0, 0], [15, 0, 1], [0, -15, -1], [0, 15, 0]])
    scenario = Scenario(name="cross3d", params=params, q0=q0, v0=np.zeros((4, 3)), goals=-q0)
    return params, simulate(scenario, 20.0, record_every=1.0)


def test_fig3_of_section_vi(run60, tmp_path):
    out = plot_fig3(run60, paper.table_i().r, tmp_path / "fig3.png")
    assert out == tmp_path / "fig3.png"
    img = assert_png(out)
    assert img.shape[0] > img.shape[1]  # the 4 x 2 grid is taller than wide


def test_diagnostics_of_section_vi(run60, tmp_path):
    params = paper.table_i()
    out = plot_diagnostics(run60, params.r, params.column("mu"), tmp_path / "diag.png")
    assert out == tmp_path / "diag.png"
    assert_png(out)


def test_fig3_windows_past_the_run_and_custom_style(run60, tmp_path):
    # windows past the run's end, and one starting after it, are clipped, not errors
    windows = (0.0, 10.0, 59.5, 100.0, 200.0)
    out = plot_fig3(
        run60,
        R_AVOID,
        tmp_path / "sub" / "fig.png",
        windows=windows,
        colors=["k"] * 12,
        labels=[f"A{i}" for i in range(12)],
        lim=None,
    )
    assert_png(out)


def test_three_dimensional_run(run3d, tmp_path):
    params, traj = run3d
    assert traj.q.shape[2] == 3
    assert_png(plot_fig3(traj, params.r, tmp_path / "fig3_3d.png", windows=(0.0, 5.0, 20.0)))
    assert_png(plot_diagnostics(traj, params.r, params.column("mu"), tmp_path / "diag_3d.png"))


@pytest.mark.parametrize("N", [1, 2, 25])
def test_any_number_of_agents(N, tmp_path):
    traj = fake_trajectory(N=N)
    if N == 1:
        traj.interval_min_distance = np.full(traj.t.size - 1, np.inf)
    assert_png(plot_fig3(traj, 2.0, tmp_path / "f.png", windows=(0.0, 20.0, 40.0)))
    assert_png(plot_diagnostics(traj, 2.0, np.full(N, 100.0), tmp_path / "d.png"))


def test_single_sample(tmp_path):
    traj = fake_trajectory(T=1, N=3)
    traj.t = np.array([0.0])
    assert_png(plot_fig3(traj, 2.0, tmp_path / "f.png"))
    assert_png(plot_diagnostics(traj, 2.0, np.ones(3), tmp_path / "d.png"), min_bytes=5_000)


def test_default_colours_follow_the_paper():
    assert agent_colors(4) == ["#8b0000", "#006400", "#8b0000", "#006400"]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"r": 0.0}, "r must be"),
        ({"windows": (0.0, 20.0, 10.0)}, "non-decreasing"),
        ({"windows": ()}, "at least one"),
        ({"colors": ["r"]}, "one colour per agent"),
        ({"labels": ["a", "b"]}, "one label per agent"),
        ({"lim": -1.0}, "lim must be"),
    ],
)
def test_fig3_rejects_bad_arguments(kwargs, match, tmp_path):
    args = {"r": 2.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        plot_fig3(fake_trajectory(), path=tmp_path / "x.png", **args)
    assert not (tmp_path / "x.png").exists()


def test_one_dimensional_positions_rejected(tmp_path):
    traj = fake_trajectory(n=2)
    traj.q, traj.goals = traj.q[..., :1], traj.goals[..., :1]
    with pytest.raises(ValueError, match="n >= 2"):
        plot_fig3(traj, 2.0, tmp_path / "x.png")


def test_diagnostics_rejects_wrong_mu(tmp_path):
    with pytest.raises(ValueError, match="mu must have shape"):
        plot_diagnostics(fake_trajectory(N=5), 2.0, np.ones(4), tmp_path / "x.png")


def test_missing_matplotlib_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    with pytest.raises(ImportError, match=r"pip install lagav_env\[render\]"):
        plot_fig3(fake_trajectory(), 2.0, tmp_path / "x.png")


def test_headless_without_pyplot(tmp_path):
    """No DISPLAY and an interactive backend forced: the figures never touch pyplot."""
    script = textwrap.dedent(
        f"""
        import sys
        import numpy as np
        from types import SimpleNamespace
        from lagav_env.figures import plot_diagnostics, plot_fig3
        t = np.linspace(0, 10, 11)
        q = np.stack([np.stack([t - 5, np.full(11, k * 5.0)], -1) for k in range(3)], 1)
        tr = SimpleNamespace(t=t, q=q, goals=q[-1:].repeat(11, 0), V=np.exp(-t),
                             interval_min_distance=np.full(10, 5.0),
                             interval_max_ratio=np.full((10, 3), 0.5))
        plot_fig3(tr, 2.0, {str(tmp_path / "f.png")!r})
        plot_diagnostics(tr, 2.0, np.ones(3), {str(tmp_path / "d.png")!r})
        assert "matplotlib.pyplot" not in sys.modules
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MPLBACKEND"] = "TkAgg"
    proc = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert_png(tmp_path / "f.png")
    assert_png(tmp_path / "d.png")


# ---------------------------------------------------------------------- what a reader sees


@pytest.fixture
def drawn(monkeypatch):
    """The Figure objects the plot functions save, in order."""
    from lagav_env import figures

    saved = []
    real_save = figures._save

    def keep(fig, path):
        saved.append(fig)
        return real_save(fig, path)

    monkeypatch.setattr(figures, "_save", keep)
    return saved


def panels_of(fig) -> list:
    """The trajectory panels of a fig3, in order (their titles start with a letter in brackets)."""
    return [ax for ax in fig.axes if ax.get_title()[:1] == "("]


def boxes_overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_fig3_labels_every_agent_in_every_panel_without_overlaps(run60, drawn, tmp_path):
    windows = (0.0, 20.0, 40.0, 60.0)
    plot_fig3(run60, R_AVOID, tmp_path / "f.png", windows=windows)
    fig = drawn[-1]
    panels = panels_of(fig)
    assert len(panels) == len(windows)
    renderer = fig.canvas.get_renderer()
    for ax in panels:
        texts = [t for t in ax.texts if t.get_visible()]
        assert sorted(t.get_text() for t in texts) == sorted(str(i + 1) for i in range(12)), ax.get_title()
        boxes = [t.get_window_extent(renderer) for t in texts]
        overlaps = sum(boxes_overlap(a, b) for k, a in enumerate(boxes) for b in boxes[k + 1 :])
        assert overlaps == 0, f"{overlaps} labels overlap in {ax.get_title()}"
        inside = ax.bbox
        assert all(
            inside.x0 <= b.x0 and b.x1 <= inside.x1 and inside.y0 <= b.y0 and b.y1 <= inside.y1 for b in boxes
        )


def test_fig3_label_sits_next_to_where_its_trail_ends(run60, drawn, tmp_path):
    plot_fig3(run60, R_AVOID, tmp_path / "f.png", windows=(0.0, 30.0))
    ax = panels_of(drawn[-1])[1]
    k = int(np.argmin(np.abs(run60.t - 30.0)))
    for text in ax.texts:
        i = int(text.get_text()) - 1
        gap = np.linalg.norm(np.array(text.get_position()) - run60.q[k, i, :2])
        assert gap < 3.5 * R_AVOID, f"label {i + 1} is {gap:.1f} m from its agent"


def test_fig3_has_a_legend_for_colours_and_marks(run60, drawn, tmp_path):
    plot_fig3(run60, R_AVOID, tmp_path / "f.png")
    legends = [ax.get_legend() for ax in drawn[-1].axes if ax.get_legend() is not None]
    assert len(legends) == 1
    entries = [t.get_text() for t in legends[0].get_texts()]
    assert any("odd agents 1, 3, ..., 11" in e for e in entries)
    assert any("even agents 2, 4, ..., 12" in e for e in entries)
    for mark in ("start", "r/2 = 2 m", "goal", "number"):
        assert any(mark in e for e in entries), (mark, entries)
    colours = {
        tuple(h.get_color()) if not isinstance(h.get_color(), str) else h.get_color()
        for h in legends[0].legend_handles[:2]
    }
    assert colours == {"#8b0000", "#006400"}


@pytest.mark.parametrize("lim", [None, 30.0, 5.0])
def test_fig3_axes_hold_every_trail_point(lim, drawn, tmp_path):
    traj = fake_trajectory(T=41, N=6)
    traj.q[20:30, 2] += np.array([60.0, -45.0])  # one agent strays far in one window only
    plot_fig3(traj, 2.0, tmp_path / "f.png", windows=(0.0, 20.0, 40.0), lim=lim)
    panels = panels_of(drawn[-1])
    limits = {(ax.get_xlim(), ax.get_ylim()) for ax in panels}
    assert len(limits) == 1, "all panels share one frame"
    (x0, x1), (y0, y1) = limits.pop()
    pts = traj.q.reshape(-1, 2)
    assert np.all((pts[:, 0] - 1.0 >= x0) & (pts[:, 0] + 1.0 <= x1))
    assert np.all((pts[:, 1] - 1.0 >= y0) & (pts[:, 1] + 1.0 <= y1))
    for ax in panels:
        assert ax.get_aspect() == 1.0
        for line in ax.lines:
            xs, ys = line.get_data()
            assert np.all((xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1))
    if lim == 30.0:
        assert x0 <= -30 and x1 >= 30 and y0 <= -30 and y1 >= 30
    if lim is None:  # fitted: no wider than the data plus a modest margin
        assert x1 - x0 < (np.ptp(pts[:, 0]) + 2.0) * 1.4


def test_fig3_multi_line_note_sits_below_the_panels(run60, drawn, tmp_path):
    note = (
        "the paper: agents 8, 10, 11, 12 home by 400 s\nthis run: 3/12 by 400 s\n  why: eq. (17) fails\n"
        + "x" * 150
    )
    img = assert_png(plot_fig3(run60, R_AVOID, tmp_path / "f.png", note=note))
    fig = drawn[-1]
    renderer = fig.canvas.get_renderer()
    boxes = [t for ax in fig.axes for t in ax.texts if "the paper:" in t.get_text()]
    assert len(boxes) == 1
    text = boxes[0]
    assert text.get_text().count("\n") >= 4, "lines are kept and the long one wrapped"
    assert "  why: eq. (17) fails" in text.get_text().splitlines()
    assert text.get_fontfamily()[0] == "monospace"
    box = text.get_window_extent(renderer)
    for ax in panels_of(fig):
        assert box.y1 < ax.get_window_extent(renderer).y0, "the note must be below every panel"
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width
    assert img.shape[0] > img.shape[1]


def test_diagnostics_shows_distance_to_goal_and_v0(run60, drawn, tmp_path):
    params = paper.table_i()
    plot_diagnostics(run60, params.r, params.column("mu"), tmp_path / "d.png", barrier=1.75)
    fig = drawn[-1]
    goal_axes = [ax for ax in fig.axes if "q_i^*" in ax.get_ylabel()]
    assert len(goal_axes) == 1
    ax = goal_axes[0]
    curves = [line for line in ax.lines if line.get_label()[:1].isdigit()]
    assert len(curves) == 12
    assert any(np.allclose(line.get_ydata(), 0.5) for line in ax.lines), "the arrival tolerance line"
    dist = np.linalg.norm(run60.q - run60.goals, axis=-1)
    assert np.allclose(
        curves[0].get_ydata(), np.maximum(dist[:, 0], 0.1) if ax.get_yscale() == "log" else dist[:, 0]
    )

    v_axes = [ax for ax in fig.axes if ax.get_ylabel().startswith("V")]
    assert len(v_axes) == 1
    ax = v_axes[0]
    marks = [line for line in ax.lines if line.get_marker() == "D"]
    assert len(marks) == 1
    assert marks[0].get_xdata()[0] == run60.t[0] and marks[0].get_ydata()[0] == pytest.approx(run60.V[0])
    notes = [t.get_text() for t in ax.texts]
    assert any(f"V(0) = {run60.V[0]:.5g}" in n for n in notes), notes
    assert any("margin" in n for n in notes)
    assert any(np.allclose(line.get_ydata(), 1.75) for line in ax.lines), "the barrier line"
    # kept from before: the pair distance against r, the control ratio against its cap
    assert any(np.allclose(line.get_ydata(), params.r) for line in fig.axes[0].lines)
    assert any(np.allclose(line.get_ydata(), 1.0) for line in fig.axes[-1].lines)


def test_diagnostics_long_runs_get_a_readable_time_axis(drawn, tmp_path):
    traj = fake_trajectory(T=201, N=3, t_end=20_000.0)
    plot_diagnostics(traj, 2.0, np.ones(3), tmp_path / "d.png")
    assert drawn[-1].axes[-1].get_xscale() == "symlog"
    plot_diagnostics(traj, 2.0, np.ones(3), tmp_path / "d.png", time_scale="linear")
    assert drawn[-1].axes[-1].get_xscale() == "linear"
    with pytest.raises(ValueError, match="time_scale"):
        plot_diagnostics(traj, 2.0, np.ones(3), tmp_path / "d.png", time_scale="log")
    with pytest.raises(ValueError, match="tolerance"):
        plot_diagnostics(traj, 2.0, np.ones(3), tmp_path / "d.png", tolerance=0.0)


def test_diagnostics_marks_w0_with_the_banks(drawn, tmp_path):
    traj = fake_trajectory(T=41, N=3)
    traj.W = traj.V + np.linspace(0.0, 0.5, traj.t.size)
    traj.W[0] += 0.25
    plot_diagnostics(traj, 2.0, np.ones(3), tmp_path / "d.png")
    ax = next(ax for ax in drawn[-1].axes if ax.get_ylabel().startswith("V"))
    assert any("W = V + banks" in line.get_label() for line in ax.lines)
    assert any("W(0) = " in t.get_text() for t in ax.texts)
