"""``lagav campaign``: adversaries against the certified shields on thousands of seeded starts.

Every start k is drawn from its own generator ``default_rng([seed, k])`` (so a start does not
depend on how many there are, on the workers or on resuming): a preset of
:data:`~lagav_env.scenarios.PRESETS`, N in ``[min_n, max_n]`` where the preset takes N (``paper12``
is fixed at 12, ``crossing`` rounds N up to even), its geometry at 1.0-1.3 times the tightest
spacing that keeps every pair R apart (so eq. (17)'s separation premise holds and the adversaries
meet at once), random physics (R, r, h, per-agent masses and force limits, damping, terrain
vehicles in a fifth of the starts) with ``alpha`` sized by the preset (``paper12``:
:func:`~lagav_env.certificate.size_alpha` with the valid packing bound, or Table I as printed,
uncertified, in half of its starts), and a policy: one of the adversaries of
:mod:`lagav_env.baselines.adversarial`, ``mix-agent`` (each agent draws one adversary for the
episode) or ``mix-window:W`` (each agent redraws its adversary every W steps).

Each start runs under every certified mode (``setpoint``, with the banked set-point rule, and
``tank``) and, every ``additive_every``-th start, under ``additive`` (no guarantee), the contrast.
Per episode the kernel reports, over every kernel step, the smallest pair distance and the
largest requested ``||u_i|| / mu_i`` before the actuator limit (the kernel caps the applied
force at mu_i, so the applied force alone proves nothing; the proofs need the cap never to bind,
Prop. 4.3(ii) and 4.4), and it counts the kernel steps in which the cap bound. Independently of
those, the recorded states give the pair distances at every environment step and, for double
integrators, the mean applied force over each step, ``m_i (v_i(t + dt) - v_i(t)) / dt``, whose
norm cannot exceed the largest applied force. A **failure** is an episode under a certified mode
whose reset reported ``certified=True`` with a pair at distance <= r or a force above mu_i by any
of these measures: it is saved as ``failures/<start>_<mode>.npz`` (the task, its configuration,
the trajectory), replayable with ``--replay``, and the command exits 1. Uncertified starts carry
no guarantee: they are counted apart, never failures.

Outputs in ``--out``: ``campaign.json`` (the settings; resuming requires the same ones),
``episodes.csv`` (one line per episode, appended as episodes finish: a rerun skips the episodes
already in it), ``summary.md`` and ``summary.csv`` (:data:`SUMMARY_COLUMNS` per mode and preset).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from lagav_env import checks
from lagav_env._cli_checks import UsageError, entry_point, integer, out_folder
from lagav_env.baselines.adversarial import CentroidAdversary, NearestNeighbourAdversary, RandomAdversary
from lagav_env.baselines.common import ActionDict, Baseline, ObsDict
from lagav_env.baselines.evaluate import _ignore_interrupts, make_env
from lagav_env.baselines.registry import make_policy
from lagav_env.scenario import pair_distances
from lagav_env.scenarios import PRESETS, fibonacci_sphere, make_scenario
from lagav_env.shield import CertificateWarning
from lagav_env.vehicles import DOUBLE_INTEGRATOR

#: Modes whose certificate claims a guarantee, and the contrast without one.
CERTIFIED_MODES = ("setpoint", "tank")
CONTRAST_MODE = "additive"
#: The adversaries of baselines/ (registry names) and the mixtures of them.
ADVERSARIES = ("adv-nearest", "adv-centroid", "adv-random")
MIXTURES = ("mix-agent", "mix-window")
#: ``mix-window:W`` redraws every W steps, W drawn from this range (inclusive).
WINDOW_RANGE = (5, 30)
#: Tolerances of the checks: the requested force ratio (rounding of the kernel's own norm) and the
#: state's mean force (rounding of m dv / dt).
RATIO_TOL, STATE_FORCE_TOL = 1e-12, 1e-9
#: ``paper12`` with the valid packing bound is certified with ``alpha`` sized at this margin (its
#: initial kinetic part alone is 0.905 of the barrier: the presets' 10 % does not fit).
PAPER12_MARGIN = 0.05
#: The settings a resumed run must share with the run it continues.
SETTINGS = ("seed", "steps", "additive_every", "modes", "presets", "min_n", "max_n")
#: Per-episode CSV columns.
EPISODE_COLUMNS = (
    "start", "mode", "scenario", "N", "n", "policy", "seed", "steps", "overrides", "vehicle",
    "certified", "certified_end", "r", "min_distance", "min_distance_states", "collided",
    "collision_agent_steps", "max_requested_ratio", "saturated_kernel_steps", "max_state_force_ratio",
    "max_w_increase", "shield_rate", "failure",
)  # fmt: skip
#: Summary columns: (key, header).
SUMMARY_COLUMNS = (
    ("mode", "mode"),
    ("scenario", "preset"),
    ("episodes", "episodes"),
    ("certified", "certified"),
    ("uncertified", "uncertified"),
    ("closer_than_r", "certified: pair <= r"),
    ("over_mu", "certified: force > mu"),
    ("failures", "failures"),
    ("min_distance_over_r", "certified: min distance / r"),
    ("max_requested_ratio", "certified: max requested u/mu"),
    ("collided", "collision episodes (all)"),
    ("min_distance_all", "min distance / r (all)"),
)


@dataclass(frozen=True)
class Task:
    """One episode: start ``start`` of the campaign under ``mode`` (picklable, JSON-able)."""

    start: int
    mode: str
    scenario: str
    overrides: tuple[tuple[str, Any], ...]
    policy: str
    seed: int
    steps: int

    def config(self) -> dict[str, Any]:
        """The task as JSON-able data (overrides as a dict; arrays as lists)."""
        return {**asdict(self), "overrides": dict(self.overrides)}

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Task:
        return cls(**{**config, "overrides": _frozen(config["overrides"])})


def _frozen(overrides: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    """Overrides as a sorted tuple of items, sequences as tuples (hashable, picklable)."""

    def freeze(value: Any) -> Any:
        return tuple(freeze(v) for v in value) if isinstance(value, (list, tuple)) else value

    return tuple(sorted((k, freeze(v)) for k, v in overrides.items()))


# -- drawing the starts ---------------------------------------------------------------------------


def draw_start(
    seed: int, index: int, presets: Sequence[str], min_n: int, max_n: int
) -> tuple[str, dict, str]:
    """Start ``index`` of the campaign seeded ``seed``: ``(preset, overrides, policy)``, drawn from
    ``default_rng([seed, index])`` alone (see the module). Draws whose overrides a preset refuses
    (``ValueError``) are redrawn from the same generator."""
    rng = np.random.default_rng([seed, index])
    scenario = str(rng.choice(list(presets)))
    for _ in range(20):
        overrides = _draw_overrides(rng, scenario, int(rng.integers(min_n, max_n + 1)))
        try:
            make_scenario(scenario, np.random.default_rng(0), **overrides)
        except ValueError:
            continue
        return scenario, overrides, _draw_policy(rng)
    raise RuntimeError(f"start {index}: no valid draw for {scenario!r} in 20 attempts")


def _draw_policy(rng: np.random.Generator) -> str:
    name = str(rng.choice(ADVERSARIES + MIXTURES))
    return (
        f"{name}:{int(rng.integers(WINDOW_RANGE[0], WINDOW_RANGE[1] + 1))}" if name == "mix-window" else name
    )


def _draw_overrides(rng: np.random.Generator, scenario: str, N: int) -> dict[str, Any]:
    """The overrides of one start of ``scenario`` with N agents (``paper12``: N ignored)."""
    if scenario == "paper12":
        if rng.random() < 0.5:
            return {}  # Table I as printed: not certified, counted apart
        base = make_scenario("paper12", np.random.default_rng(0), packing="valid")
        from lagav_env.certificate import size_alpha

        return {"packing": "valid", "alpha": size_alpha(base, "eq17", PAPER12_MARGIN)}
    common = _draw_physics(rng, N)
    R, tight = common["R"], rng.uniform(1.0, 1.3)  # spacing in units of the tightest allowed
    if scenario == "circle":
        jitter = float(rng.uniform(0.0, 1.0))
        return {
            **common,
            "N": N,
            "jitter": jitter,
            "radius": (tight * R + 2 * jitter) / (2 * math.sin(math.pi / N)),
        }
    if scenario == "random":
        return {**common, "N": N, "side": float(rng.uniform(0.8, 1.1) * 1.6 * R * math.sqrt(N))}
    if scenario == "crossing":
        return {**common, "N": N + N % 2, "angle": float(rng.uniform(30.0, 150.0)), "spacing": tight * R}
    if scenario == "sphere3d":
        return {**common, "N": N, "radius": tight * R / float(pair_distances(fibonacci_sphere(N)).min())}
    if scenario == "formation":
        return {
            **common,
            "N": N,
            "speed": float(rng.uniform(0.0, 0.2)),
            "heading": float(rng.uniform(0, 360)),
        }
    if scenario == "custom":
        return {**common, **_draw_layout(rng, N, int(rng.choice([2, 3])), tight * R)}
    raise ValueError(f"unknown preset {scenario!r}; known: {sorted(PRESETS)}")


def _draw_physics(rng: np.random.Generator, N: int) -> dict[str, Any]:
    """Common overrides: R, r, h (r < h < R), per-agent masses and limits, damping, the vehicle."""
    R = float(rng.uniform(5.0, 8.0))
    r = float(rng.uniform(0.25, 0.45) * R)
    terrain = bool(rng.random() < 0.2)
    return {
        "R": R,
        "r": r,
        "h": float(rng.uniform(r + 0.1 * (R - r), R - 0.1 * (R - r))),
        "mass": [float(m) for m in rng.uniform(0.5, 2.0, N)],
        "mu": [float(m) for m in rng.uniform(200.0, 1000.0, N)],
        "kappa": float(rng.uniform(2.0 if terrain else 1.0, 3.0)),
        "vehicle": "terrain" if terrain else "double_integrator",
    }


def _draw_layout(rng: np.random.Generator, N: int, n: int, spacing: float) -> dict[str, Any]:
    """``custom``: starts and goals on random sites of a cubic lattice of ``spacing`` in n dimensions
    (so every pair is at least ``spacing`` apart), moving at up to 0.5 m/s in half of the starts."""
    side = math.ceil(N ** (1 / n)) + 1
    sites = np.stack(np.meshgrid(*[np.arange(side)] * n, indexing="ij"), axis=-1).reshape(-1, n) * spacing
    starts, goals = sites[rng.permutation(len(sites))[:N]], sites[rng.permutation(len(sites))[:N]]
    speed = rng.uniform(0.0, 0.5, (N, 1)) if rng.random() < 0.5 else np.zeros((N, 1))
    direction = rng.normal(size=(N, n))
    velocities = speed * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    return {"starts": starts.tolist(), "goals": goals.tolist(), "velocities": velocities.tolist()}


@dataclass(frozen=True)
class Plan:
    """What a campaign draws and runs: its settings (:data:`SETTINGS`), whatever its number of starts."""

    seed: int
    steps: int
    additive_every: int
    modes: tuple[str, ...] = CERTIFIED_MODES
    presets: tuple[str, ...] = tuple(PRESETS)
    min_n: int = 2
    max_n: int = 50

    def modes_of(self, k: int) -> tuple[str, ...]:
        """Start k's modes: the certified ones, and ``additive`` if k is a multiple of ``additive_every``
        (0: never)."""
        contrast = (CONTRAST_MODE,) if self.additive_every and k % self.additive_every == 0 else ()
        return (*self.modes, *contrast)

    def tasks(self, k: int, modes: Sequence[str] | None = None) -> list[Task]:
        """Start k under ``modes`` (default :meth:`modes_of`), episode seed ``seed + k``."""
        scenario, overrides, policy = draw_start(self.seed, k, self.presets, self.min_n, self.max_n)
        return [
            Task(k, mode, scenario, _frozen(overrides), policy, self.seed + k, self.steps)
            for mode in (self.modes_of(k) if modes is None else modes)
        ]


def tasks_for(plan: Plan, starts: int) -> list[Task]:
    """Every episode of the first ``starts`` starts of ``plan``, start by start."""
    return [task for k in range(starts) for task in plan.tasks(k)]


def run_start(plan: Plan, k: int, modes: Sequence[str]) -> list[tuple[Task, dict, dict | None]]:
    """Draw start k of ``plan`` (in the worker: the parent draws nothing) and run it under ``modes``:
    each episode's ``(task, row, trajectory or None)`` (:func:`run_case`)."""
    return [(task, *run_case(task)) for task in plan.tasks(k, modes)]


