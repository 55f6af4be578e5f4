"""The paper's Section VI example (or any scenario), run in full and summarised (``lagav reproduce``)."""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from lagav_env import paper
from lagav_env.certificate import barrier, certify, size_alpha
from lagav_env.params import Packing, SetpointRule
from lagav_env.rollout import Trajectory, simulate
from lagav_env.scenario import Scenario
from lagav_env.state import DEFAULT_DT, DEFAULT_METHOD

#: Times at which the summary reports every agent's distance to its goal (s).
REPORT_TIMES = (400.0, 2200.0, 8800.0, 20_000.0)
#: An agent has arrived when it is this close to its goal (m).
ARRIVAL_TOLERANCE = 0.5


@dataclass(frozen=True)
class Variant:
    """Which version of the example to run.

    ``alpha``: a number, ``"table"`` (0.688 as printed), ``"certified"`` (sized by eq. (17)) or
    ``"certified-sharp"`` (sized by the sharp form), both with relative ``margin``; ``setpoint``:
    eq. (6) as printed (``"paper"``) or the banked rule.
    """

    alpha: float | str = "table"
    packing: Packing = "paper"
    margin: float = 0.1
    deadlock_escape: bool = True
    setpoint: SetpointRule = "paper"

    def scenario(self) -> Scenario:
        base = paper.section_vi(packing=self.packing, setpoint=self.setpoint)
        if self.alpha == "table":
            alpha = paper.ALPHA_TABLE_I
        elif self.alpha in ("certified", "certified-sharp"):
            form = "eq17" if self.alpha == "certified" else "sharp"
            alpha = size_alpha(base, form=form, margin=self.margin)
        elif isinstance(self.alpha, str):
            raise ValueError(
                f"alpha must be a number, 'table', 'certified' or 'certified-sharp', got {self.alpha!r}"
            )
        else:
            alpha = float(self.alpha)
        scenario = paper.section_vi(alpha=alpha, packing=self.packing, setpoint=self.setpoint)
        return replace(scenario, params=replace(scenario.params, deadlock_escape=self.deadlock_escape))


#: The named versions of the example (``lagav reproduce --variant``). ``paper``: Table I and eq. (6)
#: as printed, flaws included. ``certified``: the valid packing bound, alpha sized so that eq. (17)
#: holds with 5 % to spare (the most the initial speeds of 2 m/s leave: 10 % has no alpha > 0), and
#: the banked set-point rule.
VARIANTS = {
    "paper": Variant(),
    "certified": Variant(alpha="certified", packing="valid", margin=0.05, setpoint="banked"),
}
#: An agent that ends farther than ARRIVAL_TOLERANCE from its goal and slower than this has stalled (m/s).
STALL_SPEED = 0.01


def arrival_times(traj: Trajectory, tolerance: float = ARRIVAL_TOLERANCE) -> list[float | None]:
    """First sample time at which each agent is within ``tolerance`` of its goal (None if never)."""
    dist = np.linalg.norm(traj.q - traj.goals, axis=-1)
    out: list[float | None] = []
    for i in range(dist.shape[1]):
        hit = np.flatnonzero(dist[:, i] <= tolerance)
        out.append(float(traj.t[hit[0]]) if hit.size else None)
    return out


def summarize(scenario: Scenario, traj: Trajectory, wall_seconds: float) -> dict:
    """The figures of ``summary.json``."""
    params = scenario.params
    cert = certify(scenario)
    d = traj.diagnostics
    report_times = [t for t in REPORT_TIMES if t <= traj.t[-1] + 1e-9] or [float(traj.t[-1])]
    return {
        "scenario": scenario.name,
        "alpha": float(params.agents[0].alpha),
        "packing": params.packing,
        "deadlock_escape": params.deadlock_escape,
        "nbar": params.nbar_paper,
        "nbar_valid": params.nbar_valid,
        "nbar_used_for_mubar": params.nbar,
        "eps": params.eps.tolist(),
        "eta": params.eta.tolist(),
        "mubar": params.mubar.tolist(),
        "certificate": cert.as_dict(),
        "dt": traj.dt,
        "method": traj.method,
        "sim_seconds": float(traj.t[-1]),
        "wall_seconds": wall_seconds,
        "min_pair_distance": d.min_pair_distance,
        "min_pair_distance_time": d.min_pair_distance_time,
        "r": params.r,
        "collision": d.min_pair_distance <= params.r,
        "max_control_ratio": float(d.ratio_max.max()),
        "saturation_active": bool(d.saturated_steps.sum() > 0),
        "saturated_steps": d.saturated_steps.tolist(),
        "deadlock_escape_steps": d.deadlock_steps.tolist(),
        "setpoint": params.setpoint,
        "V0": float(traj.V[0]),
        "V_final": float(traj.V[-1]),
        "W0": float(traj.W[0]),
        "W_final": float(traj.W[-1]),
        "bank_final": traj.bank[-1].tolist(),
        "max_energy_increase": d.max_energy_excess,
        "certificate_margin": cert.sharp.margin,
        # the certificate with the run's measured rise of W as its reserve: covers this discrete run
        "certified_with_measured_rise": certify(scenario, reserve=d.max_energy_excess).collision_free,
        "max_lyapunov_increase": d.max_lyapunov_increase,
        "max_lyapunov_increase_time": d.max_lyapunov_increase_time,
        "distance_to_goal": {f"{t:g}": traj.distance_to_goal(t).tolist() for t in report_times},
        "arrival_tolerance": ARRIVAL_TOLERANCE,
        "arrival_time": arrival_times(traj),
    }


