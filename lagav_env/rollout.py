"""Recorded closed-loop runs of a scenario on the kernel of :mod:`lagav_env.sim`."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from lagav_env.saturation import saturate
from lagav_env.scenario import Scenario
from lagav_env.sim import evaluate, run_steps
from lagav_env.state import DEFAULT_DT, DEFAULT_METHOD, Diagnostics, kernel_config


@dataclass(frozen=True)
class Trajectory:
    """A recorded run. Arrays are sampled every ``record_every`` seconds, ``T`` samples.

    ``q, v, qo, u`` have shape ``(T, N, n)`` (``u`` is the law (3) evaluated at the sample, after
    the actuator limit; with ``method="imex"`` the force applied in the step differs from it by the
    implicit objective term); ``V`` (T,) is eq. (18), ``bank`` (T, N) the banks of the banked
    set-point rule (zero under eq. (6)) and ``W`` (T,) ``= V + sum_i bank_i``, the energy that never
    rises in continuous time and that the certificate bounds. ``interval_min_distance`` (T - 1,) and
    ``interval_max_ratio`` (T - 1, N) are the smallest pair distance (below ``max(R, r)``) and the
    largest ``||u_i|| / mu_i`` over *every step* between consecutive samples (a smallest distance of
    ``max(R, r)`` or more is the one at the interval's end). ``diagnostics`` holds the
    whole-run extremes.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    qo: np.ndarray
    u: np.ndarray
    V: np.ndarray
    bank: np.ndarray
    W: np.ndarray
    goals: np.ndarray
    interval_min_distance: np.ndarray
    interval_max_ratio: np.ndarray
    diagnostics: Diagnostics
    dt: float
    method: str

    def distance_to_goal(self, time: float) -> np.ndarray:
        """``||q_i - q*_i||`` at the sample nearest ``time``, shape (N,)."""
        k = int(np.argmin(np.abs(self.t - time)))
        return np.linalg.norm(self.q[k] - self.goals[k], axis=-1)


def simulate(
    scenario: Scenario,
    duration: float,
    dt: float = DEFAULT_DT,
    record_every: float = 1.0,
    progress: bool = False,
    method: str = DEFAULT_METHOD,
) -> Trajectory:
    """Integrate ``scenario`` for ``duration`` seconds with step ``dt``, recording every ``record_every``.

    ``duration`` and ``record_every`` are rounded to whole numbers of steps; the last recording
    interval is shorter when they do not divide. Raises ``FloatingPointError`` if the state stops
    being finite.
    """
    for name, value in (("duration", duration), ("dt", dt), ("record_every", record_every)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite positive number of seconds, got {value!r}")
    params = scenario.params
    ag = params.kernel
    cfg = kernel_config(params, method)
    steps_per_record = max(1, round(record_every / dt))
    total_steps = max(1, round(duration / dt))
    n_records = math.ceil(total_steps / steps_per_record)  # the last interval may be shorter
    state = scenario.initial_state()
    diagnostics = Diagnostics(params.N)
    T = n_records + 1
    shape = (T, params.N, params.n)
    rec = {k: np.empty(shape) for k in ("q", "v", "qo", "u", "goals")}
    t = np.empty(T)
    V = np.empty(T)
    bank = np.empty((T, params.N))
    interval_min = np.empty(T - 1)
    interval_ratio = np.empty((T - 1, params.N))

    def record(k: int, time: float) -> np.ndarray:
        u, _, _, V[k], nearest, _ = evaluate(state.q, state.v, state.qo, ag, cfg)
        rec["q"][k], rec["v"][k], rec["qo"][k] = state.q, state.v, state.qo
        rec["u"][k] = saturate(u, ag.mu)
        rec["goals"][k] = scenario.goal(time)
        bank[k] = state.store
        t[k] = time
        return nearest

    diagnostics.note_state(record(0, 0.0), 0.0)
    time = 0.0
    with _progress(n_records, progress) as bar:
        if not bar.disable:  # compile (or load) the kernel on a copy first, so that the ETA is the run's
            goal0, still = scenario.goal(0.0), np.zeros((params.N, params.n))
            run_steps(params, copy.deepcopy(state), dt, 1, Diagnostics(params.N), cfg, goal0, still)
            bar.set_description("simulating")
            bar.reset()
        for k in range(n_records):
            steps = min(steps_per_record, total_steps - k * steps_per_record)
            goal0 = scenario.goal(time)
            span = steps * dt
            goal_vel = (scenario.goal(time + span) - goal0) / span
            run_steps(params, state, dt, steps, diagnostics, cfg, goal0, goal_vel)
            interval_min[k], interval_ratio[k] = diagnostics.close_window()
            time = (k * steps_per_record + steps) * dt
            if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.v))):
                raise FloatingPointError(f"the state stopped being finite before t = {time} s")
            record(k + 1, time)
            bar.update(1)
    W = V + bank.sum(axis=1)
    diagnostics.note_final(W[-1], time, dt)
    return Trajectory(
        t=t,
        V=V,
        bank=bank,
        W=W,
        interval_min_distance=interval_min,
        interval_max_ratio=interval_ratio,
        diagnostics=diagnostics,
        dt=dt,
        method=method,
        **rec,
    )


def _progress(total: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, disable=not enabled, unit="rec", desc="compiling the kernel", leave=False)