# -- the mixed adversaries --------------------------------------------------------------------------


class MixedAdversary(Baseline):
    """Each agent plays one of :data:`ADVERSARIES`, drawn uniformly per agent; ``window`` None keeps
    the draw for the episode, ``window`` = W redraws every agent's every W steps. The members are
    seeded from ``seed``'s spawned sequences, the draws from ``seed`` itself."""

    MEMBERS = (NearestNeighbourAdversary, CentroidAdversary, RandomAdversary)

    def __init__(self, env: Any, seed: int | None = None, window: int | None = None):
        super().__init__(env, seed)
        if window is not None:
            window = checks.integer("window", window, minimum=1, note="(steps)")
        children = np.random.SeedSequence(seed).spawn(len(self.MEMBERS))
        self.members = [
            cls(env, seed=np.random.default_rng(s)) for cls, s in zip(self.MEMBERS, children, strict=True)
        ]
        self.window = window
        self.steps = 0
        self.choice = self.rng.integers(len(self.members), size=env.N)

    def __call__(self, observations: ObsDict) -> ActionDict:
        if self.window is not None and self.steps and self.steps % self.window == 0:
            self.choice = self.rng.integers(len(self.members), size=self.env.N)
        self.steps += 1
        actions = [member(observations) for member in self.members]
        return {a: actions[self.choice[i]][a] for i, a in enumerate(self.env.possible_agents)}