def table(summary: dict) -> str:
    """The key figures as a short text table."""
    c = summary["certificate"]
    rows = [
        ("alpha / packing", f"{summary['alpha']:.4g} / {summary['packing']}"),
        ("Nbar eq.(15) / valid", f"{summary['nbar']} / {summary['nbar_valid']}"),
        ("eq.(17) lhs < rhs", f"{c['eq17']['lhs']:.3f} < {c['eq17']['rhs']:.3f}: {c['eq17']['holds']}"),
        (
            f"sharp {c['form']} < rhs",
            f"{c['sharp']['lhs']:.3f} < {c['sharp']['rhs']:.3f}: {c['sharp']['holds']}",
        ),
        ("certified", str(c["collision_free"])),
        ("dt / method", f"{summary['dt']} / {summary['method']}"),
        ("simulated / wall (s)", f"{summary['sim_seconds']:.0f} / {summary['wall_seconds']:.1f}"),
        (
            "min pair distance (m)",
            f"{summary['min_pair_distance']:.4f} at t = {summary['min_pair_distance_time']:.2f} s "
            f"(r = {summary['r']})",
        ),
        ("max ||u_i||/mu_i", f"{summary['max_control_ratio']:.4f}"),
        ("set-point rule", summary["setpoint"]),
        ("V(0) -> V(end)", f"{summary['V0']:.4f} -> {summary['V_final']:.4f}"),
        ("W = V + banks", f"{summary['W0']:.4f} -> {summary['W_final']:.4f}"),
        (
            "max rise of W over W(0)",
            f"{summary['max_energy_increase']:.3e} (certificate margin {summary['certificate_margin']:.4f})",
        ),
        ("certified with that rise", str(summary["certified_with_measured_rise"])),
        ("max one-step rise", f"{summary['max_lyapunov_increase']:.3e}"),
    ]
    for t, dist in summary["distance_to_goal"].items():
        rows.append((f"dist. to goal at {t} s", " ".join(f"{x:.1f}" for x in dist)))
    rows.append((f"arrival (<{summary['arrival_tolerance']} m) s", _arrivals(summary["arrival_time"])))
    compare = summary.get("compared_with")
    if compare:
        rows.append((f"  {compare['variant']} variant", _arrivals(compare["arrival_time"])))
    width = max(len(k) for k, _ in rows)
    text = "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
    if summary.get("paper_comparison"):
        text += "\n\nagainst the paper's account of Section VI:\n" + "\n".join(
            f"  {line}" for line in summary["paper_comparison"]
        )
    return text


def _arrivals(times: list[float | None]) -> str:
    return " ".join("-" if a is None else f"{a:.0f}" for a in times)


def _agents(numbers) -> str:
    return ", ".join(str(k) for k in numbers)


