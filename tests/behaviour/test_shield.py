"""The shields against adversarial policies, their certificates at reset, and bad input.

The fast part of the adversarial campaign (``python bench/adversarial_campaign.py`` runs 1,000+
episodes): whenever the certificate holds, ``"setpoint"`` and ``"tank"`` keep every pair more than
r apart and ``||u_i|| <= mu_i`` at every kernel step (``info["min_distance"]`` and
``info["control_ratio"]`` are extremes over the kernel steps), while ``"additive"`` lets a
collision through.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import lagav_env
from lagav_env.baselines import make_policy
from lagav_env.shield import DEFAULT_MARGIN, CertificateWarning

ADVERSARIES = ("adv-nearest", "adv-centroid", "adv-random")
CASES = {
    "circle12": ("circle", {"N": 12, "jitter": 1.0}),
    "circle24": ("circle", {"N": 24, "jitter": 1.0}),
    "random": ("random", {"N": 20}),
    "crossing": ("crossing", {"N": 12}),
    "sphere3d": ("sphere3d", {"N": 12}),
    # actuation to spare: large forces, where a careless discrete tank leaks energy
    "circle12-strong": ("circle", {"N": 12, "jitter": 1.0, "mu": 1000.0, "kappa": 1.0}),
}


def run_episode(env, policy_name: str, seed: int):
    """Extremes over one episode: (certified, min distance, max ||u||/mu, max W increase, collisions)."""
    obs, infos = env.reset(seed=seed)
    policy = make_policy(policy_name, env, seed=seed)
    certified = all(i["certified"] for i in infos.values())
    d_min, ratio, excess, collisions = np.inf, 0.0, 0.0, 0
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs))
        d_min = min(d_min, min(i["min_distance"] for i in infos.values()))
        ratio = max(ratio, max(i["control_ratio"] for i in infos.values()))
        excess = max(excess, infos["agent_0"]["w_increase"])
        collisions += sum(i["cost"] > 0 for i in infos.values())
    return certified, d_min, ratio, excess, collisions


@pytest.mark.parametrize("mode", ["setpoint", "tank"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_certified_shields_hold_against_adversaries(mode, case):
    name, overrides = CASES[case]
    env = lagav_env.shield(lagav_env.parallel_env(name, max_cycles=150, **overrides), mode, strict=True)
    r = env.scenario.params.r
    for seed, adversary in enumerate(ADVERSARIES):
        certified, d_min, ratio, _, collisions = run_episode(env, adversary, seed)
        assert certified
        assert d_min > r, (adversary, d_min)
        assert ratio <= 1.0 + 1e-12, (adversary, ratio)
        assert collisions == 0


@pytest.mark.parametrize("mode", ["tank", "setpoint"])
@pytest.mark.parametrize("case", ["circle12", "random", "circle12-strong"])
def test_margin_covers_the_discrete_increase_of_W(case, mode):
    """At the default step the largest W(t) - W(0) stays inside the default margin of the barrier:
    the tank's, and W = V + banks of the banked set-point rule (the pair terms' O(dt) error)."""
    name, overrides = CASES[case]
    env = lagav_env.shield(lagav_env.parallel_env(name, max_cycles=150, **overrides), mode)
    params = env.scenario.params
    budget = DEFAULT_MARGIN * ((params.R + params.h) / 2 - params.r)
    worst = max(run_episode(env, adversary, seed)[3] for seed, adversary in enumerate(ADVERSARIES))
    assert 0.0 <= worst < budget, (worst, budget)


def test_setpoint_shield_with_eq6_never_raises_V():
    env = lagav_env.shield(
        lagav_env.parallel_env("random", N=20, max_cycles=100, setpoint="paper"), "setpoint"
    )
    for seed, adversary in enumerate(ADVERSARIES):
        assert run_episode(env, adversary, seed)[3] <= 1e-9


def test_additive_filter_lets_a_collision_through():
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=12, max_cycles=100), "additive")
    certified, d_min, _, _, collisions = run_episode(env, "adv-centroid", 0)
    assert not certified
    assert collisions > 0 and d_min < env.scenario.params.r


@pytest.mark.parametrize("mode", ["setpoint", "tank", "additive"])
def test_shielded_env_passes_the_parallel_api_test(mode):
    env = lagav_env.shield(lagav_env.parallel_env("circle", N=4, max_cycles=30), mode)
    parallel_api_test(env, num_cycles=40)


def test_observations_gain_what_the_mode_needs():
    base = lagav_env.parallel_env("circle", N=4)
    sp = lagav_env.shield(base, "setpoint")
    obs, _ = sp.reset(seed=0)
    fields = sp.layout.unflatten(obs["agent_0"])
    state = sp.unwrapped._state
    np.testing.assert_allclose(fields["setpoint"], (state.qo - state.q)[0], rtol=1e-6)
    tk = lagav_env.shield(lagav_env.parallel_env("circle", N=4), "tank")
    obs, _ = tk.reset(seed=0)
    assert tk.layout.unflatten(obs["agent_0"])["tank"] == pytest.approx([1.0])  # full at the start
    assert list(tk.observation_layout())[-1] == "tank"
    assert tk.observation_space("agent_0").shape == obs["agent_0"].shape


def test_uncertified_start_warns_once_or_raises_when_strict():
    # paper12: eq. (15) as printed and Table I's alpha; neither certificate holds
    env = lagav_env.shield(lagav_env.parallel_env("paper12"), "setpoint")
    with pytest.warns(CertificateWarning, match=r"mubar from a valid neighbour bound"):
        _, infos = env.reset(seed=0)
    assert infos["agent_0"]["certified"] is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=1)  # warned once already
    strict = lagav_env.shield(lagav_env.parallel_env("paper12"), "setpoint", strict=True)
    with pytest.raises(ValueError, match=r"eq\. \(17\)"):
        strict.reset(seed=0)
    with pytest.raises(RuntimeError, match="finished episode"):  # no step of an unproved episode
        strict.step({a: np.zeros(2) for a in strict.possible_agents})
    too_big = lagav_env.shield(lagav_env.parallel_env("circle", N=6), "tank", tank_size=10.0, strict=True)
    with pytest.raises(ValueError, match="tank form of eq"):
        too_big.reset(seed=0)


def test_bad_input_is_rejected_with_what_is_allowed():
    base = lagav_env.parallel_env("circle", N=3)
    with pytest.raises(ValueError, match="unknown shield mode 'shield'; modes"):
        lagav_env.shield(base, "shield")
    with pytest.raises(ValueError, match="unknown shield option"):
        lagav_env.shield(base, "tank", tank=1.0)
    with pytest.raises(ValueError, match="no guarantee"):
        lagav_env.shield(base, "additive", strict=True)
    with pytest.raises(ValueError, match=r"refill must lie in \[0, 1\] \(the share of dissipation.*got 1.5"):
        lagav_env.shield(base, "tank", refill=1.5)
    with pytest.raises(ValueError, match="action_mode='unit'"):
        lagav_env.shield(lagav_env.parallel_env("circle", N=3, action_mode="newton"), "tank")
    with pytest.raises(TypeError, match=r"wraps a lagav_env\.LagavParallelEnv"):
        lagav_env.shield(lagav_env.shield(base, "tank"), "tank")
    env = lagav_env.shield(base, "tank")
    env.reset(seed=0)
    good = {a: np.zeros(2, np.float32) for a in env.agents}
    with pytest.raises(ValueError, match="must be finite"):
        env.step({**good, "agent_1": np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match=r"must have shape \(2,\)"):
        env.step({**good, "agent_1": np.zeros(3)})
    with pytest.raises(ValueError, match="unknown"):
        env.step({**good, "agent_9": np.zeros(2)})
    # out of range: norm-saturated into the unit ball, so the objective force is at most mubar beta
    _, _, _, _, infos = env.step({**good, "agent_0": np.array([50.0, 0.0])})
    params = env.scenario.params
    assert (
        infos["agent_0"]["control_ratio"]
        <= params.mubar[0] * params.agents[0].beta / params.agents[0].mu + 1e-9
    )


def test_certified_turns_false_when_the_discrete_increase_uses_up_the_margin():
    """A margin far below the measured discrete increase of W: the proof lapses, and the shield says so."""
    env = lagav_env.parallel_env("circle", N=12, jitter=1.0, mu=1000.0, kappa=1.0, max_cycles=150)
    env = lagav_env.shield(env, "tank", margin=1e-9)
    obs, infos = env.reset(seed=0)
    assert infos["agent_0"]["certified"]
    policy = make_policy("adv-centroid", env, seed=0)
    with pytest.warns(CertificateWarning, match="reached the barrier"):
        while env.agents and infos["agent_0"]["certified"]:
            obs, _, _, _, infos = env.step(policy(obs))
    assert not infos["agent_0"]["certified"] and infos["agent_0"]["w_increase"] > 1e-9
    with pytest.raises(ValueError, match=r"margin must lie in \(0, 1\)"):
        lagav_env.shield(lagav_env.parallel_env("circle", N=3), "tank", margin=0.0)