def build_policy(spec: str, env: Any, seed: int) -> Baseline:
    """The policy of ``spec``: a registry name, ``mix-agent`` or ``mix-window:W``."""
    if spec == "mix-agent":
        return MixedAdversary(env, seed)
    if spec.startswith("mix-window:"):
        return MixedAdversary(env, seed, window=int(spec.split(":", 1)[1]))
    return make_policy(spec, env, seed=seed)


# -- one episode ------------------------------------------------------------------------------------


def state_min_distance(q: np.ndarray) -> float:
    """The smallest pair distance of positions ``q`` (N, n) (inf for a lone agent)."""
    return float(pair_distances(q).min()) if len(q) > 1 else math.inf


def state_force_ratio(mass: np.ndarray, mu: np.ndarray, v0: np.ndarray, v1: np.ndarray, dt: float) -> float:
    """Largest ``||m_i (v1_i - v0_i) / dt|| / mu_i``: a double integrator's mean applied force over
    a step of ``dt`` against its limit (at most the largest applied force in that step)."""
    return float((mass * np.linalg.norm(v1 - v0, axis=1) / dt / mu).max())


def run_case(task: Task, keep: bool = False) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """Run ``task`` to its end: its CSV row (:data:`EPISODE_COLUMNS`) and, if it failed or
    ``keep``, its trajectory (``q``, ``v`` at every environment step from the reset on, per-step
    ``min_distance`` and ``requested_ratio`` from the kernel)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)  # recorded as "certified" instead
        env = make_env(task.scenario, task.mode, task.overrides, task.steps)
        policy = build_policy(task.policy, env, task.seed)
        observations, infos = env.reset(seed=task.seed)
    policy.reset(observations)
    base, agents = env.unwrapped, env.possible_agents
    certified = bool(infos[agents[0]]["certified"])  # the reset's certificate for this start
    params = base.scenario.params
    state = base._state
    q, v, nearest, requested = [state.q.copy()], [state.v.copy()], [], []
    hits = 0
    active = 0
    while env.agents:
        observations, _, _, _, infos = env.step(policy(observations))
        q.append(state.q.copy())
        v.append(state.v.copy())
        nearest.append(min(infos[a]["min_distance"] for a in agents))
        requested.append(max(infos[a]["control_ratio"] for a in agents))
        hits += sum(infos[a]["cost"] > 0 for a in agents)
        active += sum(bool(infos[a].get("shield_active", False)) for a in agents)
    env.close()
    q, v = np.array(q), np.array(v)
    double = all(a.vehicle.kind == DOUBLE_INTEGRATOR for a in params.agents)
    mass, mu = np.array([a.vehicle.lam_hi for a in params.agents]), params.column("mu")  # lam_hi: the mass
    force = (
        max(state_force_ratio(mass, mu, v[k], v[k + 1], base.dt) for k in range(len(v) - 1))
        if double
        else None
    )
    info0 = infos[agents[0]]
    row = {
        "start": task.start,
        "mode": task.mode,
        "scenario": task.scenario,
        "N": params.N,
        "n": params.n,
        "policy": task.policy,
        "seed": task.seed,
        "steps": base.num_steps,
        "overrides": json.dumps(dict(task.overrides)),
        "vehicle": "double_integrator" if double else "terrain",
        "certified": certified,
        "certified_end": bool(info0["certified"]),  # False once W's discrete rise used up the margin
        "r": params.r,
        "min_distance": min(nearest),
        "min_distance_states": min(state_min_distance(x) for x in q[1:]),
        "collided": hits > 0,
        "collision_agent_steps": int(hits),
        "max_requested_ratio": max(requested),
        "saturated_kernel_steps": int(base._diag.counts[:, 0].sum()),
        "max_state_force_ratio": force,
        "max_w_increase": info0.get("w_increase"),
        "shield_rate": active / (base.num_steps * params.N),
    }
    row["failure"] = failure(row)
    trajectory = {
        "q": q, "v": v, "min_distance": np.array(nearest), "requested_ratio": np.array(requested),
    }  # fmt: skip
    return row, trajectory if (keep or row["failure"]) else None


def guaranteed(row: Mapping[str, Any]) -> bool:
    """The episode carries a guarantee: a certified mode whose reset reported ``certified=True``."""
    return row["mode"] in CERTIFIED_MODES and row["certified"]


def too_close(row: Mapping[str, Any]) -> list[str]:
    """The measures by which a pair came within r: the kernel's (every kernel step), the states'."""
    r = row["r"]
    return [
        f"{source}: pair at {row[key]:.6g} m <= r = {r:.6g}"
        for source, key in (("kernel", "min_distance"), ("states", "min_distance_states"))
        if row[key] <= r
    ]


def over_limit(row: Mapping[str, Any]) -> list[str]:
    """The measures by which a force exceeded mu_i: the kernel's requested force (the cap bound),
    its count of capped kernel steps, the states' mean applied force (double integrators)."""
    reasons = []
    if row["max_requested_ratio"] > 1 + RATIO_TOL or row["saturated_kernel_steps"] > 0:
        reasons.append(
            f"kernel: force {row['max_requested_ratio']:.6g} mu, capped in {row['saturated_kernel_steps']} "
            "kernel steps"
        )
    force = row["max_state_force_ratio"]
    if force is not None and force > 1 + STATE_FORCE_TOL:
        reasons.append(f"states: mean applied force {force:.6g} mu")
    return reasons


