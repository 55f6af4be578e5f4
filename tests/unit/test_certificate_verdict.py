"""The certificate's verdict: each premise of Prop. 4.3 decides it, and its boundaries sit where the proof
puts them.

Every start here is hand-built from numbers that are exact in binary floating point: double
integrators of mass 1 with ``mu = 4, kappa = 2`` (so ``eps = 1/2``, ``eta = 1`` m/s exactly) and,
for two agents under the valid packing, ``mubar = eps mu / (min(Nbar, N - 1) + beta) = 1``; radii
``R = 6, h = 5, r = 2`` (barrier ``(R + h)/2 - r = 3.5``). So the kinetic term of eq. (17) of an
agent at speed ``s`` is ``s^2 / 2``, and under the banked rule ``W(0) = V^a(0) + sum_i alpha_i + sum_i
s_i^2 / 2`` exactly. Each test names the wrong code it tells apart from the real one.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams
from lagav_env.certificate import (
    Certificate,
    Inequality,
    barrier,
    certify,
    size_alpha,
    size_tanks,
    start_energy,
    tank_certificate,
    tank_sizes,
)
from lagav_env.control.avoidance import avoidance_gradient, avoidance_scale, avoidance_slope, avoidance_value
from lagav_env.control.law import avoidance_sum

R, H, R_MIN = 6.0, 5.0, 2.0
BARRIER = 3.5


def swarm(alpha=(1.0, 1.0), setpoint="banked", h=H, r=R_MIN, packing="valid") -> SwarmParams:
    agents = tuple(AgentParams(vehicle=DoubleIntegrator(1.0), mu=4.0, kappa=2.0, alpha=a) for a in alpha)
    return SwarmParams(agents=agents, R=R, r=r, h=h, packing=packing, setpoint=setpoint)


def pair(distance=10.0, speed=(0.0, 0.0), alpha=(1.0, 1.0), at_goal=True, **kw) -> Scenario:
    """Two agents ``distance`` apart on the x axis, moving along y at ``speed``; their goals are
    their start positions (so ``q^o(0) = q(0)`` and ``V^o(0) = 0``) unless ``at_goal`` is False."""
    params = swarm(alpha, **kw)
    q0 = np.array([[0.0, 0.0], [distance, 0.0]])
    v0 = np.array([[0.0, speed[0]], [0.0, speed[1]]])
    goals = q0 if at_goal else q0 + np.array([[0.0, 20.0], [0.0, -20.0]])
    return Scenario("pair", params, q0, v0, goals)


def test_the_hand_built_numbers_are_exact():
    """The arithmetic every other test relies on (not a mutant check: a guard on the fixtures)."""
    params = swarm()
    assert params.eta.tolist() == [1.0, 1.0]
    assert params.mubar.tolist() == [1.0, 1.0] == params.mubar_valid.tolist()
    assert barrier(params) == BARRIER
    assert start_energy(pair(speed=(1.0, 1.0), alpha=(0.25, 0.5))) == 0.25 + 0.5 + 1.0


def test_a_close_start_is_not_covered_by_eq17():
    """Catches dropping the premise "initial separation >= R" from the eq. (17) verdict.

    5.5 m apart (inside R = 6): eq. (17)'s left side 3.4 < 3.5 holds, but it assumed V^a(0) = 0;
    the actual W(0) = 0.125 + 3.4 is above the barrier, so nothing is proved."""
    scenario = pair(distance=5.5, alpha=(1.7, 1.7))
    cert = certify(scenario)
    assert cert.eq17.holds
    assert cert.sharp.lhs == pytest.approx(avoidance_value(5.5, R, H) + 3.4)
    assert not cert.sharp.holds
    assert cert.failed_premises == ("initial separation >= R",)
    assert cert.actuation_bounded
    assert not cert.collision_free
    assert "NOT covered" in cert.report()


def test_eta0_below_the_actual_speeds_does_not_certify():
    """Catches dropping the premise "initial speeds <= eta0" from the eq. (17) verdict.

    With ``eta0 = 0`` the kinetic term vanishes and eq. (17) reads 3 < 3.5, but the agents move
    at 1 m/s: W(0) = 3 + 1 = 4 is above the barrier."""
    scenario = pair(speed=(1.0, 1.0), alpha=(1.5, 1.5))
    cert = certify(scenario, eta0=np.zeros(2))
    assert cert.eq17.holds and not cert.sharp.holds
    assert cert.failed_premises == ("initial speeds <= eta0",)
    assert not cert.collision_free
    assert not certify(scenario).collision_free  # with the actual speeds eq. (17) fails too


@pytest.mark.parametrize("case", ["close start", "pessimistic eta0"])
def test_the_sharp_form_alone_certifies(case):
    """Catches ``eq17 or sharp`` turned into ``and`` (and the sharp form dropped from the verdict).

    The agents start within R of each other (eq. (17) does not apply) or eta0 overstates their
    speeds (eq. (17) fails), but the actual W(0) is below the barrier: Prop. 4.3 covers them."""
    if case == "close start":
        cert = certify(pair(distance=5.5, alpha=(1.0, 1.0)))
        assert "initial separation >= R" in cert.failed_premises
    else:
        cert = certify(pair(speed=(0.5, 0.5), alpha=(1.0, 1.0)), eta0=np.full(2, 1.5))
        assert cert.kinetic_part == 2.25 and not cert.eq17.holds
    assert cert.sharp.holds
    assert cert.collision_free
    assert "verdict: collision-free by Prop. 4.3" in cert.report()


def test_eq17_at_rest_certifies_with_every_premise():
    """Catches an eq. (17) branch that ignores its own inequality (``eq17.holds`` dropped, or the
    premises joined by ``or``): a legitimate start passes, and a start that fails only eq. (17)
    and the sharp form does not."""
    ok = certify(pair(alpha=(1.0, 1.0)))
    assert ok.eq17.holds and ok.sharp.holds and ok.collision_free and ok.failed_premises == ()
    over = certify(pair(alpha=(2.0, 2.0)))
    assert not over.eq17.holds and not over.sharp.holds
    assert over.failed_premises == ("eq. (17)",)
    assert not over.collision_free


def test_a_start_exactly_at_the_barrier_is_not_certified():
    """Catches (17) (or the sharp form) as ``<=`` instead of ``<``.

    At rest on their goals (V^o(0) = 0, banks = alpha): eq. (17)'s left side and W(0) are both
    1.75 + 1.75 = 3.5 = the barrier, exactly. A pair at distance r would need W >= 3.5, which the
    energy reaches without rising: not proved. One ulp less is certified."""
    at = pair(alpha=(1.75, 1.75))
    cert = certify(at)
    assert cert.eq17.lhs == cert.eq17.rhs == BARRIER
    assert cert.sharp.lhs == BARRIER
    assert cert.eq17.margin == 0.0 and cert.sharp.margin == 0.0
    assert not cert.eq17.holds and not cert.sharp.holds
    assert not cert.collision_free
    below = math.nextafter(1.75, 0.0)
    assert certify(pair(alpha=(below, below))).collision_free  # W(0) = 3.5 - ulp
    assert not Inequality(1.0, 1.0).holds and Inequality(math.nextafter(1.0, 0.0), 1.0).holds


def test_the_tank_form_counts_the_kinetic_energy():
    """Catches the tank form of eq. (17) without its kinetic term.

    Tanks of 1.5 each (3 < 3.5) but both agents at 1 m/s: W(0) = 3 + 1 = 4 is above the barrier.
    Without the kinetic term the tank form would certify this fast start."""
    scenario = pair(speed=(1.0, 1.0))
    cert = tank_certificate(scenario, 1.5)
    assert cert.kinetic_part == 1.0
    assert cert.eq17.lhs == 4.0 and not cert.eq17.holds
    assert cert.sharp.lhs == 4.0 and not cert.sharp.holds
    assert not cert.collision_free
    slow = tank_certificate(pair(speed=(0.5, 0.5)), 1.5)  # 3 + 0.25 < 3.5
    assert slow.eq17.holds and slow.sharp.holds and slow.collision_free


def test_the_tank_certificate_at_the_barrier_and_within_R():
    """Catches the tank verdict at equality (``<=``), and the tank form applied to a close start
    (the separation premise dropped): W(0) includes V^a(0) > 0 there."""
    at = tank_certificate(pair(), 1.75)
    assert at.eq17.lhs == at.sharp.lhs == BARRIER and not at.collision_free
    close = tank_certificate(pair(distance=5.5), 1.7)  # 3.4 < 3.5 but W(0) = 3.525
    assert close.eq17.holds and not close.sharp.holds
    assert "initial separation >= R" in close.failed_premises
    assert not close.collision_free
    assert tank_certificate(pair(distance=5.5), 1.0).collision_free  # W(0) = 2.125: the sharp form


def test_a_speed_exactly_eta_satisfies_the_premise():
    """Catches ``speeds <= eta`` as ``<`` (Prop. 4.4 needs ``||q'(0)|| <= eta``), and dropping the
    speed premise from ``actuation_bounded``: one ulp above eta is not covered, whatever the energy."""
    exact = certify(pair(speed=(1.0, 0.0), alpha=(0.5, 0.5)))
    assert exact.premises["initial speeds <= eta"]
    assert exact.actuation_bounded and exact.collision_free
    fast = certify(pair(speed=(math.nextafter(1.0, 2.0), 0.0), alpha=(0.5, 0.5)))
    assert fast.failed_premises == ("initial speeds <= eta",)
    assert fast.sharp.holds and fast.eq17.holds
    assert not fast.actuation_bounded and not fast.collision_free
    tank_fast = tank_certificate(pair(speed=(math.nextafter(1.0, 2.0), 0.0)), 0.5)
    assert not tank_fast.actuation_bounded and not tank_fast.collision_free


def test_a_separation_exactly_R_satisfies_the_premise():
    """Catches ``separation >= R`` as ``>``: at exactly R the avoidance energy is 0 and eq. (17)
    applies; one ulp closer the premise fails (and V^a(0) > 0, barely)."""
    cert = certify(pair(distance=R, alpha=(1.0, 1.0)))
    assert cert.min_initial_separation == R
    assert cert.premises["initial separation >= R"] and cert.failed_premises == ()
    assert cert.sharp.lhs == 2.0  # V^a(R) = 0
    inside = certify(pair(distance=math.nextafter(R, 0.0), alpha=(1.0, 1.0)))
    assert inside.failed_premises == ("initial separation >= R",)
    assert inside.collision_free  # the sharp form still covers it


def test_a_mubar_above_the_valid_bound_is_not_covered():
    """Catches the premise "mubar from a valid neighbour bound" dropped from ``actuation_bounded``
    or from the premises: with eq. (15) as printed and nine agents in range, mubar is too large."""
    agents = tuple(
        AgentParams(vehicle=DoubleIntegrator(1.0), mu=4.0, kappa=2.0, alpha=0.01) for _ in range(10)
    )
    params = SwarmParams(agents=agents, R=6.0, r=4.0, h=5.5, packing="paper")
    assert params.nbar_paper < min(params.nbar_valid, params.N - 1)
    angle = 2 * np.pi * np.arange(10) / 10
    q0 = 40.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    cert = certify(Scenario("ring", params, q0, np.zeros_like(q0), q0))
    assert cert.sharp.holds and cert.eq17.holds
    assert cert.failed_premises == ("mubar from a valid neighbour bound",)
    assert not cert.actuation_bounded and not cert.collision_free
    valid = certify(Scenario("ring", replace(params, packing="valid"), q0, np.zeros_like(q0), q0))
    assert valid.collision_free


def test_h_equal_to_r_is_allowed():
    """Catches the premise ``r <= h < R`` as ``r < h``: Prop. 4.3 allows h = r (V^a(r) is then
    the barrier itself, (R + r)/2 - r)."""
    cert = certify(pair(h=R_MIN, alpha=(0.5, 0.5)))
    assert cert.premises["r <= h < R"]
    assert cert.collision_free
    assert barrier(swarm(h=R_MIN)) == (R + R_MIN) / 2 - R_MIN


def test_the_certificate_lists_every_premise_it_checks():
    """Catches a premise deleted from the list the certificate reports (``premises``, ``report``,
    ``as_dict``), even one that cannot fail for a validated SwarmParams."""
    cert = certify(pair())
    assert list(cert.premises) == [
        "r <= h < R",
        "kappa > gamma lam_hi / lam_lo",
        "initial separation >= R",
        "initial speeds <= eta",
        "mubar from a valid neighbour bound",
        "initial speeds <= eta0",
        "eq. (17)",
    ]
    assert all(cert.premises.values())
    tank = tank_certificate(pair(), 1.0)
    assert list(tank.premises)[-1] == "tank form of eq. (17)"
    assert tank.premises["initial speeds <= eta0"]  # eta0 are the actual speeds: always true
    out = cert.as_dict()
    assert out["collision_free"] is True and out["actuation_bounded"] is True
    assert out["eq17"] == {"lhs": 2.0, "rhs": 3.5, "margin": 1.5, "holds": True}
    assert out["failed_premises"] == []


def test_eta0_rounding_tolerance_and_validation():
    """Catches the tolerance on ``speeds <= eta0`` removed (an eta0 equal to the speeds up to
    rounding must count), and the checks on eta0 loosened or tightened: zero bounds are valid,
    negative, NaN and infinite ones are not."""
    scenario = pair(speed=(0.3, 0.7), alpha=(0.5, 0.5))
    speeds = np.array([0.3, 0.7])
    shaved = certify(scenario, eta0=speeds - 1e-14)
    assert shaved.premises["initial speeds <= eta0"]
    assert not certify(scenario, eta0=speeds - 1e-9).premises["initial speeds <= eta0"]
    at_rest = certify(pair(), eta0=np.zeros(2))
    assert at_rest.premises["initial speeds <= eta0"] and at_rest.collision_free
    for bad in ([-1e-3, 1.0], [np.nan, 1.0], [np.inf, 1.0]):
        with pytest.raises(ValueError, match="eta0 must be 2 finite non-negative"):
            certify(scenario, eta0=np.array(bad))


def test_reserve_is_added_to_both_sides_and_checked():
    """Catches the reserve dropped from either left side, and its validation loosened: a reserve
    that closes the margin exactly un-certifies the start; non-numbers, NaN and inf are refused."""
    scenario = pair(alpha=(1.0, 1.0))  # W(0) = eq. (17) = 2, margin 1.5
    cert = certify(scenario, reserve=1.0)
    assert cert.eq17.lhs == 3.0 and cert.sharp.lhs == 3.0 and cert.collision_free
    assert cert.reserve == 1.0 and cert.V0 == 2.0
    assert not certify(scenario, reserve=1.5).collision_free  # exactly at the barrier
    assert "+ reserve 1.5" in certify(scenario, reserve=1.5).report()
    for bad in ("0.1", math.nan, math.inf, -0.5):
        with pytest.raises(ValueError, match="reserve must be a finite number >= 0"):
            certify(scenario, reserve=bad)


def test_the_sharp_form_is_V0_under_eq6_and_W0_under_the_bank():
    """Catches the banks left out of (or doubled into) the sharp form, and the form's label."""
    moving = pair(alpha=(1.0, 1.0), at_goal=False)
    banked = certify(moving)
    paper = certify(replace(moving, params=replace(moving.params, setpoint="paper")))
    assert banked.form == "W(0) = V(0) + banks" and paper.form == "V(0)"
    assert banked.sharp.lhs == pytest.approx(2.0, abs=1e-15)  # V^o + (alpha - V^o) per agent
    assert 0.0 < paper.sharp.lhs < 2.0  # V^o(0) < alpha: the banks are not counted
    assert paper.eq17.lhs == banked.eq17.lhs == 2.0


def test_report_names_the_certificate_and_its_form():
    """Catches a report that mislabels the tank certificate as eq. (17) (``name == "Prop. 4.3"``
    flipped) or drops the verdict's name."""
    law = certify(pair()).report()
    assert law.startswith("eq. (17): 2.0000 < 3.5000 ? True")
    assert law.endswith("verdict: collision-free by Prop. 4.3")
    tank_cert = tank_certificate(pair(speed=(1.0, 1.0)), 1.5)
    assert tank_cert.reserve == 0.0  # the tank certificate adds no reserve
    tank = tank_cert.report()
    assert "reserve" not in tank
    assert tank.startswith("tank form of eq. (17): 4.0000 < 3.5000 ? False")
    assert "sharp W(0) = V^a + tanks + KE = 4.0000" in tank
    assert tank.endswith("verdict: NOT covered by the tank certificate")


def test_size_alpha_lands_on_the_budget_exactly():
    """Catches the eq. (17) sizing with the kinetic part added instead of subtracted (or dropped),
    the margin applied the wrong way, and the sharp bisection stopping short of the budget."""
    scenario = pair(speed=(1.0, 1.0), alpha=(0.1, 0.1), at_goal=False)
    alpha = size_alpha(scenario, margin=0.2)
    assert alpha == pytest.approx((0.8 * BARRIER - 1.0) / 2, rel=1e-15)
    cert = certify(replace(scenario, params=scenario.params.with_agents(alpha=alpha)))
    assert cert.eq17.lhs == pytest.approx(0.8 * BARRIER, rel=1e-15)
    sharp = size_alpha(scenario, form="sharp", margin=0.2)
    W0 = start_energy(replace(scenario, params=scenario.params.with_agents(alpha=sharp)))
    assert W0 == pytest.approx(0.8 * BARRIER, rel=1e-12) and W0 < 0.8 * BARRIER
    assert size_alpha(scenario, margin=0.0) == pytest.approx((BARRIER - 1.0) / 2, rel=1e-15)
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match="margin must lie in"):
            size_alpha(scenario, margin=bad)
    with pytest.raises(ValueError, match=r"kinetic part 1\.0000 alone exceeds the budget 0\.8750"):
        size_alpha(pair(speed=(1.0, 1.0)), margin=0.75)
    # r = 3: barrier 2.5, used up exactly by the kinetic part 2 + 0.5: alpha = 0 is no answer
    exact = pair(speed=(2.0, 1.0), r=3.0)
    assert barrier(exact.params) == 2.5
    with pytest.raises(ValueError, match=r"no alpha > 0 satisfies eq\. \(17\)"):
        size_alpha(exact, margin=0.0)


