"""Packing bounds on how many agents can sense one agent at once (Section IV, eqs. 12-15).

While every pair stays more than ``r`` apart, the agents are centres of disjoint balls of radius
``r/2``. Counting how many such balls fit in a region bounds the number of neighbours that can be
inside the sensing radius ``R`` of one agent at the same time.

Two counts are provided:

* :func:`nbar_paper` -- eq. (15) exactly as printed, ``ceil(m_n(r/2, R)) - 1``. It packs the
  neighbours' balls into the ball of radius ``R``, but a neighbour at distance ``R`` has its ball
  reaching out to ``R + r/2``, so the count is **not a valid bound**: for ``R = 6, r = 4`` it gives
  6 while nine agents fit (see :func:`ring_counterexample`). It is kept only to reproduce the
  paper's Table I.
* :func:`nbar_valid` -- ``floor(m_n(r/2, R + r/2)) - 1``: every ball, the observer's included,
  lies inside the ball of radius ``R + r/2`` around the observer, and the number of balls is a
  whole number no larger than ``m_n``, so ``floor`` (not eq. (15)'s ``ceil``) already bounds it:
  12 for ``R = 6, r = 4``. This is the count the package uses wherever a guarantee depends on it
  (eq. (16), certificates, observation slots).
"""

from __future__ import annotations

import math

import numpy as np

# Relative tolerance within which a bound counts as the integer it rounds to: floating point puts
# exact integers of eq. (12) just below (m_2(2, 6) = 6.999999999999999) or above them (r = 9/7,
# R = 1.5 r gives 7.000000000000002), which would move a ceiling or a floor by one.
_INT_RTOL = 1e-9


def _check_radii(l: float, L: float) -> None:
    if not (math.isfinite(l) and l > 0):
        raise ValueError(f"inner radius l must be a finite positive number, got {l!r}")
    if not (math.isfinite(L) and L >= 2 * l):
        raise ValueError(
            f"outer radius L must be finite and at least 2*l = {2 * l!r} (Props. 4.1-4.2), got {L!r}"
        )


def m2(l: float, L: float) -> float:
    """Eq. (12): upper bound on the number of disks of radius ``l`` packed in a disk of radius ``L``.

    ``m_2(l, L) <= pi / asin(l / (L - l)) * (sqrt((L - 2 l) L / (12 l^2)) + 1/2) + 1``,
    valid for ``L >= 2 l`` (Prop. 4.1).
    """
    _check_radii(l, L)
    ring = math.pi / math.asin(l / (L - l))
    return ring * (math.sqrt((L - 2 * l) * L / (12 * l * l)) + 0.5) + 1.0


def sigma(n: int) -> float:
    """Packing-density bound sigma_n of Prop. 4.2.

    ``sigma_3 = sqrt(18) (acos(1/3) - pi/3) ~ 0.7797`` and ``sigma_n = (n + 2)/2 * 2^(-n/2)`` for
    ``n >= 4``. For ``n = 2`` (Remark 4.2) the same volume argument holds with the planar density
    bound ``pi / sqrt(12)``, but eq. (12) is smaller and is the one used.
    """
    if n == 2:
        return math.pi / math.sqrt(12.0)
    if n == 3:
        return math.sqrt(18.0) * (math.acos(1.0 / 3.0) - math.pi / 3.0)
    if n >= 4:
        return (n + 2) / 2 * 2.0 ** (-n / 2)
    raise ValueError(f"dimension n must be an integer >= 2, got {n!r}")


def mn(l: float, L: float, n: int) -> float:
    """Eqs. (12)-(13): bound on the number of ``n``-balls of radius ``l`` in an ``n``-ball of radius ``L``.

    ``n = 2`` uses eq. (12); ``n >= 3`` uses eq. (13), ``m_n = sigma_n (L / l)^n``.
    """
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"dimension n must be an integer >= 2, got {n!r}")
    if n == 2:
        return m2(l, L)
    _check_radii(l, L)
    return sigma(n) * (L / l) ** n


def _near_integer(x: float) -> int | None:
    nearest = round(x)
    return int(nearest) if abs(x - nearest) <= _INT_RTOL * max(1.0, abs(x)) else None


def _ceil(x: float) -> int:
    """Ceiling that treats values within a relative 1e-9 of an integer as that integer."""
    nearest = _near_integer(x)
    return math.ceil(x) if nearest is None else nearest


def _floor(x: float) -> int:
    """Floor that treats values within a relative 1e-9 of an integer as that integer."""
    nearest = _near_integer(x)
    return math.floor(x) if nearest is None else nearest


def _check_sensing(R: float, r: float) -> None:
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"avoidance radius r must be finite and positive, got {r!r}")
    if not (math.isfinite(R) and R > r):
        raise ValueError(f"sensing radius R must be finite and larger than r = {r!r}, got {R!r}")


def nbar_paper(R: float, r: float, n: int) -> int:
    """Eq. (15) as printed: ``ceil(m_n(r/2, R)) - 1``. NOT a valid bound (see module docstring).

    Needs ``R > r`` (the paper's ``r < R``). Use only to reproduce Table I.
    """
    _check_sensing(R, r)
    return _ceil(mn(r / 2, R, n)) - 1


def nbar_valid(R: float, r: float, n: int) -> int:
    """Valid neighbour bound ``floor(m_n(r/2, R + r/2)) - 1``.

    With all pairwise distances above ``r``, the balls of radius ``r/2`` around the observer and
    around every agent within ``R`` of it are disjoint and lie in the ball of radius ``R + r/2``
    around the observer. At most ``floor(m_n)`` such balls fit; subtracting the observer leaves the
    neighbours.
    """
    _check_sensing(R, r)
    return _floor(mn(r / 2, R + r / 2, n)) - 1


def ring_counterexample(R: float, r: float, count: int) -> np.ndarray:
    """Positions of ``count`` agents on a circle just inside ``R`` around an agent at the origin.

    Returns an array of shape ``(count + 1, 2)``, the observer first. The ring radius is
    ``0.99 R``; the caller checks that neighbours are more than ``r`` apart (for ``R = 6, r = 4`` nine
    fit: ``2 * 5.94 * sin(pi / 9) = 4.06 > 4``), which refutes eq. (15)'s count of 6.
    """
    angles = 2 * np.pi * np.arange(count) / count
    ring = 0.99 * R * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return np.vstack([np.zeros((1, 2)), ring])
