"""The shield modes, each described once: what its action means, what the kernel runs, what it
observes and reports, and whether it has a certificate (:mod:`lagav_env.shield` builds on these)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lagav_env.params import SwarmParams
from lagav_env.state import MODE_ADDITIVE, MODE_CBF, MODE_LAW, MODE_TANK


@dataclass(frozen=True)
class ShieldMode:
    """What differs between shield modes.

    ``action_kind``: ``"waypoint"`` (agent i's action ``a_i`` sets the waypoint ``q_i + L a_i``) or
    ``"force"`` (it sets the force ``force_scale(params)_i a_i`` in newtons); ``adds_avoidance``:
    the kernel adds the avoidance term and the damping to the policy's force (so a policy gives the
    objective force only); ``certified``: the mode has a certificate (``strict`` and ``robust``
    apply, and Prop. 4.4 bounds the speeds it observes); ``store``: the energy store its
    observation and info report (``"bank"`` under the banked set-point rule, ``"tank"``), if any;
    ``tracks_energy``: the kernel tracks ``W`` (``w_increase`` in the info); ``options``: the
    options of :func:`lagav_env.shield` that only this mode (and others listing them) takes.
    """

    name: str
    summary: str
    kernel_mode: int
    action_kind: str
    adds_avoidance: bool
    certified: bool
    store: str | None
    tracks_energy: bool
    options: tuple[str, ...]
    force_scale: Callable[[SwarmParams], np.ndarray] | None

    def store_for(self, params: SwarmParams) -> str | None:
        """The store this mode reports for ``params`` (the set-point mode's bank exists only under
        the banked rule)."""
        if self.store == "bank" and params.setpoint != "banked":
            return None
        return self.store


def _limits(params: SwarmParams) -> np.ndarray:
    return params.column("mu")


def _objective_limits(params: SwarmParams) -> np.ndarray:
    return params.mubar * params.column("beta")


_MODES = (
    ShieldMode(
        name="setpoint",
        summary="policy picks waypoints; the paper's law and its set-point rule do the rest (Prop. 4.3)",
        kernel_mode=MODE_LAW,
        action_kind="waypoint",
        adds_avoidance=False,
        certified=True,
        store="bank",
        tracks_energy=True,
        options=("waypoint_range", "robust"),
        force_scale=None,
    ),
    ShieldMode(
        name="tank",
        summary="policy picks the objective force; energy tanks keep W non-increasing (tank certificate)",
        kernel_mode=MODE_TANK,
        action_kind="force",
        adds_avoidance=True,
        certified=True,
        store="tank",
        tracks_energy=True,
        options=("tank_size", "robust"),
        force_scale=_objective_limits,
    ),
    ShieldMode(
        name="additive",
        summary="clip(u^L + u^a - kappa q'): NO guarantee, for comparison only",
        kernel_mode=MODE_ADDITIVE,
        action_kind="force",
        adds_avoidance=True,
        certified=False,
        store=None,
        tracks_energy=True,
        options=(),
        force_scale=_limits,
    ),
    ShieldMode(
        name="cbf",
        summary="policy picks the force; a per-agent CBF-QP (Wang, Ames, Egerstedt 2017) filters it: NOT "
        "certified, safe only while every QP is feasible (infeasible QPs are counted); for comparison",
        kernel_mode=MODE_CBF,
        action_kind="force",
        adds_avoidance=False,
        certified=False,
        store=None,
        tracks_energy=False,
        options=("cbf_gamma",),
        force_scale=_limits,
    ),
)
#: Shield mode name -> its :class:`ShieldMode`.
SHIELD_MODES_BY_NAME = {mode.name: mode for mode in _MODES}
#: Shield mode name -> what it does (the modes of :func:`lagav_env.shield`).
SHIELD_MODES = {name: mode.summary for name, mode in SHIELD_MODES_BY_NAME.items()}
#: Options that only some modes take, and those modes.
MODE_ONLY_OPTIONS = {
    option: tuple(m.name for m in SHIELD_MODES_BY_NAME.values() if option in m.options)
    for option in dict.fromkeys(o for m in SHIELD_MODES_BY_NAME.values() for o in m.options)
}