def test_size_alpha_sharp_form_beyond_one_and_its_refusals():
    """Catches the sharp bisection's bracket not doubling (``2 hi`` as ``1 hi`` loops for ever) or
    starting at 1, and its two refusals: a start whose avoidance energy alone uses up the budget,
    and one so close to its set-points that no alpha can use it up."""
    at_rest = pair(alpha=(0.1, 0.1))  # W(0) = 2 alpha: the sharp alpha is 1.4 > 1
    alpha = size_alpha(at_rest, form="sharp", margin=0.2)
    assert alpha == pytest.approx(1.4, rel=1e-12) and 2 * alpha < 0.8 * BARRIER
    with pytest.raises(ValueError, match="no alpha > 0 satisfies the sharp certificate"):
        size_alpha(pair(distance=2.5), form="sharp", margin=0.2)  # V^a(2.5) = 3 > 2.8
    near = Scenario(
        "near",
        swarm(setpoint="paper"),
        np.array([[0.0, 0.0], [10.0, 0.0]]),
        np.zeros((2, 2)),
        np.array([[0.3, 0.0], [10.0, 0.3]]),  # q^o(0) 0.2 m away: V^o < beta d = 0.2 for any alpha
    )
    with pytest.raises(ValueError, match="every alpha satisfies the sharp certificate"):
        size_alpha(near, form="sharp", margin=0.2)


