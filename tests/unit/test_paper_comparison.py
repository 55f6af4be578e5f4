"""`lagav reproduce` sets a Section VI run beside the paper's account of it, and says why they differ."""

import json

import numpy as np

from lagav_env import paper
from lagav_env.reproduce import paper_comparison, reproduce, table
from lagav_env.scenarios import make_scenario


def _summary(arrivals, setpoint, certified, rise=0.0):
    return {
        "arrival_time": arrivals,
        "arrival_tolerance": 0.5,
        "setpoint": setpoint,
        "certificate": {"collision_free": certified, "eq17": {"lhs": 9.18, "rhs": 1.75}},
        "max_energy_increase": rise,
        "certificate_margin": 0.0875,
    }


def test_a_stalled_uncertified_run_names_both_reasons():
    summary = _summary([None] * 12, "paper", certified=False)
    distance = np.linspace(23.6, 36.6, 12)
    lines = paper_comparison(summary, distance, np.zeros(12))
    text = "\n".join(lines)
    assert lines[0].startswith("the paper: agents 8, 10, 11, 12 near their goals within 400 s, 2, 4, 7")
    assert "0/12 within 0.5 m of their goals by 400 s; no agent arrives" in text
    assert "eq. (17) fails (9.180 >= 1.750)" in text
    assert "12 agents end at rest 23.6-36.6 m from their goals" in text
    assert "--variant certified" in text


def test_a_moving_agent_is_not_called_stalled():
    summary = _summary([None] * 12, "paper", certified=False)
    speed = np.full(12, 0.5)
    speed[3] = 0.0
    text = "\n".join(paper_comparison(summary, np.full(12, 30.0), speed))
    assert "1 agents end at rest" in text


def test_a_certified_banked_run_lists_its_slowest_agents():
    arrivals = [264.0, 379.0, 117.0, 345.0, 290.0, 322.0, 123.0, 233.0, 289.0, 353.0, 204.0, 198.0]
    lines = paper_comparison(
        _summary(arrivals, "banked", certified=True, rise=1.1e-3), np.zeros(12), np.zeros(12)
    )
    text = "\n".join(lines)
    assert "12/12 within 0.5 m of their goals by 400 s; all arrive" in text
    assert "slowest here: agent 2 (379 s), agent 10 (353 s), agent 4 (345 s)" in text
    assert "eq. (17) fails" not in text
    assert "largest rise 1.1e-03, margin 0.087" in text


def test_late_and_missing_agents_are_named():
    arrivals = [100.0] * 4 + [900.0] * 6 + [None, None]
    distance = np.array([0.0] * 10 + [12.0, 15.0])
    text = "\n".join(paper_comparison(_summary(arrivals, "banked", True), distance, np.zeros(12)))
    assert "4/12 within 0.5 m of their goals by 400 s (agents 1, 2, 3, 4); never: 11, 12" in text
    assert "not home: agents 11, 12 end at rest short of their goals" in text


def test_reproduce_writes_the_comparison_for_section_vi_only(tmp_path):
    summary = reproduce(tmp_path, duration=5.0, figures=False, progress=False)
    assert (
        summary["paper_comparison"] == json.loads((tmp_path / "summary.json").read_text())["paper_comparison"]
    )
    assert summary["paper_comparison"][0].startswith("the paper:")
    assert "against the paper's account of Section VI" in table(summary)
    assert paper.NARRATIVE_NEAR_GOAL == (8, 10, 11, 12)
    custom = make_scenario(
        "custom", np.random.default_rng(0), starts=[[0, 0], [20, 0]], goals=[[20, 0], [0, 0]]
    )
    other = reproduce(tmp_path / "custom", custom, duration=5.0, figures=False, progress=False)
    assert "paper_comparison" not in other
    assert "against the paper" not in table(other)
