"""Norm saturation: vectors scaled into a ball, their direction kept.

``sat(x, limit) = x / max(||x|| / limit, 1)``: a row inside the ball of radius ``limit`` is
returned as it is, bit for bit; a row outside is scaled onto its sphere; a zero row stays zero.
This is the actuator limit ``||u_i|| <= mu_i`` of eq. (2) and the unit ball of the shields'
actions. Imports only numpy (the kernel in :mod:`lagav_env.sim` has its own compiled loop).
"""

from __future__ import annotations

import numbers

import numpy as np

#: Entries above this are scaled down before squaring, so that ``||x||^2`` cannot overflow (a norm
#: of inf would send the row to zero); 1e150 squared is far below the float64 maximum.
_HUGE = 1e150


def row_norms(x: np.ndarray) -> np.ndarray:
    """``||x_k||`` of each row of a finite float ``x`` (..., n), without overflow."""
    if x.size == 0 or np.abs(x).max() < _HUGE:
        return np.asarray(np.linalg.norm(x, axis=-1))
    peak = np.abs(x).max(axis=-1, keepdims=True)
    scaled = np.divide(x, peak, out=np.zeros_like(x), where=peak > 0)
    return peak[..., 0] * np.linalg.norm(scaled, axis=-1)


def _limits(limit: float | np.ndarray, shape: tuple[int, ...]) -> float | np.ndarray:
    """``limit`` as a float or a float array of the rows' ``shape``; ``ValueError`` unless >= 0."""
    if isinstance(limit, numbers.Real) or np.ndim(limit) == 0:
        value = float(limit)
        if not value >= 0:
            raise ValueError(f"limit must be >= 0 (inf for none), got {limit!r}")
        return value
    given = np.asarray(limit, dtype=float)
    try:
        given = np.broadcast_to(given, shape)
    except ValueError:
        raise ValueError(
            f"limit must be one number or one per row (shape {shape}), got shape {given.shape}"
        ) from None
    if not (given >= 0).all():
        raise ValueError(f"limit must be >= 0 (inf for none), got {limit!r}")
    return given


def saturate(x: np.ndarray, limit: float | np.ndarray = 1.0) -> np.ndarray:
    """Each row of ``x`` (..., n) into the ball of radius ``limit``: ``x / max(||x|| / limit, 1)``.

    ``limit`` (>= 0, ``inf`` for no limit) is one number or one per row, broadcast to
    ``x.shape[:-1]``. Rows inside (``||x|| <= limit``) and zero rows are returned unchanged; the
    others keep their direction with norm ``limit`` (to rounding). ``x`` must be finite. Returns a
    new float array.
    """
    out = np.array(x, dtype=float)
    norm = row_norms(out)
    limit = _limits(limit, norm.shape)
    if isinstance(limit, float) and limit > 0:
        ratio = norm / limit
    else:  # zero limits: a zero row's ratio is nan (fmax keeps the row), any other row's inf (-> 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = norm / limit
    out /= np.fmax(ratio, 1.0)[..., None]
    return out