def failure(row: Mapping[str, Any]) -> str:
    """Why an episode with a guarantee (:func:`guaranteed`) broke it, the reasons joined by "; "
    ("" if it did not, or if it carries none)."""
    return "; ".join(too_close(row) + over_limit(row)) if guaranteed(row) else ""


def save_failure(
    path: Path, task: Task, row: Mapping[str, Any], trajectory: Mapping[str, np.ndarray]
) -> None:
    """The failure case as ``.npz``: ``task`` (JSON), ``row`` (JSON) and the trajectory's arrays."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path, task=json.dumps(task.config()), row=json.dumps(dict(row), default=str), **trajectory
    )


def replay(path: str | os.PathLike) -> tuple[bool, dict[str, Any]]:
    """Re-run the failure case saved at ``path``: ``(same trajectory, the replayed row)``; the
    trajectories must agree exactly (the episode is deterministic given its task)."""
    with np.load(path) as saved:
        task = Task.from_config(json.loads(str(saved["task"])))
        row, trajectory = run_case(task, keep=True)
        same = all(np.array_equal(saved[key], trajectory[key]) for key in trajectory)
    return same, row


# -- the campaign -----------------------------------------------------------------------------------


def _cells(row: Mapping[str, Any]) -> dict[str, Any]:
    return {k: "" if row[k] is None else row[k] for k in EPISODE_COLUMNS}


def _key(row: Mapping[str, Any]) -> tuple[int, str]:
    return int(row["start"]), str(row["mode"])


#: How :func:`read_done` turns the CSV's strings back into a row's values ("" is None).
_TYPES = {
    **dict.fromkeys(("start", "N", "n", "seed", "steps", "collision_agent_steps"), int),
    "saturated_kernel_steps": int,
    **dict.fromkeys(("certified", "certified_end", "collided"), lambda text: text == "True"),
    **dict.fromkeys(("r", "min_distance", "min_distance_states", "max_requested_ratio",
                     "max_state_force_ratio", "max_w_increase", "shield_rate"), float),
}  # fmt: skip


def read_done(path: Path) -> list[dict[str, Any]]:
    """The complete rows of ``path`` with their values typed (a line cut by an interruption is dropped)."""
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = [row for row in csv.DictReader(f) if None not in row and None not in row.values()]
    return [
        {k: (None if v == "" and k in _TYPES else _TYPES.get(k, str)(v)) for k, v in row.items()}
        for row in rows
    ]


def run_campaign(
    plan: Plan, starts: int, out: Path, workers: int, progress: bool = True
) -> tuple[list[dict[str, Any]], int]:
    """Run the episodes of the first ``starts`` starts of ``plan`` not yet in ``out/episodes.csv``,
    one start per job, appending each row as it finishes and saving each failure under
    ``out/failures``: ``(every row of those starts, old and new; how many episodes were resumed)``."""
    from tqdm.auto import tqdm

    path = out / "episodes.csv"
    done = read_done(path)
    with open(path, "w", newline="") as f:  # rewritten without a cut last line
        writer = csv.DictWriter(f, EPISODE_COLUMNS)
        writer.writeheader()
        writer.writerows(_cells(row) for row in done)
    keys = {_key(row) for row in done}
    wanted = {(k, mode) for k in range(starts) for mode in plan.modes_of(k)}
    jobs = [(k, tuple(m for m in plan.modes_of(k) if (k, m) not in keys)) for k in range(starts)]
    jobs = [(k, modes) for k, modes in jobs if modes]
    rows = [row for row in done if _key(row) in wanted]
    total = sum(len(modes) for _, modes in jobs)
    with open(path, "a", newline="") as f, tqdm(total=total, unit="ep", disable=not progress) as bar:
        writer = csv.DictWriter(f, EPISODE_COLUMNS)

        def record(results: list[tuple[Task, dict, dict | None]]) -> None:
            for task, row, trajectory in results:
                if trajectory is not None:
                    save_failure(
                        out / "failures" / f"{task.start:06d}_{task.mode}.npz", task, row, trajectory
                    )
                writer.writerow(_cells(row))
                rows.append(row)
            f.flush()
            bar.update(len(results))

        if workers == 1:
            for k, modes in jobs:
                record(run_start(plan, k, modes))
        else:
            context = get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=context, initializer=_ignore_interrupts) as pool:
                futures = [pool.submit(run_start, plan, k, modes) for k, modes in jobs]
                try:
                    for future in as_completed(futures):
                        record(future.result())
                except KeyboardInterrupt:
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    return rows, len(wanted) - total


def summarize(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One summary row (:data:`SUMMARY_COLUMNS`) per (mode, preset), then one per mode ("all")."""
    groups: dict[tuple[str, str], list] = {}
    for row in rows:
        for scenario in (row["scenario"], "all"):
            groups.setdefault((str(row["mode"]), scenario), []).append(row)
    order = {m: i for i, m in enumerate((*CERTIFIED_MODES, CONTRAST_MODE))}
    out = []
    for (mode, scenario), group in sorted(
        groups.items(), key=lambda g: (order[g[0][0]], g[0][1] == "all", g[0][1])
    ):
        cert = [g for g in group if guaranteed(g)]

        def ratio(g):
            return min(g["min_distance"], g["min_distance_states"]) / g["r"]

        out.append(
            {
                "mode": mode,
                "scenario": scenario,
                "episodes": len(group),
                "certified": len(cert),
                "uncertified": len(group) - len(cert),
                "closer_than_r": sum(bool(too_close(g)) for g in cert),
                "over_mu": sum(bool(over_limit(g)) for g in cert),
                "failures": sum(bool(failure(g)) for g in cert),
                "min_distance_over_r": min(map(ratio, cert)) if cert else None,
                "max_requested_ratio": max(g["max_requested_ratio"] for g in cert) if cert else None,
                "collided": sum(g["collided"] for g in group),
                "min_distance_all": min(map(ratio, group)),
            }
        )
    return out


