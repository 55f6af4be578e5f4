"""``lagav evaluate``: policies under shields on scenario presets, over seeded episodes.

Every (scenario, shield, policy) combination runs the same episodes: episode k resets the
environment with seed ``seed + k`` and seeds the policy with it too, so rows are comparable and
the results do not depend on how many worker processes share the episodes. The pieces are pure:
:func:`run_episode` (one episode -> its metrics), :func:`aggregate` (episodes -> a table row),
:func:`markdown_table`, :func:`write_csv` and :func:`plot`; :func:`main` wires them to the command
line.

Where the episodes run (``--backend``): ``local`` (the default) shares them among ``--workers``
processes of this machine; ``ray`` sends each episode to a Ray task, with ``--workers`` tasks in
flight. Without ``--ray-address`` it starts a private local Ray of ``--workers`` CPUs (even if
a cluster runs here); ``--ray-address auto`` joins the cluster that ``ray start --head`` started on
this machine, ``HOST:6379`` the one whose head is there, and ``ray://HOST:10001`` one through Ray
Client (``pip install "ray[client]"``). Every node of a cluster needs lagav_env installed, the
same version. Episodes are pure functions of their task, so every backend and worker count gives the
same table, number for number.

What a kill keeps: every finished episode is one JSON line of ``episodes.jsonl`` in ``--out``
(:class:`Journal`), flushed and fsynced as soon as it finishes, so a run killed at any moment
(SIGKILL, Ctrl-C) loses only the episodes that were running. ``--resume`` runs only the episodes
the journal lacks, an episode being its (scenario, shield, policy, seed): the resumed table is the
one an uninterrupted run writes, and a resumed run may add policies, shields, scenarios or
episodes. It refuses a journal whose episodes ran with other ``--set``, ``--max-cycles`` or
``--shield-option`` values (:data:`SETTINGS`). The table, its CSV, the plot and ``episodes.csv``
are written to a temporary file and renamed over the old one (:mod:`lagav_env._atomic`), so they
are never left half-written.

Columns of the table (:data:`COLUMNS`):

=========================== =====================================================================
column                      meaning
=========================== =====================================================================
episodes                    episodes run (0: the combination was skipped, see ``note``)
success rate                share of episodes that terminated with every agent at its goal
collision episodes          episodes with ``info["cost"] > 0`` for some agent at some step
collision agent-steps       sum over episodes and steps of the agents with ``cost > 0``
min distance                smallest pair distance seen (min over episodes of ``min_distance``), m
r                           the scenario's avoidance radius, m (a collision is a distance < r)
time to goal                mean episode duration ``num_steps * dt`` over the successful ones, s
final distance to goal      mean over agents and episodes of ``||q*_i - q_i||`` at the episode's end, m
control effort              mean over agents and episodes of ``sum_steps control_ratio^2 dt``, s
max requested u/mu          largest ``||u||/mu`` the policy requested before the cap (under a shield:
                            the force the shield asked for; the episodes' ``max_control_ratio``);
                            the applied force never exceeds mu
shield rate                 share of agent-steps with ``shield_active`` ("—" without a shield)
intervention                mean over agent-steps of ``shield_delta``, the size of the shield's
                            override (its unit depends on the mode, see :mod:`lagav_env.shield`)
infeasible QP rate          cbf only: share of agent-kernel-steps whose QP was infeasible (the
                            filter braked instead; its guarantee lapses there)
unannounced collision       cbf only: collision agent-steps before any QP of their episode was
agent-steps                 infeasible (the filter's honest claim is that there are none)
max W increase              largest ``w_increase`` (shields only): the discrete error of W
certified                   share of episodes whose reset reported ``certified`` (shields only)
note                        why a combination was skipped (ORCA in 3-D, analytic on moving goals),
                            or that Ctrl-C cut it short
=========================== =====================================================================
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import signal
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import closing
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from lagav_env import checks
from lagav_env._atomic import atomic_write
from lagav_env._cli_checks import (
    Interrupted,
    UsageError,
    entry_point,
    integer,
    out_folder,
    override,
    require,
)
from lagav_env.baselines.common import Unsupported, read_observations
from lagav_env.baselines.registry import POLICIES, check_policy_name, make_policy, require_policy
from lagav_env.shield import MODE_ONLY_OPTIONS, SHIELD_MODES, CertificateWarning

#: ``--shield`` values; "none" is the plain environment.
SHIELDS = ("none", *SHIELD_MODES)
#: Table columns: (key of a row, header).
COLUMNS = (
    ("scenario", "scenario"),
    ("shield", "shield"),
    ("policy", "policy"),
    ("episodes", "episodes"),
    ("success_rate", "success rate"),
    ("collision_episodes", "collision episodes"),
    ("collision_agent_steps", "collision agent-steps"),
    ("min_distance", "min distance (m)"),
    ("r", "r (m)"),
    ("time_to_goal", "time to goal (s)"),
    ("final_goal_distance", "final distance to goal (m)"),
    ("control_effort", "control effort (s)"),
    ("max_requested_ratio", "max requested u/mu"),
    ("shield_rate", "shield rate"),
    ("intervention", "intervention"),
    ("infeasible_rate", "infeasible QP rate"),
    ("silent_collisions", "unannounced collision agent-steps"),
    ("max_w_increase", "max W increase"),
    ("certified", "certified"),
    ("note", "note"),
)
#: Output files written into ``--out``.
OUTPUTS = ("evaluation.md", "evaluation.csv", "evaluation.png", "episodes.csv")
#: The run's :class:`Journal` in ``--out``, what ``--resume`` reads.
JOURNAL = "episodes.jsonl"
#: The fields of an :class:`Episode` besides its combination and seed, and the options that set
#: them: a journal's record is resumed only if they are the same.
SETTINGS = {"overrides": "--set", "max_cycles": "--max-cycles", "shield_options": "--shield-option"}
#: ``--backend`` values: processes of this machine, or Ray tasks.
BACKENDS = ("local", "ray")
MISSING = "—"
#: ``lagav evaluate`` without ``--policy``.
DEFAULT_POLICIES = ("analytic", "naive", "orca")


@dataclass(frozen=True)
class Episode:
    """One episode to run: the combination, the seed and the environment's settings (picklable)."""

    scenario: str
    shield: str
    policy: str
    seed: int
    overrides: tuple[tuple[str, Any], ...] = ()
    max_cycles: int | None = None
    shield_options: tuple[tuple[str, Any], ...] = ()


