"""Scenario presets: geometry, determinism, the certificate of Prop. 4.3, and override validation."""

import math

import numpy as np
import pytest

from lagav_env import paper
from lagav_env.certificate import certify
from lagav_env.scenario import pair_distances
from lagav_env.scenarios import PRESETS, Preset, make_scenario
from lagav_env.vehicles import DoubleIntegrator, TerrainVehicle

CONFIGURABLE = [name for name in PRESETS if name != "paper12"]
DIMENSION = {"sphere3d": 3}

OVERRIDES = [
    ("paper12", {"alpha": 0.0688, "packing": "valid"}),
    ("circle", {"N": 5, "radius": 30.0}),
    ("circle", {"R": 8.0, "r": 3.0, "h": 6.0, "beta": 2.0}),
    ("random", {"N": 8, "side": 40.0}),
    ("random", {"vehicle": "terrain", "deadlock_escape": False}),
    ("crossing", {"N": 6, "angle": 45.0, "spacing": 10.0}),
    ("crossing", {"angle": 170.0, "kappa": 6.0}),
    ("sphere3d", {"N": 20, "vehicle": "terrain"}),
    ("sphere3d", {"N": 2, "radius": 12.0}),
    ("formation", {"N": 7, "speed": 0.1, "heading": 90.0}),
    ("formation", {"N": 16, "mu": 50.0, "a": 1.0, "b": 2.0}),
]


def build(name, seed=0, **overrides):
    return make_scenario(name, np.random.default_rng(seed), **overrides)


def min_distance(q):
    return pair_distances(q).min()


def check_geometry(scenario, n):
    N, R = scenario.params.N, scenario.params.R
    assert scenario.q0.shape == scenario.goals.shape == scenario.v0.shape == (N, n)
    assert scenario.params.n == n
    assert min_distance(scenario.q0) >= R
    assert min_distance(scenario.goals) >= R


@pytest.mark.parametrize("name", list(PRESETS))
def test_defaults_build_with_separated_starts_and_goals(name):
    scenario = build(name)
    assert scenario.name == name
    check_geometry(scenario, DIMENSION.get(name, 2))
    if name not in ("paper12", "custom"):
        assert scenario.params.N == PRESETS[name].defaults["N"]
    if name != "paper12":
        assert not scenario.v0.any()


@pytest.mark.parametrize(("name", "overrides"), OVERRIDES)
def test_overrides_build(name, overrides):
    scenario = build(name, **overrides)
    check_geometry(scenario, DIMENSION.get(name, 2))
    if "N" in overrides:
        assert scenario.params.N == overrides["N"]
    for key in ("R", "r", "h"):
        if key in overrides:
            assert getattr(scenario.params, key) == overrides[key]
    for key in ("beta", "kappa", "mu", "a", "b"):
        if key in overrides:
            np.testing.assert_array_equal(scenario.params.column(key), overrides[key])
    if overrides.get("vehicle") == "terrain":
        assert all(isinstance(a.vehicle, TerrainVehicle) for a in scenario.params.agents)
        assert all(a.vehicle.n == scenario.params.n for a in scenario.params.agents)


def test_paper12_is_section_vi():
    scenario = build("paper12")
    reference = paper.section_vi()
    assert scenario.params == reference.params
    for field in ("q0", "v0", "goals"):
        np.testing.assert_array_equal(getattr(scenario, field), getattr(reference, field))
    assert build("paper12", alpha=0.5).params == paper.section_vi(alpha=0.5).params
    assert build("paper12", packing="valid").params.packing == "valid"


@pytest.mark.parametrize("name", CONFIGURABLE)
def test_default_alpha_certifies_configurable_presets(name):
    scenario = build(name)
    cert = certify(scenario)
    assert cert.collision_free, cert.report()
    # size_alpha(form="eq17", margin=0.1) with zero initial speeds: N alpha = 0.9 barrier
    assert cert.eq17.lhs == pytest.approx(0.9 * cert.eq17.rhs)


def test_paper12_is_not_certified_with_table_i():
    cert = certify(build("paper12"))
    assert not cert.collision_free
    assert not cert.eq17.holds


def test_explicit_alpha_is_kept():
    scenario = build("circle", alpha=0.01)
    np.testing.assert_array_equal(scenario.params.column("alpha"), 0.01)


@pytest.mark.parametrize("name", list(PRESETS))
def test_same_seed_same_scenario_and_no_global_rng(name):
    state = np.random.get_state()  # noqa: NPY002 (the legacy global RNG must stay untouched)
    first, second = build(name, seed=7), build(name, seed=7)
    after = np.random.get_state()  # noqa: NPY002
    assert all(np.array_equal(x, y) for x, y in zip(state, after, strict=True))
    np.testing.assert_array_equal(first.q0, second.q0)
    np.testing.assert_array_equal(first.goals, second.goals)