def summary_markdown(table: Sequence[Mapping[str, Any]]) -> str:
    """The summary as a Markdown table (numbers to 4 significant digits, "—" where none)."""

    def cell(value: Any) -> str:
        return "—" if value is None else f"{value:.4g}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(h for _, h in SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    lines += ["| " + " | ".join(cell(row[k]) for k, _ in SUMMARY_COLUMNS) + " |" for row in table]
    return "\n".join(lines) + "\n"


def _plan(args: Any) -> Plan:
    modes, presets = (
        tuple(dict.fromkeys(args.mode or CERTIFIED_MODES)),
        tuple(dict.fromkeys(args.preset or PRESETS)),
    )
    return Plan(args.seed, args.steps, args.additive_every, modes, presets, args.min_n, args.max_n)


def _check_settings(out: Path, plan: Plan) -> None:
    """Write ``out/campaign.json``, or, resuming, refuse settings other than the run's own."""
    path = out / "campaign.json"
    settings = json.loads(json.dumps(asdict(plan)))
    if path.exists():
        old = json.loads(path.read_text())
        changed = [k for k in SETTINGS if old.get(k) != settings[k]]
        if changed:
            raise UsageError(
                f"--out {out} holds a campaign with other settings "
                f"({', '.join(f'{k}={old.get(k)!r}' for k in changed)}); resume with the same ones (only "
                "--starts may change) or choose another --out"
            )
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(settings, indent=1) + "\n")


