"""Bad parameters get a clear error naming the parameter and the allowed range."""

import copy
import math
import pickle

import numba
import numpy as np
import pytest

from lagav_env import AgentParams, DoubleIntegrator, Scenario, SwarmParams, TerrainVehicle, paper


def agent(**kw):
    base = dict(vehicle=DoubleIntegrator(2.0), mu=100.0, kappa=5.0, alpha=0.5)
    base.update(kw)
    return AgentParams(**base)


def swarm(**kw):
    base = dict(agents=(agent(), agent()), R=6.0, r=4.0, h=5.5)
    base.update(kw)
    return SwarmParams(**base)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"r": 6.0}, "R must exceed the avoidance radius r"),
        ({"r": 7.0}, "R must exceed the avoidance radius r"),
        ({"h": 3.9}, r"h must lie in \[r, R\)"),
        ({"h": 6.0}, r"h must lie in \[r, R\)"),
        ({"r": 0.0}, r"r must be a finite number > 0"),
        ({"R": math.nan}, "R must be a finite number, got nan"),
        ({"n": 1}, "n must be an integer >= 2"),
        ({"packing": "tight"}, "packing must be 'valid' or 'paper'"),
        ({"agents": ()}, "at least one AgentParams"),
    ],
)
def test_swarm_rejects(kw, message):
    with pytest.raises(ValueError, match=message):
        swarm(**kw)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"mu": 0.0}, r"mu must be a finite number > 0"),
        ({"mu": -1.0}, r"mu must be a finite number > 0"),
        ({"kappa": math.inf}, "kappa must be a finite number > 0, got inf"),
        ({"alpha": 0.0}, r"alpha must be a finite number > 0"),
        ({"beta": -1.0}, r"beta must be a finite number > 0"),
        ({"b": 0.0}, r"b must be a finite number > 0"),
        ({"a": -0.1}, r"a must be a finite number >= 0 \(eq. 7\), got -0.1"),
        ({"eps_setpoint": 1.0}, r"eps_setpoint must lie in \(0, 1\)"),
        ({"delta": 0.0}, r"delta must be a finite number > 0"),
        ({"lead": 0.0}, r"lead must be a finite number > 0"),
        ({"turn": 120.0}, r"turn must lie in \[0, 90\] degrees"),
        ({"keep_right": 1.5}, r"keep_right must lie in \[0, 1\]"),
        ({"keep_right": math.nan}, r"keep_right must lie in \[0, 1\], got nan"),
    ],
)
def test_agent_rejects(kw, message):
    with pytest.raises(ValueError, match=message):
        agent(**kw)


def test_kappa_must_dominate_coriolis():
    veh = TerrainVehicle(mass=2.0, amplitude=0.5, wavenumber=1.0)
    kappa_min = veh.gamma * veh.lam_hi / veh.lam_lo
    with pytest.raises(ValueError, match=r"kappa must exceed gamma \* lam_hi / lam_lo"):
        agent(vehicle=veh, kappa=kappa_min)
    agent(vehicle=veh, kappa=kappa_min * 1.01)


@pytest.mark.parametrize("mass", [0.0, -2.0, math.nan])
def test_vehicle_mass(mass):
    with pytest.raises(ValueError, match="mass must be a finite number > 0, got"):
        DoubleIntegrator(mass)


def test_vehicle_dimension_must_match_swarm():
    veh = TerrainVehicle(mass=2.0, amplitude=0.1, wavenumber=1.0, n=3)
    with pytest.raises(ValueError, match="dimension 3, the swarm has n = 2"):
        swarm(agents=(agent(vehicle=veh),))


def test_with_agents_rejects_unknown_field():
    with pytest.raises(TypeError, match="unexpected keyword"):
        swarm().with_agents(gain=1.0)


def test_scenario_rejects_bad_states():
    p = swarm()
    good = np.array([[0.0, 0.0], [10.0, 0.0]])
    zeros = np.zeros((2, 2))
    with pytest.raises(ValueError, match=r"q0 must have shape \(2, 2\)"):
        Scenario("s", p, good[:1], zeros, good)
    bad = good.copy()
    bad[1, 0] = math.nan
    with pytest.raises(ValueError, match=r"q0 must be finite; entry \[1, 0\]"):
        Scenario("s", p, bad, zeros, good)
    with pytest.raises(ValueError, match="v0 must be finite"):
        Scenario("s", p, good, np.full((2, 2), math.inf), good)
    with pytest.raises(ValueError, match="agents 0 and 1 start at the same position"):
        Scenario("s", p, np.zeros((2, 2)), zeros, good)


def test_table_i_overrides_are_checked():
    assert paper.table_i(beta=0.5).agents[3].beta == 0.5
    with pytest.raises(ValueError, match=r"beta must be a finite number > 0"):
        paper.table_i(beta=-1.0)


@pytest.mark.parametrize("copy_of", [copy.deepcopy, copy.copy, lambda p: pickle.loads(pickle.dumps(p))])
def test_a_copied_swarm_hands_the_kernel_the_same_read_only_arrays(copy_of):
    """A copy (an env copied into a worker, a pickled scenario) rebuilds its kernel arrays read-only:
    the array types the kernel was compiled for, so the copy compiles nothing again."""
    params = swarm()
    assert "kernel" not in copy_of(params).__dict__  # nothing cached travels
    original = params.kernel  # now cached on the original
    copied = copy_of(params)
    assert copied == params
    assert "kernel" not in copied.__dict__
    assert numba.typeof(copied.kernel) == numba.typeof(original)
    for mine, theirs in zip(copied.kernel, original, strict=True):
        assert not mine.flags.writeable
        np.testing.assert_array_equal(mine, theirs)