@pytest.mark.parametrize("name", ["random", "formation"])
def test_different_seeds_differ(name):
    assert not np.array_equal(build(name, seed=1).q0, build(name, seed=2).q0)
    if name == "random":
        assert not np.array_equal(build(name, seed=1).goals, build(name, seed=2).goals)


def test_circle_geometry():
    scenario = build("circle")
    R, N = 6.0, 12
    radius = 1.05 * R / (2 * math.sin(math.pi / N))
    np.testing.assert_allclose(np.linalg.norm(scenario.q0, axis=1), radius)
    np.testing.assert_allclose(scenario.goals, -scenario.q0)
    assert min_distance(scenario.q0) == pytest.approx(1.05 * R)
    # few agents: the 10 m floor
    np.testing.assert_allclose(np.linalg.norm(build("circle", N=3).q0, axis=1), 10.0)


def test_sphere3d_geometry():
    scenario = build("sphere3d", N=40)
    assert scenario.params.n == 3
    radii = np.linalg.norm(scenario.q0, axis=1)
    np.testing.assert_allclose(radii, radii[0])
    assert min_distance(scenario.q0) == pytest.approx(1.05 * 6.0)  # radius above the 10 m floor
    np.testing.assert_allclose(scenario.goals, -scenario.q0)


@pytest.mark.parametrize("angle", [30.0, 90.0, 150.0])
def test_crossing_geometry(angle):
    scenario = build("crossing", N=8, angle=angle)
    theta = math.radians(angle)
    directions = [np.array([1.0, 0.0]), np.array([math.cos(theta), math.sin(theta)])]
    travel = scenario.goals - scenario.q0
    lengths = np.linalg.norm(travel, axis=1)
    np.testing.assert_allclose(lengths, lengths[0])  # nobody overtakes within a stream
    for stream, direction in zip((slice(0, 4), slice(4, 8)), directions, strict=True):
        np.testing.assert_allclose(travel[stream] / lengths[stream, None], np.broadcast_to(direction, (4, 2)))
        # the goals are the starts mirrored through the crossing point (as a set)
        np.testing.assert_allclose(
            np.sort(scenario.goals[stream] @ direction), np.sort(-scenario.q0[stream] @ direction)
        )
        gaps = np.diff(np.sort(scenario.q0[stream] @ direction))
        np.testing.assert_allclose(gaps, 1.5 * 6.0)


def test_formation_goals_move_at_speed():
    speed, heading = 0.05, 30.0
    scenario = build("formation", speed=speed, heading=heading)
    assert scenario.moving_goals
    np.testing.assert_allclose(scenario.goal_path(0.0), scenario.goals)
    velocity = (scenario.goal(100.0) - scenario.goal(0.0)) / 100.0
    h = math.radians(heading)
    np.testing.assert_allclose(
        velocity, np.broadcast_to(speed * np.array([math.cos(h), math.sin(h)]), (9, 2))
    )
    # grid with spacing 1.5 R centred at the origin; starts within 0.2 R of their grid points
    assert min_distance(scenario.goals) == pytest.approx(9.0)
    np.testing.assert_allclose(scenario.goals.mean(axis=0), 0.0, atol=1e-12)
    assert np.linalg.norm(scenario.q0 - scenario.goals, axis=1).max() <= 0.2 * 6.0


def test_formation_fills_rows_for_any_n():
    goals = build("formation", N=5).goals  # 3 columns: a row of 3 and a row of 2
    assert len(np.unique(goals[:, 1])) == 2
    assert len(np.unique(goals[:, 0])) == 3


def test_heterogeneous_mass_and_mu():
    masses = [1.0 + 0.1 * i for i in range(12)]
    scenario = build("circle", mass=masses, mu=np.linspace(10, 30, 12))
    assert [a.vehicle for a in scenario.params.agents] == [DoubleIntegrator(m) for m in masses]
    np.testing.assert_allclose(scenario.params.column("mu"), np.linspace(10, 30, 12))
    assert certify(scenario).collision_free
    with pytest.raises(ValueError, match=r"mass must be one number or a sequence of N = 12"):
        build("circle", mass=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"mu\[1\] must be a finite number > 0, got -2.0"):
        build("circle", N=3, mu=[1.0, -2.0, 3.0])


def test_unknown_preset_lists_known_ones():
    with pytest.raises(ValueError, match=r"unknown preset 'nope'.*'circle'.*'sphere3d'"):
        build("nope")


def test_unknown_key_names_it_and_lists_allowed_sorted():
    with pytest.raises(ValueError, match=r"unknown override 'bogus' for preset 'circle'") as info:
        build("circle", bogus=1)
    allowed = PRESETS["circle"].allowed
    assert list(allowed) == sorted(allowed)
    assert str(list(allowed)) in str(info.value)