def test_size_tanks_fills_the_budget_and_refuses_what_cannot_be():
    """Catches the tank sizing with the spent energy added instead of subtracted, the margin
    reversed, and its checks (margin in [0, 1), a start that alone uses up the budget)."""
    scenario = pair(speed=(1.0, 1.0))
    caps = size_tanks(scenario, margin=0.2)
    assert caps.tolist() == pytest.approx([(0.8 * BARRIER - 1.0) / 2] * 2, rel=1e-15)
    cert = tank_certificate(scenario, caps)
    assert cert.sharp.lhs == pytest.approx(0.8 * BARRIER, rel=1e-15) and cert.collision_free
    assert size_tanks(scenario, margin=0.0).sum() == pytest.approx(BARRIER - 1.0, rel=1e-15)
    with pytest.raises(ValueError, match="margin must lie in"):
        size_tanks(scenario, margin=1.0)
    with pytest.raises(ValueError, match="margin must lie in"):
        size_tanks(scenario, margin=-0.1)
    with pytest.raises(ValueError, match="no tank size > 0"):
        size_tanks(pair(distance=2.5), margin=0.2)  # V^a(2.5) = 3 > 2.8
    with pytest.raises(ValueError, match="no tank size > 0"):
        size_tanks(pair(distance=R_MIN), margin=0.0)  # V^a(r) = 3.5: the budget exactly used up


