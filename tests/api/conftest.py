"""Shared fixtures of the API conformance tests."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams

#: Warnings the checkers emit for the env's documented, intentional choices (infinite Box bounds
#: of observation and state spaces, check_env on a wrapped env, "human" rendering without a display).
BENIGN_WARNINGS = (
    r".*value is -infinity\. This is probably too low",
    r".*value is infinity\. This is probably too high",
    r".*is different from the unwrapped version.*",
    r".*render_mode='human'.*",
)


def ignore_benign_warnings() -> None:
    for pattern in BENIGN_WARNINGS:
        warnings.filterwarnings("ignore", message=pattern)


@pytest.fixture
def benign_warnings_ignored():
    with warnings.catch_warnings():
        ignore_benign_warnings()
        yield


@pytest.fixture
def headless(monkeypatch):
    """No display, whatever the machine running the tests has."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def make_swarm(
    q0,
    v0=None,
    goals=None,
    *,
    mass: float = 1.0,
    mu: float = 10.0,
    R: float = 6.0,
    r: float = 2.0,
    h: float = 5.0,
    name: str = "custom",
) -> Scenario:
    """A Scenario of identical double integrators at ``q0`` (goals default: far away, +100 m)."""
    q0 = np.asarray(q0, dtype=float)
    N, n = q0.shape
    agent = AgentParams(vehicle=DoubleIntegrator(mass), mu=mu, kappa=4.0, alpha=1.0)
    params = SwarmParams(agents=(agent,) * N, R=R, r=r, h=h, n=n)
    v0 = np.zeros_like(q0) if v0 is None else np.asarray(v0, dtype=float)
    goals = q0 + 100.0 if goals is None else np.asarray(goals, dtype=float)
    return Scenario(name, params, q0, v0, goals)


@pytest.fixture
def swarm():
    """Factory of custom scenarios, see :func:`make_swarm`."""
    return make_swarm


def zero_actions(env) -> dict[str, np.ndarray]:
    return {a: np.zeros(env.n, dtype=np.float32) for a in env.agents}


@pytest.fixture
def zeros():
    return zero_actions
