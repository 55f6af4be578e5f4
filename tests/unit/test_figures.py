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