def make_env(
    scenario: str,
    shield: str,
    overrides: Mapping[str, Any] | Iterable = (),
    max_cycles: int | None = None,
    shield_options: Mapping[str, Any] | Iterable = (),
):
    """The environment of a row: preset ``scenario`` with ``overrides``, wrapped in ``shield`` with
    ``shield_options`` (:func:`lagav_env.shield`'s keyword options)."""
    import lagav_env

    options = dict(overrides)
    if max_cycles is not None:
        options["max_cycles"] = max_cycles
    env = lagav_env.parallel_env(scenario, **options)
    return env if shield == "none" else lagav_env.shield(env, shield, **dict(shield_options))


def start_episode(env: Any, policy: str, seed: int) -> tuple[Any, dict, dict]:
    """Policy ``policy`` (:func:`~lagav_env.baselines.registry.make_policy`) built for ``env`` and
    both reset with ``seed``: ``(policy, observations, infos)``, ready for the first step."""
    built = make_policy(policy, env, seed=seed)
    observations, infos = env.reset(seed=seed)
    built.reset(observations)
    return built, observations, infos


def run_episode(task: Episode) -> dict[str, Any]:
    """Run one seeded episode to its end and return its metrics (see the module for their meaning).

    The keys are those of :class:`Episode` and ``steps``, ``success``, ``collided``,
    ``collision_agent_steps``, ``min_distance``, ``duration`` (s), ``final_goal_distance`` (m, mean
    over agents), ``control_effort`` (mean over agents), ``max_control_ratio`` (the largest
    ``||u||/mu`` the policy requested, before the cap),
    ``shield_active_steps`` and ``agent_steps``, ``w_increase`` and ``certified`` (None where the
    environment does not report them).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CertificateWarning)  # recorded as "certified" instead
        env = make_env(task.scenario, task.shield, task.overrides, task.max_cycles, task.shield_options)
        policy, observations, infos = start_episode(env, task.policy, task.seed)
    certified = [i["certified"] for i in infos.values() if "certified" in i]
    N = len(env.possible_agents)
    effort = np.zeros(N)
    collided = False
    collision_agent_steps = shield_steps = infeasible = silent = 0
    delta = 0.0
    min_distance, max_ratio, w_increase = math.inf, 0.0, None
    terminations: dict[str, bool] = {}
    while env.agents:
        observations, _, terminations, _, infos = env.step(policy(observations))
        per_agent = [infos[a] for a in env.possible_agents]
        hits = sum(i["cost"] > 0 for i in per_agent)
        collided |= hits > 0
        collision_agent_steps += hits
        min_distance = min(min_distance, *(i["min_distance"] for i in per_agent))
        ratio = np.array([i["control_ratio"] for i in per_agent])
        effort += ratio**2 * env.dt
        max_ratio = max(max_ratio, float(ratio.max()))
        shield_steps += sum(bool(i.get("shield_active", False)) for i in per_agent)
        delta += sum(i.get("shield_delta", 0.0) for i in per_agent)
        infeasible += sum(i.get("cbf_infeasible", 0) for i in per_agent)
        silent += hits if infeasible == 0 else 0  # a collision no infeasible QP announced
        if "w_increase" in per_agent[0]:
            w_increase = max(i["w_increase"] for i in per_agent)
    success = bool(terminations) and all(terminations.values()) and all(i["arrived"] for i in per_agent)
    final_goal = read_observations(env, observations)["goal"]  # q*_i - q_i at the episode's end
    env.close()
    return {
        **asdict(task),
        "steps": env.num_steps,
        "success": success,
        "collided": bool(collided),
        "collision_agent_steps": int(collision_agent_steps),
        "min_distance": float(min_distance),
        "duration": env.num_steps * env.dt,
        "final_goal_distance": float(np.linalg.norm(final_goal, axis=-1).mean()),
        "control_effort": float(effort.mean()),
        "max_control_ratio": max_ratio,
        "shield_active_steps": int(shield_steps) if task.shield != "none" else None,
        "shield_delta_sum": float(delta) if task.shield != "none" else None,
        "infeasible_kernel_steps": int(infeasible) if task.shield == "cbf" else None,
        "silent_collision_agent_steps": int(silent) if task.shield == "cbf" else None,
        "agent_steps": env.num_steps * N,
        "substeps": env.unwrapped.substeps,
        "w_increase": w_increase,
        "certified": all(certified) if certified else None,
    }


@dataclass
class Row:
    """One (scenario, shield, policy) combination: its episodes, or why it was skipped."""

    scenario: str
    shield: str
    policy: str
    r: float | None = None
    note: str = ""
    episodes: list[dict[str, Any]] = field(default_factory=list)


def aggregate(row: Row) -> dict[str, Any]:
    """The table row of a combination (keys of :data:`COLUMNS`; None where a metric does not apply)."""
    eps = row.episodes
    out: dict[str, Any] = {key: None for key, _ in COLUMNS}
    out.update(scenario=row.scenario, shield=row.shield, policy=row.policy, r=row.r, note=row.note)
    out["episodes"] = len(eps)
    if not eps:
        return out
    successes = [e["duration"] for e in eps if e["success"]]
    out.update(
        success_rate=len(successes) / len(eps),
        collision_episodes=sum(e["collided"] for e in eps),
        collision_agent_steps=sum(e["collision_agent_steps"] for e in eps),
        min_distance=min(e["min_distance"] for e in eps),
        time_to_goal=float(np.mean(successes)) if successes else None,
        final_goal_distance=float(np.mean([e["final_goal_distance"] for e in eps])),
        control_effort=float(np.mean([e["control_effort"] for e in eps])),
        max_requested_ratio=max(e["max_control_ratio"] for e in eps),
    )
    if row.shield != "none":
        agent_steps = sum(e["agent_steps"] for e in eps)
        out["shield_rate"] = sum(e["shield_active_steps"] for e in eps) / agent_steps
        out["intervention"] = sum(e["shield_delta_sum"] for e in eps) / agent_steps
    if row.shield == "cbf":
        kernel_steps = sum(e["agent_steps"] * e["substeps"] for e in eps)
        out["infeasible_rate"] = sum(e["infeasible_kernel_steps"] for e in eps) / kernel_steps
        out["silent_collisions"] = sum(e["silent_collision_agent_steps"] for e in eps)
    w = [e["w_increase"] for e in eps if e["w_increase"] is not None]
    out["max_w_increase"] = max(w) if w else None
    cert = [e["certified"] for e in eps if e["certified"] is not None]
    out["certified"] = float(np.mean(cert)) if cert else None
    return out


def _cell(value: Any, empty: str) -> str:
    if value is None:
        return empty
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.4g}"
    return str(value)


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The aggregated rows as a Markdown table ("—" where a metric does not apply)."""
    lines = ["| " + " | ".join(h for _, h in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row[k], MISSING).replace("|", "/") for k, _ in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def write_csv(rows: Sequence[Mapping[str, Any]], path: Path, keys: Sequence[str] | None = None) -> None:
    """``rows`` as CSV with a header of ``keys`` (default: those of the first row); None is empty."""
    keys = list(keys if keys is not None else rows[0])
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(keys)
        for row in rows:
            writer.writerow(["" if row[k] is None else row[k] for k in keys])


def plot(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Bar charts of the rows that ran: success rate, share of episodes with a collision, and the
    smallest pair distance against ``r`` (needs matplotlib; draws headless)."""
    from lagav_env.figures import DPI, _matplotlib

    Figure, FigureCanvasAgg = _matplotlib()
    ran = [r for r in rows if r["episodes"]]
    labels = [f"{r['scenario']} / {r['shield']} / {r['policy']}" for r in ran]
    y = np.arange(len(ran))
    fig = Figure(figsize=(12, 1.5 + 0.35 * max(len(ran), 1)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3, sharey=True)
    collision_share = [r["collision_episodes"] / r["episodes"] for r in ran]
    for ax, values, title in (
        (axes[0], [r["success_rate"] for r in ran], "success rate"),
        (axes[1], collision_share, "episodes with a collision"),
    ):
        ax.bar_label(ax.barh(y, values, color="tab:blue" if ax is axes[0] else "tab:red"), fmt="%.2g")
        ax.set_xlim(0, 1.15)
        ax.set_title(title)
    ratio = np.array([r["min_distance"] / r["r"] for r in ran])
    ratio[~np.isfinite(ratio)] = np.nan  # a lone agent has no pair
    bars = axes[2].barh(y, ratio, color=["tab:red" if v < 1 else "tab:green" for v in ratio])
    axes[2].bar_label(bars, fmt="%.2g")
    axes[2].set_xlim(0, 1.15 * max(np.nanmax(ratio, initial=1.0), 1.0))
    axes[2].axvline(1.0, color="k", lw=1, ls="--")
    axes[2].set_title("min pair distance / r")
    axes[0].set_yticks(y, labels)
    axes[0].invert_yaxis()
    fig.savefig(path, dpi=DPI)


def _ignore_interrupts() -> None:
    """Worker start-up: Ctrl-C is the parent's to handle (no traceback from each worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _on_processes(tasks: Sequence[Episode], workers: int) -> Iterator[tuple[int, dict[str, Any]]]:
    """``(index, metrics)`` of every task as it finishes, with ``workers`` processes (1: this one).

    Worker processes are started with ``spawn`` (safe with numba and threads, the same on every
    platform). When the caller stops early (Ctrl-C) the episodes not yet started are cancelled.
    """
    if workers == 1:
        yield from enumerate(map(run_episode, tasks))
        return
    context = get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_ignore_interrupts) as pool:
        futures = {pool.submit(run_episode, task): i for i, task in enumerate(tasks)}
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            pool.shutdown(wait=False, cancel_futures=True)


def _on_ray(tasks: Sequence[Episode], workers: int, address: str | None) -> Iterator[tuple[int, dict]]:
    """``(index, metrics)`` of every task as it finishes, each a Ray task, ``workers`` in flight.

    Uses the Ray this process is connected to if any; otherwise connects to ``address`` (None: a
    new local Ray of ``workers`` CPUs, even if a cluster runs here or ``RAY_ADDRESS`` names one),
    and disconnects at the end. When the caller stops early (Ctrl-C) the tasks in flight are
    cancelled.
    """
    import ray

    started = not ray.is_initialized()
    if started:
        own = {"address": "local", "num_cpus": workers} if address is None else {"address": address}
        try:
            ray.init(**own, include_dashboard=False, logging_level=logging.WARNING)
        except ConnectionError as err:
            raise UsageError(f"--ray-address {address}: {err} (ray start --head starts one)") from None
    remote = ray.remote(num_cpus=1)(run_episode)
    todo = list(enumerate(tasks))[::-1]
    pending: dict[Any, int] = {}
    try:
        while todo or pending:
            while todo and len(pending) < workers:
                i, task = todo.pop()
                pending[remote.remote(task)] = i
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            yield pending.pop(ref), ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def run_all(
    tasks: Sequence[Episode],
    workers: int,
    progress: bool = True,
    done: Callable[[int, dict[str, Any]], Any] | None = None,
    backend: str = "local",
    address: str | None = None,
) -> list[dict[str, Any]]:
    """Every task's metrics, in the order of ``tasks``, run on ``backend`` (one of :data:`BACKENDS`)
    by ``workers`` processes or Ray tasks; ``done(index, metrics)`` is called as each one finishes
    (in any order), so that the caller keeps them when Ctrl-C stops the run.

    Each episode builds its own environment and policy from its task alone, so the results do not
    depend on ``backend`` or ``workers``. ``address`` is the Ray cluster's (see :func:`_on_ray`).
    """
    from tqdm.auto import tqdm

    finished = _on_ray(tasks, workers, address) if backend == "ray" else _on_processes(tasks, workers)
    results: dict[int, dict[str, Any]] = {}
    with closing(finished), tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not progress) as bar:
        for i, metrics in finished:
            results[i] = metrics
            if done is not None:
                done(i, metrics)
            bar.update()
    return [results[i] for i in range(len(tasks))]


