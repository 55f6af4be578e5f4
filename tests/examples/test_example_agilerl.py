"""examples/agilerl_ippo.py: AgileRL's IPPO trainer on circle N = 4, then an evaluation episode."""

from __future__ import annotations

import math
from importlib.metadata import version

import pytest

pytest.importorskip("agilerl", reason="AgileRL is not installed (its own venv: pip install -e '.[agilerl]')")

from example_loader import load_example

example = load_example("agilerl_ippo")


def test_ippo_trains_and_the_tank_shield_keeps_its_proof():
    agent, figures = example.main(["--iterations", "2", "--N", "4", "--learn-step", "64", "--shield", "tank"])
    assert agent.steps == 2 * 64  # environment steps trained on
    assert math.isfinite(figures["return"])
    assert figures["cost"] == 0 and figures["min_distance"] > 2.0  # r = 2 m


def test_agilerl_holds_pettingzoo_below_1_27():
    """Why AgileRL has its own venv: it pins pettingzoo<1.27, the main venv has 1.28."""
    major, minor = map(int, version("pettingzoo").split(".")[:2])
    assert (major, minor) < (1, 27)


def test_bad_shield_is_rejected():
    with pytest.raises(ValueError, match="shield must be one of"):
        example.make_env(4, "bogus")
