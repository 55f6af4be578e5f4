"""The custom scenario: a user's own starts and goals, in the env, lagav reproduce and lagav certify."""

import json

import numpy as np
import pytest

import lagav_env
from lagav_env.baselines import AnalyticPolicy
from lagav_env.certificate import certify
from lagav_env.cli import main
from lagav_env.scenarios import make_scenario

SWAP3 = {"starts": [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], "goals": [[10.0, 0.0, 0.0], [0.0, 0.0, 0.0]]}


def test_custom_takes_2d_and_3d_layouts_with_per_agent_parameters():
    s2 = make_scenario("custom", np.random.default_rng(0), starts=[[0, 0], [8, 0], [0, 8]],
                       goals=[[8, 8], [0, 8], [8, 0]], mass=[1.0, 2.0, 3.0], mu=[100, 200, 300])  # fmt: skip
    assert (s2.params.N, s2.params.n) == (3, 2)
    np.testing.assert_array_equal(s2.params.column("mu"), [100, 200, 300])
    assert certify(s2).collision_free  # at rest, >= R apart, alpha sized by eq. (17)
    s3 = make_scenario("custom", np.random.default_rng(0), **SWAP3, velocities=[[0.1, 0, 0], [0, 0, 0]])
    assert (s3.params.N, s3.params.n) == (2, 3)
    np.testing.assert_array_equal(s3.v0[0], [0.1, 0, 0])


def test_the_default_custom_layout_runs_in_the_env_and_goes_home():
    env = lagav_env.shield(lagav_env.parallel_env("custom"), "setpoint")
    obs, infos = env.reset(seed=0)
    assert infos["agent_0"]["certified"]
    policy = AnalyticPolicy(env)
    policy.reset(obs)
    while env.agents:
        obs, _, terms, _, infos = env.step(policy(obs))
    assert all(terms.values()) and all(i["arrived"] for i in infos.values())


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        ({"starts": [[0, 0], [8, 0]], "goals": [[1, 1]]}, r"goals must have the shape of starts \(2, 2\)"),
        ({"starts": [0, 1, 2], "goals": [0, 1, 2]}, r"starts must have shape \(N, 2\) or \(N, 3\)"),
        ({"starts": [[0, 0], [8, "x"]], "goals": [[1, 1], [2, 2]]}, "starts must be an array of numbers"),
        ({"starts": [[0, 0], [np.nan, 1]], "goals": [[1, 1], [2, 2]]}, "starts must be finite"),
        ({"starts": [[0, 0], [0, 0]], "goals": [[1, 1], [9, 9]]}, "start at the same position"),
        ({**SWAP3, "N": 3}, "unknown override 'N' for preset 'custom'"),
    ],
)
def test_bad_layouts_are_refused_saying_what_is_allowed(layout, message):
    with pytest.raises(ValueError, match=message):
        make_scenario("custom", np.random.default_rng(0), **layout)


def test_certify_and_reproduce_read_a_layout_file(tmp_path, capsys):
    path = tmp_path / "swarm.json"
    path.write_text(json.dumps({**SWAP3, "mu": 300.0}))
    assert main(["certify", "--layout", str(path)]) == 0
    assert "collision-free by Prop. 4.3" in capsys.readouterr().out
    out = tmp_path / "run"
    assert main(["reproduce", "--layout", str(path), "--duration", "60", "--out", str(out), "--quiet",
                 "--no-figures"]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "custom" and summary["certificate"]["collision_free"]
    assert all(a is not None for a in summary["arrival_time"])
    (tmp_path / "bad.json").write_text("[1, 2]")
    assert main(["certify", "--layout", str(tmp_path / "bad.json")]) == 2
    assert "a JSON object with 'starts' and 'goals'" in capsys.readouterr().err