def test_tank_sizes_accepts_one_number_or_N_and_refuses_the_rest():
    """Catches the checks of :func:`tank_sizes` loosened or tightened (0 is a valid size)."""
    params = swarm()
    assert tank_sizes(params, 0.0).tolist() == [0.0, 0.0]
    assert tank_sizes(params, [1.0, 2.0]).tolist() == [1.0, 2.0]
    for bad in ([1.0], [1.0, -1e-9], [1.0, np.nan], [np.inf, 1.0], "x", None):
        with pytest.raises(ValueError, match="tank sizes must be 2 numbers or one"):
            tank_sizes(params, bad)
    lone = swarm(alpha=(1.0,))
    assert tank_sizes(lone, 0.5).tolist() == [0.5]
    for bad in ("x", object()):  # not a number: never an array of the right shape by accident
        with pytest.raises(ValueError, match="tank sizes must be 1 numbers or one"):
            tank_sizes(lone, bad)


def test_certificate_is_frozen_data():
    """The verdict is derived, not stored: changing a premise changes it (guards the properties)."""
    cert = certify(pair())
    broken = replace(cert, premises={**cert.premises, "initial speeds <= eta": False})
    assert isinstance(broken, Certificate)
    assert not broken.actuation_bounded and not broken.collision_free
    no_sep = replace(cert, premises={**cert.premises, "initial separation >= R": False})
    assert no_sep.collision_free  # the sharp form holds
    assert not replace(no_sep, sharp=Inequality(4.0, 3.5)).collision_free