def _key(episode: Mapping[str, Any]) -> tuple:
    """What identifies an episode of a run: its combination and its seed."""
    return episode["scenario"], episode["shield"], episode["policy"], episode["seed"]


def _json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(value))


def _as_options(name: str, value: Any) -> str:
    """A recorded setting (``name`` of :data:`SETTINGS`, JSON form) as the command line gives it."""
    option = SETTINGS[name]
    if value in (None, []):
        return f"no {option}"
    if name == "max_cycles":
        return f"{option} {value}"
    return " ".join(f"{option} {k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in value)


class Journal:
    """``episodes.jsonl``: one JSON line per finished episode (:func:`run_episode`'s metrics), in
    the order they finish, flushed and fsynced at once, so that a kill loses only the episodes that
    were running. The file is started afresh at the first episode recorded, or appended to with
    ``resume`` (after cutting a last line that a kill tore)."""

    def __init__(self, path: str | os.PathLike, resume: bool = False):
        self.path, self.resume, self._file = Path(path), resume, None

    def _lines(self) -> tuple[list[bytes], int]:
        """The complete lines and the size of the file without its torn last line (if any)."""
        data = self.path.read_bytes() if self.path.exists() else b""
        *lines, torn = data.split(b"\n")
        return lines, len(data) - len(torn)

    def read(self, tasks: Sequence[Episode]) -> dict[int, dict[str, Any]]:
        """The recorded metrics of ``tasks``, by index in ``tasks`` (records of other combinations or
        seeds are left out), or :class:`~lagav_env._cli_checks.UsageError` if a record of one of
        them ran with other settings (:data:`SETTINGS`) or a line is not a record."""
        index = {_key(asdict(task)): i for i, task in enumerate(tasks)}
        found: dict[int, dict[str, Any]] = {}
        for n, line in enumerate(self._lines()[0], 1):
            try:
                record = json.loads(line)
                i = index.get(_key(record))
            except (ValueError, KeyError, TypeError):
                raise UsageError(f"--resume: line {n} of {self.path} is not an episode record") from None
            if i is None:
                continue
            task = asdict(tasks[i])
            changed = [name for name in SETTINGS if record.get(name) != _json(task[name])]
            if changed:
                was = ", ".join(_as_options(name, record.get(name)) for name in changed)
                now = ", ".join(_as_options(name, _json(task[name])) for name in changed)
                raise UsageError(
                    f"--resume: {self.path} holds {' / '.join(map(str, _key(task)[:3]))} seed {task['seed']} "
                    f"run with {was}, but this run has {now}; resume with the recorded options, or drop "
                    "--resume (or choose another --out) to start afresh"
                )
            found[i] = {**record, **task}
        return found

    def record(self, metrics: Mapping[str, Any]) -> None:
        """Append ``metrics`` as one line, on disk when this returns."""
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.resume and self.path.exists():
                os.truncate(self.path, self._lines()[1])
            self._file = open(self.path, "a" if self.resume else "w")
        self._file.write(json.dumps(dict(metrics)) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class PartialEvaluation(Interrupted):
    """Ctrl-C during :func:`evaluate`: ``rows`` and ``episodes`` of the episodes that had finished
    (of ``total``); rows left incomplete say so in ``note``."""

    def __init__(self, rows: list[dict[str, Any]], episodes: list[dict[str, Any]], total: int):
        super().__init__(f"{len(episodes)} of {total} episodes finished")
        self.rows, self.episodes, self.total = rows, episodes, total


def check_names(policies: Iterable[str], shields: Iterable[str], scenarios: Iterable[str]) -> None:
    """Raise ``ValueError`` naming the allowed values for any unknown policy, shield or scenario."""
    from lagav_env.scenarios import PRESETS

    for name in policies:
        check_policy_name(name)
    for name in shields:
        if name not in SHIELDS:
            raise ValueError(f"unknown shield {name!r}; known: {list(SHIELDS)}")
    for name in scenarios:
        if name not in PRESETS:
            raise ValueError(f"unknown scenario {name!r}; known: {sorted(PRESETS)}")


def evaluate(
    policies: Sequence[str],
    shields: Sequence[str],
    scenarios: Sequence[str],
    episodes: int,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    max_cycles: int | None = None,
    workers: int = 1,
    progress: bool = True,
    shield_options: Mapping[str, Any] | None = None,
    backend: str = "local",
    address: str | None = None,
    journal: str | os.PathLike | None = None,
    resume: bool = False,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The table rows of every (scenario, shield, policy), in that nesting order, and the metrics
    of every episode (:func:`run_episode`) behind them, in the same order. ``shield_options`` go to
    every shield that accepts them (:func:`lagav_env.shield`; e.g. ``cbf_gamma`` to ``cbf`` only).
    ``backend``, ``workers`` and ``address`` say where the episodes run (:func:`run_all`).

    Every finished episode is recorded in the :class:`Journal` at path ``journal`` (None: none);
    with ``resume``, the episodes it already holds are taken from it instead of run again.

    A combination whose policy raises :class:`~lagav_env.baselines.common.Unsupported` for its
    environment is skipped, with the reason in ``note``.
    """
    check_names(policies, shields, scenarios)
    episodes = checks.integer("episodes", episodes, minimum=1)
    workers = checks.integer("workers", workers, minimum=1)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {list(BACKENDS)}")
    settings = tuple(sorted((overrides or {}).items()))
    options = dict(shield_options or {})
    rows: list[Row] = []
    tasks: list[Episode] = []
    owners: list[Row] = []
    for scenario in dict.fromkeys(scenarios):
        for shield in dict.fromkeys(shields):
            mine = tuple(sorted(_options_for(shield, options).items()))
            env = make_env(scenario, shield, settings, max_cycles, mine)
            env.close()
            for policy in dict.fromkeys(policies):
                row = Row(scenario, shield, policy, r=env.scenario.params.r)
                rows.append(row)
                try:
                    make_policy(policy, env, seed=seed)
                except Unsupported as err:
                    row.note = f"skipped: {err}"
                    continue
                for k in range(episodes):
                    tasks.append(Episode(scenario, shield, policy, seed + k, settings, max_cycles, mine))
                    owners.append(row)
    log = Journal(journal, resume) if journal is not None else None
    results = log.read(tasks) if log is not None and resume else {}
    if results and progress:
        print(f"resuming: {len(results)} of {len(tasks)} episodes recorded in {journal}", file=sys.stderr)
    todo = [i for i in range(len(tasks)) if i not in results]

    def done(j: int, metrics: dict[str, Any]) -> None:
        if log is not None:
            log.record(metrics)  # first: the journal is never behind the table
        results[todo[j]] = metrics

    try:
        if todo:
            run_all([tasks[i] for i in todo], workers, progress, done, backend, address)
    except KeyboardInterrupt:
        finished = [results[i] for i in sorted(results)]
        raise PartialEvaluation(_table(rows, owners, results, episodes), finished, len(tasks)) from None
    finally:
        if log is not None:
            log.close()
    return _table(rows, owners, results, episodes), [results[i] for i in range(len(tasks))]


def _options_for(shield: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The part of ``options`` that shield mode ``shield`` takes (a mode's own options go to it only)."""
    if shield == "none":
        return {}
    return {k: v for k, v in options.items() if shield in MODE_ONLY_OPTIONS.get(k, (shield,))}


def _table(rows: list[Row], owners: list[Row], results: Mapping[int, dict[str, Any]], episodes: int) -> list:
    """The table rows once ``results`` (metrics by task index: all when finished) are in."""
    for i in sorted(results):
        owners[i].episodes.append(results[i])
    for row in rows:
        if not row.note and len(row.episodes) < episodes:
            row.note = f"interrupted after {len(row.episodes)} of {episodes} episodes"
    return [aggregate(row) for row in rows]


def write_outputs(
    rows: Sequence[Mapping[str, Any]], episodes: Sequence[Mapping[str, Any]], out: Path, header: str = ""
) -> list[Path]:
    """Write :data:`OUTPUTS` into ``out``, each whole or not at all (:mod:`lagav_env._atomic`): the
    table as Markdown (after ``header``) and CSV, its plot, and one CSV line per episode (empty if
    every combination was skipped)."""
    out.mkdir(parents=True, exist_ok=True)
    md, table_csv, png, episodes_csv = (out / name for name in OUTPUTS)
    atomic_write(md, lambda p: p.write_text((header + "\n\n" if header else "") + markdown_table(rows)))
    atomic_write(table_csv, lambda p: write_csv(rows, p, [k for k, _ in COLUMNS]))
    atomic_write(png, lambda p: plot(rows, p))
    atomic_write(episodes_csv, lambda p: write_csv(episodes, p) if episodes else p.write_text(""))
    return [md, table_csv, png, episodes_csv]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``lagav evaluate``."""
    from lagav_env.scenarios import PRESETS

    add = parser.add_argument
    add(
        "--policy",
        action="append",
        metavar="NAME",
        help=f"one of {', '.join(POLICIES)}, or model:PATH (repeatable; default: "
        f"{', '.join(DEFAULT_POLICIES)}; orca needs pyrvo, the baselines extra: without it, name the "
        "policies with --policy)",
    )
    add(
        "--shield",
        action="append",
        metavar="MODE",
        help=f"one of {', '.join(SHIELDS)} (repeatable; default: none)",
    )
    add(
        "--scenario",
        action="append",
        metavar="PRESET",
        help=f"one of {', '.join(sorted(PRESETS))} (repeatable; default: circle)",
    )
    add(
        "--set",
        type=override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override or environment option for every scenario, e.g. --set N=6 (repeatable)",
    )
    add(
        "--shield-option",
        type=override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="option of lagav_env.shield for every shield that takes it, e.g. --shield-option cbf_gamma=1 "
        "(repeatable)",
    )
    add("--episodes", type=integer(1), default=10, help="episodes per combination (default 10)")
    add("--seed", type=integer(0), default=0, help="episode k uses seed + k (default 0)")
    add("--max-cycles", type=integer(1), default=None, help="episode length in steps (default: the preset's)")
    add(
        "--workers",
        type=integer(1),
        default=min(2, os.cpu_count() or 1),
        help="processes sharing the episodes, or with --backend ray the Ray tasks in flight (and the CPUs "
        "of the local Ray it starts); default min(2, cpu count); the results do not depend on it",
    )
    add(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="where the episodes run: local processes (default) or Ray tasks (needs the ray extra)",
    )
    add(
        "--ray-address",
        metavar="ADDRESS",
        default=None,
        help="with --backend ray: the cluster to join, 'auto' (the one `ray start --head` started here), "
        "HOST:PORT (its head) or ray://HOST:PORT (Ray Client); default: start a local Ray of --workers CPUs",
    )
    add(
        "--resume",
        action="store_true",
        help=f"run only the episodes (scenario, shield, policy, seed) that {JOURNAL} in --out does not "
        "hold yet; --set, --max-cycles and --shield-option must be those of the recorded run",
    )
    add("--out", default="out/evaluate", help="output folder (default out/evaluate)")
    add("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """``lagav evaluate`` with parsed ``args``: check them, evaluate, write the outputs, print the table.

    Everything a user can get wrong (names, ``--out``, a missing extra, a journal to resume that
    is missing) is checked before the first episode. On Ctrl-C the finished episodes are written
    (rows left incomplete say so) and :class:`~lagav_env._cli_checks.Interrupted` says where.
    """
    policies = args.policy or list(DEFAULT_POLICIES)
    shields, scenarios = args.shield or ["none"], args.scenario or ["circle"]
    check_names(policies, shields, scenarios)
    out = out_folder(args.out)
    journal = out / JOURNAL
    if args.resume and not journal.is_file():
        raise UsageError(f"--resume: {out} holds no evaluation to resume ({JOURNAL} is missing)")
    if args.ray_address is not None and args.backend != "ray":
        raise UsageError("--ray-address needs --backend ray")
    require("render", "matplotlib", needs="evaluation.png needs")
    if args.backend == "ray":
        require("ray", "ray", needs="--backend ray needs")
    hint = "" if args.policy else "; the default policies include orca: choose others with --policy"
    for name in dict.fromkeys(policies):
        require_policy(name, hint)
    overrides, options = dict(args.set), dict(args.shield_option)
    last = args.seed + args.episodes - 1
    header = (
        f"# lagav evaluate\n\n{args.episodes} episodes per row, seeds {args.seed}..{last}"
        + (f", max_cycles {args.max_cycles}" if args.max_cycles else "")
        + (f", overrides {overrides}" if overrides else "")
        + (f", shield options {options}" if options else "")
    )
    try:
        rows, episodes = evaluate(
            policies, shields, scenarios, args.episodes, args.seed, overrides, args.max_cycles,
            args.workers, progress=not args.quiet, shield_options=options, backend=args.backend,
            address=args.ray_address, journal=journal, resume=args.resume,
        )  # fmt: skip
    except PartialEvaluation as stop:
        if not stop.episodes:
            raise Interrupted("no episode had finished; nothing was written") from None
        write_outputs(stop.rows, stop.episodes, out, f"{header}; interrupted: {stop}")
        raise Interrupted(
            f"{stop}; wrote them to {out}/ ({', '.join(OUTPUTS)}, {JOURNAL}); add --resume to finish the run"
        ) from None
    paths = write_outputs(rows, episodes, out, header)
    print(markdown_table(rows), end="")
    print("wrote " + ", ".join(str(p) for p in [*paths, journal] if p.exists()))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``python -m lagav_env.baselines.evaluate`` (the same as ``lagav evaluate``)."""
    return entry_point("lagav evaluate", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
