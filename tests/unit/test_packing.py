"""Independent checks of the packing bounds of Section IV (Props. 4.1-4.2, eqs. 12-15).

The module under test is :mod:`lagav_env.control.packing`. The tests here do not trust it: every
configuration used to challenge a bound is verified geometrically by :func:`_count_neighbours`
(observer at the origin, every neighbour within ``R`` of it, every pair -- the observer included --
more than ``r`` apart), and every packing used to challenge ``m_n`` comes from a known optimum or an
explicit lattice construction checked for overlaps.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lagav_env.control.packing import m2, mn, nbar_paper, nbar_valid, ring_counterexample, sigma

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------------------------------
# Geometry helpers (independent of the module under test)
# --------------------------------------------------------------------------------------------------


def _pairwise_min(points: np.ndarray) -> float:
    """Smallest distance between two distinct rows of ``points`` (inf for fewer than two)."""
    if len(points) < 2:
        return math.inf
    diff = points[:, None, :] - points[None, :, :]
    d = np.sqrt((diff**2).sum(axis=-1))
    d[np.diag_indices(len(points))] = np.inf
    return float(d.min())


def _count_neighbours(neighbours: np.ndarray, R: float, r: float) -> int:
    """Validate a configuration around an observer at the origin and return its neighbour count."""
    neighbours = np.asarray(neighbours, dtype=float)
    if len(neighbours) == 0:
        return 0
    dim = neighbours.shape[1]
    norms = np.linalg.norm(neighbours, axis=1)
    assert np.all(norms <= R), f"a neighbour is outside the sensing radius: max {norms.max()} > {R}"
    everyone = np.vstack([np.zeros((1, dim)), neighbours])
    dmin = _pairwise_min(everyone)
    assert dmin > r, f"two agents are not more than r = {r} apart: {dmin}"
    return len(neighbours)


def _greedy_accept(candidates: np.ndarray, R: float, r: float) -> np.ndarray:
    """Keep candidates, in order, that are within R of the origin and more than r from all kept ones
    (the observer at the origin included)."""
    dim = candidates.shape[1]
    kept = np.zeros((0, dim))
    for p in candidates:
        rho = np.linalg.norm(p)
        if not (r < rho <= R):
            continue
        if len(kept) and np.min(np.linalg.norm(kept - p, axis=1)) <= r:
            continue
        kept = np.vstack([kept, p])
    return kept


def _uniform_in_ball(rng: np.random.Generator, count: int, R: float, dim: int) -> np.ndarray:
    direction = rng.standard_normal((count, dim))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = R * rng.random(count) ** (1.0 / dim)
    return direction * radius[:, None]


def _near_boundary(rng: np.random.Generator, count: int, R: float, r: float, dim: int) -> np.ndarray:
    """Candidates in the shell R - r/2 <= |p| <= R, where most of the violating mass of eq. (15) sits."""
    direction = rng.standard_normal((count, dim))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = R - 0.5 * r * rng.random(count)
    return direction * radius[:, None]


def _max_ring_count(rho: float, r: float) -> int:
    """Largest k with chord 2 rho sin(pi/k) > r (requires rho > r)."""
    k = math.ceil(math.pi / math.asin(r / (2 * rho))) - 1
    while 2 * rho * math.sin(math.pi / (k + 1)) > r:
        k += 1
    while 2 * rho * math.sin(math.pi / k) <= r:
        k -= 1
    return k


def _ring(rho: float, count: int, phase: float = 0.0) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(count) / count
    return rho * np.stack([np.cos(a), np.sin(a)], axis=1)


def _concentric_rings(R: float, r: float, phase_rng: np.random.Generator | None = None) -> np.ndarray:
    """Rings from just inside R inwards, radial spacing just above r, each ring as full as allowed."""
    pts = []
    rho = R * (1 - 1e-9)
    while rho > r:
        k = _max_ring_count(rho, r)
        phase = 0.0 if phase_rng is None else float(phase_rng.uniform(0, 2 * np.pi))
        pts.append(_ring(rho, k, phase))
        rho -= r * (1 + 1e-6)
    return np.vstack(pts) if pts else np.zeros((0, 2))


def _hex_lattice(spacing: float, extent: float) -> np.ndarray:
    """Hexagonal lattice points (one at the origin) with |p| <= extent."""
    m = math.ceil(extent / spacing) + 2
    i, j = np.meshgrid(np.arange(-2 * m, 2 * m + 1), np.arange(-2 * m, 2 * m + 1), indexing="ij")
    x = spacing * (i + 0.5 * j)
    y = spacing * (math.sqrt(3) / 2) * j
    p = np.stack([x.ravel(), y.ravel()], axis=1)
    return p[np.linalg.norm(p, axis=1) <= extent]


def _fcc_lattice(spacing: float, extent: float) -> np.ndarray:
    """FCC lattice points (one at the origin), nearest-neighbour distance ``spacing``, |p| <= extent."""
    a = spacing * math.sqrt(2)  # cubic cell edge
    m = math.ceil(extent / a) + 2
    span = np.arange(-m, m + 1)
    cube = np.array(list(itertools.product(span, span, span)), dtype=float)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    p = (cube[:, None, :] + basis[None, :, :]).reshape(-1, 3) * a
    return p[np.linalg.norm(p, axis=1) <= extent]


def _rotation(rng: np.random.Generator, dim: int) -> np.ndarray:
    q, rr = np.linalg.qr(rng.standard_normal((dim, dim)))
    return q * np.sign(np.diag(rr))


def _e8_roots() -> np.ndarray:
    """The 240 roots of E8 (norm sqrt 2, minimum distance sqrt 2)."""
    roots = []
    for i, j in itertools.combinations(range(8), 2):
        for si, sj in itertools.product((1.0, -1.0), repeat=2):
            v = np.zeros(8)
            v[i], v[j] = si, sj
            roots.append(v)
    for signs in itertools.product((0.5, -0.5), repeat=8):
        if sum(s < 0 for s in signs) % 2 == 0:
            roots.append(np.array(signs))
    return np.array(roots)


def _d4_roots() -> np.ndarray:
    """The 24 roots of D4 (norm sqrt 2, minimum distance sqrt 2): 4-D kissing configuration."""
    roots = []
    for i, j in itertools.combinations(range(4), 2):
        for si, sj in itertools.product((1.0, -1.0), repeat=2):
            v = np.zeros(4)
            v[i], v[j] = si, sj
            roots.append(v)
    return np.array(roots)


def _cuboctahedron() -> np.ndarray:
    """12 vertices, norm sqrt 2, minimum distance sqrt 2: the 3-D kissing configuration."""
    return _d4_roots()[:, :3][np.abs(_d4_roots()[:, 3]) == 0]


# --------------------------------------------------------------------------------------------------
# 1. Known answers
# --------------------------------------------------------------------------------------------------


def test_pi_over_asin_half_is_not_exactly_six_in_floating_point():
    # The premise of the ceiling tolerance. For r = 4 the rounding happens to land below 7, so even a
    # plain ceiling gives 6 there; other scales land above 7 (see the exact-integer test below).
    assert math.pi / math.asin(0.5) != 6.0
    assert math.pi / math.asin(0.5) == pytest.approx(6.0, rel=1e-15)


@pytest.mark.parametrize("r", [k / 7 for k in range(1, 30)] + [k / 10 for k in range(1, 30)] + [4.0, 2.0])
def test_eq15_exact_integer_case_is_six_at_every_scale(r):
    # R = 1.5 r makes eq. (12) exactly 7 (ring term 6, bracket 1) so eq. (15) is exactly 6. In floating
    # point the value lands on either side of 7 (6.999999999999999 for r = 4, 7.000000000000002 for
    # r = 9/7): a plain ceiling would give 7 for some scales, the tolerant one must give 6 for all.
    R = 1.5 * r
    assert m2(r / 2, R) == pytest.approx(7.0, rel=1e-13)
    assert nbar_paper(R, r, 2) == 6


@pytest.mark.parametrize("r", [k / 7 for k in range(1, 15)] + [k / 3 for k in range(1, 15)])
@pytest.mark.parametrize(("n", "expected"), [(4, 191), (6, 2047), (8, 20479)])
def test_valid_bound_exact_integer_cases_in_higher_dimensions(r, n, expected):
    # R = 1.5 r: (R + r/2) / (r/2) = 4 and sigma_n 4^n is an integer for n = 4, 6, 8
    # (0.75 * 256 = 192, 0.5 * 4096 = 2048, 0.3125 * 65536 = 20480), minus the observer.
    assert nbar_valid(1.5 * r, r, n) == expected


def test_table_one_nbar_paper_is_six():
    assert nbar_paper(6, 4, 2) == 6
    assert isinstance(nbar_paper(6, 4, 2), int)


def test_valid_bound_for_table_one_is_twelve():
    assert nbar_valid(6, 4, 2) == 12
    assert isinstance(nbar_valid(6, 4, 2), int)


def test_m2_known_value_r6_r4_is_seven():
    # l = 2, L = 6: pi / asin(1/2) = 6, sqrt(2 * 6 / 48) + 1/2 = 1, so 6 * 1 + 1 = 7.
    assert m2(2, 6) == pytest.approx(7.0, abs=1e-12)
    assert mn(2, 6, 2) == pytest.approx(7.0, abs=1e-12)


def test_m2_closed_form_independently():
    for l, L in [(1.0, 2.0), (1.0, 3.7), (0.3, 10.0), (2.0, 8.0), (5.0, 11.0)]:
        expected = math.pi / math.asin(l / (L - l)) * (math.sqrt((L - 2 * l) * L / (12 * l * l)) + 0.5) + 1
        assert m2(l, L) == pytest.approx(expected, rel=1e-14)


def test_m2_at_the_smallest_container_is_two():
    # L = 2 l: asin(1) = pi/2, the square root vanishes: 2 * 1/2 + 1 = 2 (two circles fit exactly).
    assert m2(1.0, 2.0) == pytest.approx(2.0, abs=1e-12)


def test_sigma_values():
    assert sigma(3) == pytest.approx(0.7797, abs=1e-4)
    assert sigma(3) == pytest.approx(math.sqrt(18) * (math.acos(1 / 3) - math.pi / 3), rel=1e-15)
    for n in range(4, 30):
        assert sigma(n) == pytest.approx((n + 2) / 2 * 2 ** (-n / 2), rel=1e-15)


def test_mn_three_dimensions_is_sigma_times_ratio_cubed():
    for l, L in [(1.0, 2.0), (2.0, 8.0), (0.5, 7.3)]:
        assert mn(l, L, 3) == pytest.approx(sigma(3) * (L / l) ** 3, rel=1e-14)
    assert mn(1.0, 3.0, 5) == pytest.approx(sigma(5) * 3.0**5, rel=1e-14)


def test_nbar_known_values_in_three_dimensions():
    # Independently: ceil(sigma_3 * (6/2)^3) - 1 = ceil(21.05) - 1 and floor(sigma_3 * (8/2)^3) - 1.
    s3 = math.sqrt(18) * (math.acos(1 / 3) - math.pi / 3)
    assert nbar_paper(6, 4, 3) == math.ceil(s3 * 27) - 1 == 21
    assert nbar_valid(6, 4, 3) == math.floor(s3 * 64) - 1 == 48


def test_sigma_bounds_known_densest_packing_densities():
    # sigma_n is an upper bound on packing density: it may not be below the known lattice records.
    known = {
        3: math.pi / math.sqrt(18),  # FCC (Kepler, Hales)
        4: math.pi**2 / 16,  # D4
        5: math.pi**2 / (15 * math.sqrt(2)),  # D5
        6: math.pi**3 / (48 * math.sqrt(3)),  # E6
        7: math.pi**3 / 105,  # E7
        8: math.pi**4 / 384,  # E8 (Viazovska)
        24: math.pi**12 / math.factorial(12),  # Leech (Cohn et al.)
    }
    for n, density in known.items():
        assert sigma(n) >= density, n
    assert sigma(2) >= math.pi / math.sqrt(12) * (1 - 1e-15)


# --------------------------------------------------------------------------------------------------
# 2. The counterexample to eq. (15)
# --------------------------------------------------------------------------------------------------


def test_ring_counterexample_refutes_eq15_and_respects_valid_bound():
    R, r = 6.0, 4.0
    pts = ring_counterexample(R, r, 9)
    assert pts.shape == (10, 2)
    np.testing.assert_array_equal(pts[0], [0.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(pts[1:], axis=1), 0.99 * R, rtol=1e-14)
    # Independent geometric check: all nine within R, all ten (observer too) pairwise > r.
    assert np.all(np.linalg.norm(pts[1:], axis=1) <= R)
    assert _pairwise_min(pts) > r
    assert _pairwise_min(pts) == pytest.approx(2 * 0.99 * R * math.sin(math.pi / 9), rel=1e-12)
    count = _count_neighbours(pts[1:], R, r)
    assert count == 9
    assert count > nbar_paper(R, r, 2) == 6
    assert nbar_valid(R, r, 2) >= count


def test_ring_of_ten_at_099R_is_not_a_valid_configuration():
    # The ring construction is not being over-credited: ten do not fit at 0.99 R.
    pts = ring_counterexample(6.0, 4.0, 10)
    assert _pairwise_min(pts) <= 4.0


def test_concentric_rings_refute_eq15_for_table_one_parameters():
    # The same counterexample built by the test's own code, not the module's helper.
    ring = _ring(6.0 * (1 - 1e-9), _max_ring_count(6.0 * (1 - 1e-9), 4.0))
    count = _count_neighbours(ring, 6.0, 4.0)
    assert count == 9
    assert count > nbar_paper(6.0, 4.0, 2)


# --------------------------------------------------------------------------------------------------
# 3. The valid bound is never below a configuration
# --------------------------------------------------------------------------------------------------

RR_GRID = [(6.0, 4.0), (6.0, 5.5), (1.0, 0.999), (10.0, 4.0), (10.0, 2.5), (3.0, 1.0), (7.0, 1.5)]


@FAST
@given(
    seed=st.integers(0, 2**32 - 1),
    R=st.floats(1.0, 20.0),
    ratio=st.floats(0.2, 0.999),
    dim=st.sampled_from([2, 3]),
    boundary_first=st.booleans(),
)
def test_random_sequential_addition_never_exceeds_valid_bound(seed, R, ratio, dim, boundary_first):
    r = ratio * R
    rng = np.random.default_rng(seed)
    parts = [_uniform_in_ball(rng, 600, R, dim)]
    if boundary_first:
        parts.insert(0, _near_boundary(rng, 600, R, r, dim))
    kept = _greedy_accept(np.vstack(parts), R, r)
    count = _count_neighbours(kept, R, r)
    assert count <= nbar_valid(R, r, dim)


@pytest.mark.parametrize(("R", "r"), RR_GRID)
@pytest.mark.parametrize("dim", [2, 3])
def test_seeded_random_sequential_addition(R, r, dim):
    rng = np.random.default_rng(12345)
    best = 0
    for _ in range(5):
        cand = np.vstack([_near_boundary(rng, 400, R, r, dim), _uniform_in_ball(rng, 800, R, dim)])
        best = max(best, _count_neighbours(_greedy_accept(cand, R, r), R, r))
    assert best <= nbar_valid(R, r, dim)


@pytest.mark.parametrize(("R", "r"), RR_GRID)
@pytest.mark.parametrize("stretch", [1 + 1e-9, 1 + 1e-6, 1.01, 1.05])
def test_hexagonal_lattice_never_exceeds_valid_bound(R, r, stretch):
    pts = _hex_lattice(r * stretch, R)
    neighbours = pts[np.linalg.norm(pts, axis=1) > 0]
    count = _count_neighbours(neighbours, R, r)
    assert count <= nbar_valid(R, r, 2)


@pytest.mark.parametrize(("R", "r"), RR_GRID)
@pytest.mark.parametrize("stretch", [1 + 1e-9, 1 + 1e-6, 1.01, 1.05])
def test_fcc_lattice_never_exceeds_valid_bound(R, r, stretch):
    pts = _fcc_lattice(r * stretch, R)
    neighbours = pts[np.linalg.norm(pts, axis=1) > 0]
    count = _count_neighbours(neighbours, R, r)
    assert count <= nbar_valid(R, r, 3)


@FAST
@given(
    seed=st.integers(0, 2**32 - 1),
    R=st.floats(1.0, 15.0),
    ratio=st.floats(0.25, 0.999),
    stretch=st.floats(1 + 1e-9, 1.1),
    dim=st.sampled_from([2, 3]),
)
def test_shifted_rotated_lattices_never_exceed_valid_bound(seed, R, ratio, stretch, dim):
    # Lattice not anchored at the observer: random offset and rotation, then greedy acceptance.
    r = ratio * R
    rng = np.random.default_rng(seed)
    s = r * stretch
    pts = _hex_lattice(s, R + 2 * s) if dim == 2 else _fcc_lattice(s, R + 2 * s)
    pts = pts @ _rotation(rng, dim).T + rng.uniform(-s, s, dim)
    kept = _greedy_accept(pts, R, r)
    count = _count_neighbours(kept, R, r)
    assert count <= nbar_valid(R, r, dim)


@pytest.mark.parametrize(("R", "r"), RR_GRID)
def test_single_ring_just_inside_R_never_exceeds_valid_bound(R, r):
    rho = R * (1 - 1e-9)
    count = _count_neighbours(_ring(rho, _max_ring_count(rho, r)), R, r)
    assert count <= nbar_valid(R, r, 2)


@FAST
@given(seed=st.integers(0, 2**32 - 1), R=st.floats(1.0, 20.0), ratio=st.floats(0.15, 0.999))
def test_concentric_rings_plus_fill_never_exceed_valid_bound(seed, R, ratio):
    r = ratio * R
    rng = np.random.default_rng(seed)
    cand = np.vstack([_concentric_rings(R, r, rng), _uniform_in_ball(rng, 400, R, 2)])
    count = _count_neighbours(_greedy_accept(cand, R, r), R, r)
    assert count <= nbar_valid(R, r, 2)


@pytest.mark.parametrize("ratio", [0.5, 0.9, 0.99, 1 - 1e-6])
def test_kissing_configurations_never_exceed_valid_bound(ratio):
    # Kissing arrangements scaled to sit just inside R, with r just below their minimum distance.
    for dim, pts in [(2, _ring(math.sqrt(2), 6)), (3, _cuboctahedron()), (4, _d4_roots()), (8, _e8_roots())]:
        expected = {2: 6, 3: 12, 4: 24, 8: 240}[dim]
        assert len(pts) == expected
        R = 1.0
        scaled = pts / np.linalg.norm(pts, axis=1).max() * R * (1 - 1e-12)
        r = ratio * min(_pairwise_min(scaled), float(np.linalg.norm(scaled, axis=1).min()))
        count = _count_neighbours(scaled, R, r)
        assert count == expected
        assert count <= nbar_valid(R, r, dim)


def test_dense_constructions_exceed_eq15_somewhere():
    # Not a property of the module, a sanity check of the test's constructions: at the Table I
    # parameters the constructions here do break the paper's count, so they are strong enough.
    R, r = 6.0, 4.0
    cand = np.vstack([_concentric_rings(R, r), _hex_lattice(r * (1 + 1e-6), R)])
    count = _count_neighbours(_greedy_accept(cand, R, r), R, r)
    assert count > nbar_paper(R, r, 2)


# --------------------------------------------------------------------------------------------------
# 4. The packing bound m_n is never below known packings
# --------------------------------------------------------------------------------------------------

# Optimal container radius / circle radius for k equal circles in a circle.
CIRCLES_IN_CIRCLE = {
    1: 1.0,
    2: 2.0,
    3: 1 + 2 / math.sqrt(3),
    4: 1 + math.sqrt(2),
    5: 1 + math.sqrt(2 * (1 + 1 / math.sqrt(5))),
    6: 3.0,
    7: 3.0,
    8: 1 + 1 / math.sin(math.pi / 7),
    9: 1 + math.sqrt(2 * (2 + math.sqrt(2))),
    10: 3.813026,
    19: 1 + math.sqrt(2) + math.sqrt(6),  # Fodor (1999)
}

# Spheres in a sphere, container radius / sphere radius.
SPHERES_IN_SPHERE = {
    2: 2.0,
    4: 1 + math.sqrt(3 / 2),
    6: 1 + math.sqrt(2),
    12: 1 + math.sqrt((5 + math.sqrt(5)) / 2),
    13: 3.0,
}


def test_known_circle_packing_ratios_are_plausible():
    assert CIRCLES_IN_CIRCLE[8] == pytest.approx(3.3047, abs=1e-4)
    assert CIRCLES_IN_CIRCLE[9] == pytest.approx(3.6131, abs=1e-4)
    assert SPHERES_IN_SPHERE[12] == pytest.approx(2.902, abs=1e-3)
    # The ratios grow with k (a k-packing contains a (k-1)-packing).
    ks = sorted(CIRCLES_IN_CIRCLE)
    assert all(CIRCLES_IN_CIRCLE[a] <= CIRCLES_IN_CIRCLE[b] for a, b in itertools.pairwise(ks))


@pytest.mark.parametrize("k", sorted(k for k in CIRCLES_IN_CIRCLE if k >= 2))
@pytest.mark.parametrize("scale", [1.0, 0.37, 4.0])
def test_m2_not_below_optimal_circle_packings(k, scale):
    ratio = CIRCLES_IN_CIRCLE[k]
    l = scale
    L = scale * ratio * (1 + 1e-12)
    # k = 2 and k = 7 are exact equalities of eq. (12); allow floating-point rounding only.
    assert m2(l, L) >= k * (1 - 1e-12)
    assert mn(l, L, 2) >= k * (1 - 1e-12)


@pytest.mark.parametrize("k", sorted(SPHERES_IN_SPHERE))
def test_m3_not_below_known_sphere_packings(k):
    assert mn(1.0, SPHERES_IN_SPHERE[k] * (1 + 1e-12), 3) >= k


def _count_in_container(points: np.ndarray, l: float, L: float) -> int:
    """Number of balls of radius l centred at lattice ``points`` that lie inside the ball of radius L."""
    inside = points[np.linalg.norm(points, axis=1) <= L - l]
    if len(inside) >= 2:
        assert _pairwise_min(inside) >= 2 * l * (1 - 1e-12)
    return len(inside)


@FAST
@given(
    seed=st.integers(0, 2**32 - 1),
    ratio=st.floats(2.0, 25.0),
    dim=st.sampled_from([2, 3]),
)
def test_mn_not_below_lattice_packings_in_a_ball(seed, ratio, dim):
    # Balls of radius l = 1 centred on a touching hexagonal/FCC lattice, randomly shifted and rotated;
    # count the ones entirely inside the container of radius L = ratio.
    rng = np.random.default_rng(seed)
    L = ratio if dim == 2 else 2.0 + (ratio - 2.0) * 8.0 / 23.0  # keep 3-D containers below 10 l
    pts = _hex_lattice(2.0, L + 4) if dim == 2 else _fcc_lattice(2.0, L + 4)
    pts = pts @ _rotation(rng, dim).T + rng.uniform(-1, 1, dim)
    count = _count_in_container(pts, 1.0, L)
    assert mn(1.0, L, dim) >= count


# --------------------------------------------------------------------------------------------------
# 5. Errors
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("func", [m2, lambda l, L: mn(l, L, 2), lambda l, L: mn(l, L, 3)])
def test_container_smaller_than_two_inner_radii_raises(func):
    with pytest.raises(ValueError, match=r"outer radius L .*at least 2\*l"):
        func(1.0, 1.999)
    with pytest.raises(ValueError, match=r"outer radius L"):
        func(1.0, 0.5)


@pytest.mark.parametrize("func", [m2, lambda l, L: mn(l, L, 2), lambda l, L: mn(l, L, 3)])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_bad_inner_radius_raises(func, bad):
    with pytest.raises(ValueError, match=r"inner radius l must be a finite positive number"):
        func(bad, 10.0)


@pytest.mark.parametrize("func", [m2, lambda l, L: mn(l, L, 3)])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_outer_radius_raises(func, bad):
    with pytest.raises(ValueError, match=r"outer radius L must be finite"):
        func(1.0, bad)


@pytest.mark.parametrize("func", [nbar_paper, nbar_valid])
@pytest.mark.parametrize(("R", "r"), [(4.0, 4.0), (3.0, 4.0), (0.5, 1.0)])
@pytest.mark.parametrize("n", [2, 3])
def test_r_not_below_R_raises_naming_R_and_r(func, R, r, n):
    with pytest.raises(ValueError, match=r"sensing radius R .*larger than r") as info:
        func(R, r, n)
    assert repr(R) in str(info.value) and repr(r) in str(info.value)


@pytest.mark.parametrize("func", [nbar_paper, nbar_valid])
@pytest.mark.parametrize("bad_r", [0.0, -1.0, math.nan, math.inf])
def test_bad_avoidance_radius_raises(func, bad_r):
    with pytest.raises(ValueError, match=r"avoidance radius r"):
        func(6.0, bad_r, 2)


@pytest.mark.parametrize("func", [nbar_paper, nbar_valid])
@pytest.mark.parametrize("bad_R", [math.nan, math.inf])
def test_non_finite_sensing_radius_raises(func, bad_R):
    with pytest.raises(ValueError, match=r"sensing radius R"):
        func(bad_R, 4.0, 2)


@pytest.mark.parametrize("n", [1, 0, -3])
def test_dimension_below_two_raises(n):
    with pytest.raises(ValueError, match=r"dimension n must be an integer >= 2"):
        mn(1.0, 3.0, n)
    with pytest.raises(ValueError, match=r"dimension n"):
        sigma(n)
    with pytest.raises(ValueError, match=r"dimension n"):
        nbar_paper(6.0, 4.0, n)
    with pytest.raises(ValueError, match=r"dimension n"):
        nbar_valid(6.0, 4.0, n)


@pytest.mark.parametrize("n", [2.5, 3.0, "3"])
def test_non_integer_dimension_raises(n):
    with pytest.raises(ValueError, match=r"dimension n"):
        mn(1.0, 3.0, n)
    with pytest.raises(ValueError, match=r"dimension n"):
        nbar_valid(6.0, 4.0, n)


def test_numpy_integer_dimension_is_accepted():
    assert mn(1.0, 3.0, np.int64(3)) == pytest.approx(mn(1.0, 3.0, 3))
    assert nbar_valid(6.0, 4.0, np.int32(2)) == 12


# --------------------------------------------------------------------------------------------------
# 6. Monotonicity and scale sanity
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3, 4, 5, 8])
def test_valid_bound_never_below_paper_bound_on_a_grid(n):
    for R in [0.5, 1.0, 2.0, 6.0, 10.0, 37.0]:
        for frac in [0.01, 0.1, 0.25, 0.5, 2 / 3, 0.9, 0.999, 1 - 1e-9]:
            r = frac * R
            assert nbar_valid(R, r, n) >= nbar_paper(R, r, n), (R, r, n)


@FAST
@given(R=st.floats(0.1, 1e3), frac=st.floats(0.01, 0.9999), n=st.integers(2, 10))
def test_valid_bound_never_below_paper_bound(R, frac, n):
    r = frac * R
    assert nbar_valid(R, r, n) >= nbar_paper(R, r, n)


@FAST
@given(
    l=st.floats(1e-3, 1e3),
    a=st.floats(2.0, 200.0),
    b=st.floats(2.0, 200.0),
    n=st.integers(2, 6),
)
def test_mn_increases_with_container(l, a, b, n):
    lo, hi = sorted((a, b))
    assert mn(l, lo * l, n) <= mn(l, hi * l, n) * (1 + 1e-12)


@FAST
@given(l=st.floats(1e-3, 1e3), ratio=st.floats(2.0, 200.0), c=st.floats(1e-2, 1e2), n=st.integers(2, 6))
def test_mn_is_scale_invariant(l, ratio, c, n):
    assert mn(c * l, c * ratio * l, n) == pytest.approx(mn(l, ratio * l, n), rel=1e-9)


@FAST
@given(R=st.floats(0.1, 100.0), f1=st.floats(0.05, 0.999), f2=st.floats(0.05, 0.999), n=st.integers(2, 5))
def test_valid_bound_non_increasing_in_r(R, f1, f2, n):
    small, big = sorted((f1, f2))
    assert nbar_valid(R, small * R, n) >= nbar_valid(R, big * R, n)


def test_valid_bound_two_dimensions_at_least_six_neighbours():
    # Six neighbours on a hexagon of radius R are R apart, so with r < R six always fit.
    for R, r in [(1.0, 0.999999), (6.0, 4.0), (6.0, 5.999), (2.0, 0.3)]:
        assert nbar_valid(R, r, 2) >= 6
        hexagon = _ring(R * (1 - 1e-12), 6)
        assert _count_neighbours(hexagon, R, r) == 6