# ---------------------------------------------------------------------------- the radii R and r


def test_the_avoidance_function_and_its_gradient_vanish_from_R_on():
    """V^a (eq. 10) and its gradient (eq. 11) are 0 at d >= R, d = R included, and not one ulp
    inside. (``d >= R`` as ``d > R`` gives the same zeros, (R - R)^2 = 0: an equivalent mutant;
    this pins the value itself.)"""
    for d in (R, math.nextafter(R, 10.0), 100.0):
        assert avoidance_value(d, R, H) == 0.0
        assert avoidance_slope(d, R, H) == 0.0
        assert avoidance_scale(d, R, H) == 0.0
    inside = math.nextafter(R, 0.0)
    assert avoidance_value(inside, R, H) > 0.0 and avoidance_slope(inside, R, H) < 0.0
    out = np.full(2, 9.0)
    assert avoidance_gradient(np.array([R, 0.0]), np.zeros(2), R, H, out) == R
    np.testing.assert_array_equal(out, 0.0)
    q = np.array([[0.0, 0.0], [R, 0.0], [R, R]])  # two pairs exactly R apart, one farther
    grad, nearest, close = np.full((3, 2), 7.0), np.empty(3), np.empty(3, dtype=np.int64)
    assert avoidance_sum(q, R, H, R_MIN, grad, nearest, close) == 0.0
    np.testing.assert_array_equal(grad, 0.0)
    assert nearest.tolist() == [R, R, R] and close.tolist() == [0, 0, 0]