def test_paper12_rejects_other_keys():
    with pytest.raises(ValueError, match=r"paper12 is the paper's fixed example.*\['N'\]"):
        build("paper12", N=10)
    with pytest.raises(ValueError, match="packing must be one of"):
        build("paper12", packing="tight")


def test_crossing_rejects_odd_n():
    with pytest.raises(ValueError, match="N must be even"):
        build("crossing", N=7)


@pytest.mark.parametrize(
    ("name", "overrides", "message"),
    [
        ("circle", {"N": 1}, r"N must be an integer >= 2, got 1"),
        ("random", {"N": 4.0}, r"N must be an integer >= 2"),
        ("sphere3d", {"N": True}, r"N must be an integer >= 2"),
        ("circle", {"radius": -1.0}, r"radius must be a finite number > 0 \(m\), got -1.0"),
        ("circle", {"radius": 5.0}, r"radius must be >= 11.5911 m"),
        ("sphere3d", {"radius": 1.0}, r"radius must be >= "),
        ("crossing", {"angle": 180.0}, r"angle must lie in \(0, 180\) degrees"),
        ("crossing", {"angle": 0}, r"angle must lie in \(0, 180\) degrees"),
        ("crossing", {"spacing": 3.0}, r"spacing must be >= R = 6.0"),
        ("random", {"side": 0.0}, r"side must be a finite number > 0 \(m\), got 0.0"),
        ("random", {"N": 30, "side": 10.0}, r"could not place 30 starts.*enlarge side"),
        ("formation", {"speed": -0.1}, r"speed must be a finite number >= 0 \(m/s"),
        ("formation", {"heading": float("nan")}, r"heading must be a finite number, got nan"),
        ("circle", {"R": -6.0}, r"R must be a finite number > 0 \(m\), got -6.0"),
        ("circle", {"kappa": "fast"}, r"kappa must be a finite number, got 'fast'"),
        ("circle", {"alpha": 0.0}, r"alpha must be a finite number > 0 \(or None"),
        ("circle", {"vehicle": "car"}, r"vehicle must be one of \['double_integrator', 'terrain'\]"),
        ("circle", {"packing": "tight"}, r"packing must be one of \['valid', 'paper'\]"),
        ("circle", {"deadlock_escape": "yes"}, r"deadlock_escape must be True or False"),
        # ranges of physics parameters come from AgentParams / SwarmParams
        ("circle", {"h": 7.0}, r"h must lie in \[r, R\)"),
        ("circle", {"eps_setpoint": 1.5}, r"eps_setpoint must lie in \(0, 1\)"),
        ("circle", {"a": -1.0}, r"a must be a finite number >= 0"),
        ("random", {"vehicle": "terrain", "kappa": 0.001}, r"kappa must exceed gamma \* lam_hi / lam_lo"),
    ],
)
def test_bad_values_name_the_parameter(name, overrides, message):
    with pytest.raises(ValueError, match=message):
        build(name, **overrides)


def test_rng_must_be_a_generator():
    with pytest.raises(TypeError, match=r"numpy\.random\.Generator"):
        make_scenario("circle", 0)


def test_registry():
    for name, preset in PRESETS.items():
        assert isinstance(preset, Preset) and preset.name == name
        assert preset.env_defaults["dt"] == 0.1
        assert isinstance(preset.env_defaults["max_cycles"], int) and preset.env_defaults["max_cycles"] > 0
        with pytest.raises(TypeError):
            preset.defaults["N"] = 3  # read-only
    assert set(PRESETS["paper12"].defaults) == {"alpha", "packing"}
    for name in CONFIGURABLE:
        own = {"starts", "goals"} if name == "custom" else {"N"}
        assert own | {"R", "r", "h", "mass", "mu", "alpha", "vehicle", "setpoint"} <= set(
            PRESETS[name].defaults
        )


def test_circle_jitter_makes_seeded_episodes_differ_and_keeps_them_apart():
    plain = [make_scenario("circle", np.random.default_rng(s), N=8) for s in (0, 1)]
    np.testing.assert_array_equal(plain[0].q0, plain[1].q0)
    a, b = (make_scenario("circle", np.random.default_rng(s), N=8, jitter=1.0) for s in (0, 1))
    assert not np.allclose(a.q0, b.q0) and not np.allclose(a.goals, b.goals)
    for s in (a, b):
        assert pair_distances(s.q0).min() >= s.params.R and pair_distances(s.goals).min() >= s.params.R
        assert np.abs(np.linalg.norm(s.q0, axis=1) - np.linalg.norm(plain[0].q0, axis=1)).max() > 0
    with pytest.raises(ValueError, match=r"jitter must be a finite number >= 0 \(m\), got -1.0"):
        make_scenario("circle", np.random.default_rng(0), jitter=-1.0)
