"""``lagav evaluate``: outputs, independence of the worker count, skipped combinations, bad input."""

from __future__ import annotations

import csv
import re

import pytest

from lagav_env import cli
from lagav_env.baselines import evaluate as ev

ARGS = ["--policy", "naive", "--policy", "orca", "--scenario", "circle", "--set", "N=6",
        "--episodes", "2", "--max-cycles", "60", "--seed", "5", "--quiet"]  # fmt: skip


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_evaluate_writes_the_table_csv_and_plot_and_does_not_depend_on_workers(tmp_path, capsys):
    outputs = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        assert cli.main(["evaluate", *ARGS, "--workers", str(workers), "--out", str(out)]) == 0
        outputs[workers] = out
    printed = capsys.readouterr().out
    assert "| circle | none | naive | 2 |" in printed and "| circle | none | orca | 2 |" in printed
    for name in ev.OUTPUTS:
        assert (outputs[1] / name).stat().st_size > 0
    assert (outputs[1] / "evaluation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = read_csv(outputs[1] / "evaluation.csv")
    assert table[0] == [key for key, _ in ev.COLUMNS]
    assert [row[:4] for row in table[1:]] == [
        ["circle", "none", "naive", "2"],
        ["circle", "none", "orca", "2"],
    ]
    md = (outputs[1] / "evaluation.md").read_text()
    assert "| " + " | ".join(h for _, h in ev.COLUMNS) + " |" in md
    assert "| — |" in md  # shield rate, W and certificate do not apply without a shield
    episodes = read_csv(outputs[1] / "episodes.csv")
    assert [row[episodes[0].index("seed")] for row in episodes[1:]] == ["5", "6", "5", "6"]
    for name in ("evaluation.csv", "episodes.csv", "evaluation.md"):
        assert (outputs[1] / name).read_text() == (outputs[2] / name).read_text(), name


def test_metrics_of_one_episode_under_a_shield():
    result = ev.run_episode(ev.Episode("circle", "tank", "adv-nearest", seed=0, overrides=(("N", 6),),
                                       max_cycles=40))  # fmt: skip
    assert result["steps"] == 40 and not result["success"]
    assert result["agent_steps"] == 240 and 0 <= result["shield_active_steps"] <= 240
    assert result["certified"] is True and result["w_increase"] is not None
    assert result["min_distance"] > 2.0 and not result["collided"]
    row = ev.aggregate(ev.Row("circle", "tank", "adv-nearest", r=2.0, episodes=[result, result]))
    assert row["episodes"] == 2 and row["success_rate"] == 0 and row["time_to_goal"] is None
    assert row["shield_rate"] == result["shield_active_steps"] / 240
    assert row["control_effort"] == pytest.approx(result["control_effort"])


def test_naive_collides_and_its_time_to_goal_is_the_episode_length():
    rows, episodes = ev.evaluate(["naive"], ["none"], ["circle"], 1, overrides={"N": 4}, progress=False)
    (row,) = rows
    (episode,) = episodes
    assert row["success_rate"] == 1 and row["collision_episodes"] == 1 and row["collision_agent_steps"] > 0
    assert row["min_distance"] < row["r"] and row["time_to_goal"] == pytest.approx(episode["steps"] * 0.1)
    assert row["shield_rate"] is None and row["certified"] is None


def test_unsupported_combinations_are_skipped_with_the_reason(tmp_path):
    rows, episodes = ev.evaluate(["orca", "naive"], ["none"], ["sphere3d"], 1, overrides={"N": 3},
                                 max_cycles=5, progress=False)  # fmt: skip
    orca, naive = rows
    assert orca["episodes"] == 0 and "planar" in orca["note"] and orca["success_rate"] is None
    assert naive["episodes"] == 1 and naive["note"] == "" and len(episodes) == 1
    ev.write_outputs(rows, episodes, tmp_path)
    assert "skipped: ORCA" in (tmp_path / "evaluation.md").read_text()


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--policy", "ppo", r"unknown policy 'ppo'; known: \['adv-centroid', 'adv-nearest', 'adv-random', "
                            r"'analytic', 'naive', 'orca', 'random'\] or model:PATH"),
        ("--shield", "ecbf", r"unknown shield 'ecbf'; known: \['none', 'setpoint', 'tank', 'additive', "
                             r"'cbf'\]"),
        ("--scenario", "maze",
         r"unknown scenario 'maze'; known: \['circle', 'crossing', 'custom', 'formation'"),
    ],
)  # fmt: skip
def test_unknown_names_give_an_error_naming_the_allowed_ones(option, value, message, tmp_path, capsys):
    assert ev.main([option, value, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lagav evaluate: error:")
    assert re.search(message, err), err
    assert cli.main(["evaluate", option, value, "--out", str(tmp_path), "--quiet"]) == 2
    assert not any(tmp_path.iterdir())  # nothing written


def test_bad_counts_are_rejected():
    with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
        ev.evaluate(["naive"], ["none"], ["circle"], 0)
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        ev.evaluate(["naive"], ["none"], ["circle"], 1, workers=0)


def test_cbf_rows_report_their_infeasible_qps_and_every_shield_its_intervention():
    """The CBF filter's guarantee lapses at infeasible QPs: the table must show how often that was."""
    rows, episodes = ev.evaluate(
        ["adv-centroid"], ["none", "tank", "cbf"], ["circle"], 1, overrides={"N": 6}, max_cycles=60,
        progress=False,
    )  # fmt: skip
    plain, tank, cbf = rows
    assert plain["intervention"] is None and plain["infeasible_rate"] is None
    assert tank["intervention"] > 0 and tank["infeasible_rate"] is None
    assert cbf["intervention"] > 0 and 0 <= cbf["infeasible_rate"] <= 1
    ep = episodes[2]
    assert cbf["infeasible_rate"] == ep["infeasible_kernel_steps"] / (ep["agent_steps"] * ep["substeps"])