def test_a_pair_exactly_r_apart_is_inside_the_avoidance_region():
    """Catches the close count (the environment's cost: the agents "within r") as ``d < r``.

    Prop. 4.3 proves ``d > r`` for all t: a pair that reaches r has broken the guarantee, so
    exactly r counts (``avoidance_sum``: ``d <= r``); one ulp farther does not."""
    grad, nearest, close = np.empty((2, 2)), np.empty(2), np.empty(2, dtype=np.int64)
    avoidance_sum(np.array([[0.0, 0.0], [R_MIN, 0.0]]), R, H, R_MIN, grad, nearest, close)
    assert nearest.tolist() == [R_MIN, R_MIN] and close.tolist() == [1, 1]
    apart = math.nextafter(R_MIN, 10.0)
    avoidance_sum(np.array([[0.0, 0.0], [apart, 0.0]]), R, H, R_MIN, grad, nearest, close)
    assert close.tolist() == [0, 0]


def test_a_start_at_distance_r_is_never_certified():
    """At d = r, V^a(r) is the barrier itself: W(0) >= barrier for any alpha, so the sharp form fails
    (and eq. (17), which needs separation >= R, does not apply)."""
    cert = certify(pair(distance=R_MIN, alpha=(1e-9, 1e-9)))
    assert cert.sharp.lhs >= BARRIER and not cert.sharp.holds
    assert cert.eq17.holds and not cert.premises["initial separation >= R"]
    assert not cert.collision_free


@pytest.mark.parametrize(("distance", "cost"), [(R_MIN, 1), (math.nextafter(R_MIN, 10.0), 0)])
def test_the_environment_costs_a_pair_exactly_r_apart(distance, cost):
    """The same boundary as the environment reports it: two agents at rest ``distance`` apart, no
    force (they stay put): ``info["cost"]`` is 1 at exactly r and 0 one ulp farther."""
    import lagav_env

    scenario = pair(distance=distance, at_goal=False)
    env = lagav_env.parallel_env(scenario=scenario, max_cycles=2)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert [infos[a]["cost"] for a in env.agents] == [cost, cost]
    assert [infos[a]["min_distance"] for a in env.agents] == [distance, distance]