def add_arguments(parser: Any) -> None:
    """The options of ``lagav campaign``."""
    add = parser.add_argument
    add(
        "--starts",
        type=integer(1),
        default=5500,
        help="drawn starts, each run under every certified mode (default 5500: over 10,000 certified "
        "episodes, since paper12 as printed is not certified)",
    )
    add(
        "--steps",
        type=integer(1),
        default=30,
        help="episode length in environment steps of 0.1 s (default 30)",
    )
    add(
        "--additive-every",
        type=integer(0),
        default=20,
        help="run additive (no guarantee) on every k-th start as the contrast (default 20; 0: never)",
    )
    add("--mode", action="append", choices=CERTIFIED_MODES, help="certified modes to run (default: both)")
    add("--preset", action="append", choices=sorted(PRESETS), help="presets to draw from (default: all)")
    add("--min-n", type=integer(2), default=2, help="smallest N drawn (default 2)")
    add("--max-n", type=integer(2), default=50, help="largest N drawn (default 50)")
    add(
        "--seed",
        type=integer(0),
        default=0,
        help="campaign seed: start k is drawn from [seed, k] (default 0)",
    )
    add(
        "--workers",
        type=integer(1),
        default=min(2, os.cpu_count() or 1),
        help="processes (default min(2, cpu count)); the results do not depend on it",
    )
    add("--out", default="out/campaign", help="output folder; rerun with the same one to resume")
    add("--replay", metavar="FILE.npz", help="re-run one saved failure case and compare its trajectory")
    add("--quiet", action="store_true", help="no progress bar")  # fmt: skip