def paper_comparison(summary: dict, final_distance: np.ndarray, final_speed: np.ndarray) -> list[str]:
    """A few lines that set a Section VI run beside the paper's account of it: who is home by
    :data:`paper.NARRATIVE_TIME`, against the agents the paper names, and why they differ.

    ``final_distance``, ``final_speed``: each agent's distance to its goal (m) and speed (m/s) at the
    end of the run, which tell stalled agents apart.
    """
    by = paper.NARRATIVE_TIME
    tol = summary["arrival_tolerance"]
    arrivals = summary["arrival_time"]
    N = len(arrivals)
    home = [i + 1 for i, a in enumerate(arrivals) if a is not None and a <= by]
    never = [i + 1 for i, a in enumerate(arrivals) if a is None]
    lines = [
        f"the paper: agents {_agents(paper.NARRATIVE_NEAR_GOAL)} near their goals within {by:g} s, "
        f"{_agents(paper.NARRATIVE_SLOWEST)} the slowest",
        f"this run: {len(home)}/{N} within {tol:g} m of their goals by {by:g} s"
        + (f" (agents {_agents(home)})" if 0 < len(home) < N else "")
        + (
            "; no agent arrives"
            if len(never) == N
            else f"; never: {_agents(never)}"
            if never
            else "; all arrive"
        ),
    ]
    arrived = sorted((a, i + 1) for i, a in enumerate(arrivals) if a is not None)
    if len(arrived) >= len(paper.NARRATIVE_SLOWEST):
        slowest = arrived[-len(paper.NARRATIVE_SLOWEST) :][::-1]
        lines.append("slowest here: " + ", ".join(f"agent {i} ({a:.0f} s)" for a, i in slowest))
    compare = summary.get("compared_with")
    if compare:
        other = sum(a is not None and a <= by for a in compare["arrival_time"])
        lines.append(f"the {compare['variant']} variant: {other}/{N} by {by:g} s")
    eq17 = summary["certificate"]["eq17"]
    if not summary["certificate"]["collision_free"]:
        lines.append(
            f"why: eq. (17) fails ({eq17['lhs']:.3f} >= {eq17['rhs']:.3f}): no proof covers this run, "
            "its separation is measured, not guaranteed"
        )
    stalled = (final_distance > tol) & (final_speed < STALL_SPEED)
    short = final_distance[stalled]
    if summary["setpoint"] == "paper" and stalled.any():
        lines.append(
            "why: eq. (6) as printed moves a set-point only by what damping dissipates, nothing at rest:"
        )
        lines.append(
            f"  {int(stalled.sum())} agents end at rest {short.min():.1f}-{short.max():.1f} m "
            "from their goals (docs/design.md#section-vi)"
        )
        lines.append("the certified law with banked set-points: lagav reproduce --variant certified")
    elif summary["setpoint"] == "banked" and not never:
        lines.append("why: the banked rule pays each set-point move from the agent's own bank, so W stays")
        lines.append(
            f"  below the barrier (largest rise {summary['max_energy_increase']:.1e}, margin "
            f"{summary['certificate_margin']:.3f}) while the agents keep moving"
        )
    elif stalled.any():
        lines.append(
            f"not home: agents {_agents(np.flatnonzero(stalled) + 1)} end at rest short of their goals"
        )
    return lines


def _compared_with(variant: str, duration: float, dt: float, record_every: float, method: str) -> dict:
    """The ``compared_with`` entry of a summary: the arrival times and distances of ``variant``."""
    other = simulate(VARIANTS[variant].scenario(), duration, dt=dt, record_every=record_every, method=method)
    return {
        "variant": variant,
        "arrival_time": arrival_times(other),
        "min_pair_distance": other.diagnostics.min_pair_distance,
        "distance_to_goal_at_400": other.distance_to_goal(400.0).tolist(),
    }


def reproduce(
    out: Path,
    scenario: Scenario | None = None,
    duration: float = paper.DURATION,
    dt: float = DEFAULT_DT,
    record_every: float = 1.0,
    figures: bool = True,
    progress: bool = True,
    method: str = DEFAULT_METHOD,
    compare: str | None = None,
) -> dict:
    """Run ``scenario`` (default: the paper variant of Section VI), write ``summary.json``,
    ``trajectories.npz`` and the figures to ``out``.

    ``compare``: the name of one of :data:`VARIANTS`, run too (in a second process, at the same time,
    without files) so that the summary (``compared_with``) and the figure set its arrival times
    beside this run's.
    """
    scenario = VARIANTS["paper"].scenario() if scenario is None else scenario
    out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:  # starts a worker on submit only
        if compare is not None:  # on a second core while this run goes
            other = pool.submit(_compared_with, compare, duration, dt, record_every, method)
        start = time.perf_counter()
        traj = simulate(
            scenario, duration, dt=dt, record_every=record_every, progress=progress, method=method
        )
        wall = time.perf_counter() - start
        summary = summarize(scenario, traj, wall)
        if compare is not None:
            summary["compared_with"] = other.result()
    if scenario.name == "paper12":
        summary["paper_comparison"] = paper_comparison(
            summary, traj.distance_to_goal(traj.t[-1]), np.linalg.norm(traj.v[-1], axis=-1)
        )
    note = "\n".join(summary.get("paper_comparison", [])) or None
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    np.savez_compressed(
        out / "trajectories.npz",
        t=traj.t,
        q=traj.q,
        u=traj.u,
        v=traj.v,
        qo=traj.qo,
        V=traj.V,
        bank=traj.bank,
        W=traj.W,
        goals=traj.goals,
    )
    if figures:
        from lagav_env import figures as fig

        fig.plot_fig3(traj, scenario.params.r, out / "fig3.png", note=note)
        fig.plot_diagnostics(
            traj,
            scenario.params.r,
            scenario.params.column("mu"),
            out / "diagnostics.png",
            barrier=barrier(scenario.params),
            tolerance=ARRIVAL_TOLERANCE,
        )
    return summary
