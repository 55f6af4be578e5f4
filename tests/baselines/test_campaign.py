"""``lagav campaign``: a tiny campaign end to end, resuming, failure cases saved and replayed."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import lagav_env
from lagav_env.baselines import campaign

TINY = ["--steps", "5", "--preset", "circle", "--max-n", "4", "--workers", "1", "--quiet"]


def rows_of(out):
    with open(out / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_tiny_campaign_end_to_end(tmp_path):
    assert campaign.main(["--starts", "2", "--out", str(tmp_path), *TINY]) == 0
    rows = rows_of(tmp_path)
    # two starts under setpoint and tank, and additive on start 0 (every 20th)
    assert sorted((int(r["start"]), r["mode"]) for r in rows) == [
        (0, "additive"), (0, "setpoint"), (0, "tank"), (1, "setpoint"), (1, "tank")
    ]  # fmt: skip
    for row in rows:
        assert row["certified"] == str(row["mode"] != "additive")  # circle is certified; additive never
        assert int(row["steps"]) == 5 and 2 <= int(row["N"]) <= 4
        assert row["failure"] == ""
        if row["mode"] != "additive":
            assert float(row["min_distance"]) > float(row["r"])
            assert float(row["max_requested_ratio"]) <= 1.0 and int(row["saturated_kernel_steps"]) == 0
            terrain = row["vehicle"] == "terrain"  # no exact force from the states: left empty
            assert (
                row["max_state_force_ratio"] == ""
                if terrain
                else 0 < float(row["max_state_force_ratio"]) <= 1
            )
    summary = (tmp_path / "summary.md").read_text()
    assert "| setpoint | all | 2 | 2 | 0 | 0 | 0 | 0 |" in summary
    assert "| additive | all | 1 | 0 | 1 | 0 | 0 | 0 |" in summary


def test_resume_skips_done_episodes_and_drops_a_cut_line(tmp_path, monkeypatch):
    assert campaign.main(["--starts", "2", "--out", str(tmp_path), *TINY]) == 0
    with open(tmp_path / "episodes.csv", "a") as f:
        f.write("1,tank,circle")  # a line cut by an interruption
    ran = []
    real = campaign.run_case
    monkeypatch.setattr(campaign, "run_case", lambda task, keep=False: ran.append(task) or real(task, keep))
    assert campaign.main(["--starts", "3", "--out", str(tmp_path), *TINY]) == 0
    assert [(t.start, t.mode) for t in ran] == [(2, "setpoint"), (2, "tank")]
    assert len(rows_of(tmp_path)) == 7  # the cut line is gone, the new start's two episodes are in
    assert (
        campaign.main(["--starts", "3", "--out", str(tmp_path), "--steps", "6", *TINY[2:]]) == 2
    )  # settings


def test_a_failing_episode_is_saved_replays_and_exits_1(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(campaign, "state_min_distance", lambda q: 0.0)  # "a pair closer than r"
    assert campaign.main(["--starts", "1", "--out", str(tmp_path), *TINY]) == 1
    saved = sorted((tmp_path / "failures").glob("*.npz"))
    assert [p.name for p in saved] == ["000000_setpoint.npz", "000000_tank.npz"]  # additive: no guarantee
    assert "states: pair at 0 m <= r" in rows_of(tmp_path)[0]["failure"]
    with np.load(saved[1]) as case:
        assert case["q"].shape[0] == 6  # the reset and five steps
        task = campaign.Task.from_config(__import__("json").loads(str(case["task"])))
    assert task.mode == "tank" and task.steps == 5
    same, row = campaign.replay(saved[1])
    assert same and row["failure"].startswith("states: pair at 0 m")
    assert campaign.main(["--replay", str(saved[1])]) == 0
    assert "trajectory identical" in capsys.readouterr().out
    assert campaign.main(["--starts", "1", "--out", str(tmp_path), *TINY]) == 1  # resumed failures count


def test_starts_do_not_depend_on_their_number_and_respect_the_presets():
    plan = campaign.Plan(seed=3, steps=10, additive_every=0, modes=("tank",))
    few, many = campaign.tasks_for(plan, 4), campaign.tasks_for(plan, 40)
    assert many[:4] == few
    for task in many:
        overrides = dict(task.overrides)
        if task.scenario == "paper12":
            assert "N" not in overrides and set(overrides) <= {"alpha", "packing"}
        else:
            assert overrides["r"] < overrides["h"] < overrides["R"]
        if task.scenario == "crossing":
            assert overrides["N"] % 2 == 0
    assert {t.policy.split(":")[0] for t in many} == {*campaign.ADVERSARIES, *campaign.MIXTURES}


def test_drawn_starts_are_certified_except_the_printed_paper_example():
    for task in campaign.tasks_for(campaign.Plan(seed=5, steps=1, additive_every=0, max_n=12), 12):
        row, _ = campaign.run_case(task)
        moving = task.scenario == "custom" and np.any(dict(task.overrides)["velocities"])
        if not moving:  # at rest, >= R apart, alpha and tanks sized: certified
            assert row["certified"] == (dict(task.overrides) != {}), task


def test_state_force_ratio_is_the_applied_force_of_a_double_integrator():
    env = lagav_env.parallel_env("circle", N=2, mass=[2.0, 0.5], mu=[100.0, 40.0])
    env.reset(seed=0)
    v0 = env._state.v.copy()
    env.step({"agent_0": np.array([0.3, 0.4]), "agent_1": np.array([3.0, 4.0])})  # 0.5 mu; capped to mu
    ratio = campaign.state_force_ratio(np.array([2.0, 0.5]), env.mu, v0, env._state.v, env.dt)
    assert ratio == pytest.approx(1.0, abs=1e-12)
    env.reset(seed=0)
    env.step({"agent_0": np.array([0.3, 0.4]), "agent_1": np.array([0.0, 0.1])})
    assert campaign.state_force_ratio(
        np.array([2.0, 0.5]), env.mu, v0, env._state.v, env.dt
    ) == pytest.approx(0.5)


def test_failure_counts_only_guaranteed_episodes():
    row = {"mode": "tank", "certified": True, "r": 2.0, "min_distance": 3.0, "min_distance_states": 3.0,
           "max_requested_ratio": 0.5, "saturated_kernel_steps": 0, "max_state_force_ratio": 0.4}  # fmt: skip
    assert campaign.failure(row) == ""
    assert "mean applied force 1.1 mu" in campaign.failure({**row, "max_state_force_ratio": 1.1})
    assert "capped in 3 kernel steps" in campaign.failure({**row, "saturated_kernel_steps": 3})
    assert "kernel: pair at 1.5 m" in campaign.failure({**row, "min_distance": 1.5})
    assert campaign.failure({**row, "min_distance": 1.5, "certified": False}) == ""
    assert campaign.failure({**row, "min_distance": 1.5, "mode": "additive"}) == ""


def test_mixed_adversary_draws_per_agent_and_per_window():
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=8), "tank")
    observations, _ = env.reset(seed=0)
    fixed = campaign.build_policy("mix-agent", env, seed=1)
    windowed = campaign.build_policy("mix-window:2", env, seed=1)
    start = windowed.choice.copy()
    assert np.array_equal(fixed.choice, start) and len(set(start)) > 1  # agents play different adversaries
    choices = []
    for _ in range(6):
        fixed(observations), windowed(observations)
        choices.append(windowed.choice.copy())
    assert np.array_equal(fixed.choice, start)
    assert np.array_equal(choices[0], choices[1]) and not np.array_equal(choices[1], choices[2])
    with pytest.raises(ValueError, match="window must be"):
        campaign.MixedAdversary(env, 0, window=0)