def run(args: Any) -> int:
    """``lagav campaign`` with parsed ``args``: exit 1 if a certified episode failed (or, with
    ``--replay``, if the replayed trajectory differs), else 0."""
    if args.replay:
        same, row = replay(args.replay)
        print(f"replayed {args.replay}: trajectory {'identical' if same else 'DIFFERS'}; "
              f"failure: {row['failure'] or 'none'}")  # fmt: skip
        return 0 if same else 1
    if args.min_n > args.max_n:
        raise UsageError(f"--min-n {args.min_n} exceeds --max-n {args.max_n}")
    out = out_folder(args.out)
    plan = _plan(args)
    _check_settings(out, plan)
    wall = time.perf_counter()
    rows, skipped = run_campaign(plan, args.starts, out, args.workers, progress=not args.quiet)
    wall = time.perf_counter() - wall
    table = summarize(rows)
    ran = len(rows) - skipped
    header = (
        f"# lagav campaign\n\n{args.starts} starts x {'/'.join(plan.modes)}"
        f" (+ additive on every {args.additive_every}-th), {args.steps} steps, seed {args.seed}; "
        f"{ran} episodes run now in {wall:.0f} s ({ran / wall:.2f} episodes/s on {args.workers} workers), "
        f"{skipped} resumed from episodes.csv\n\n"
    )
    (out / "summary.md").write_text(header + summary_markdown(table))
    from lagav_env.baselines.evaluate import write_csv

    write_csv(table, out / "summary.csv", [k for k, _ in SUMMARY_COLUMNS])
    print(header + summary_markdown(table), end="")
    failed = [r for r in rows if r["failure"]]
    for r in failed:
        print(f"FAILURE start {r['start']} {r['mode']}: {r['failure']} (saved in {out}/failures/)")
    print(f"{len(failed)} failures among {sum(guaranteed(r) for r in rows)} certified episodes")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``python -m lagav_env.baselines.campaign`` (the same as ``lagav campaign``)."""
    return entry_point("lagav campaign", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
