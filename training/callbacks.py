"""What a run records besides PPO's own logs: collisions and arrivals, throughput, checkpoints, evaluation.

All of them act at rollout boundaries (``on_rollout_start`` / ``on_rollout_end``), where the model
has been updated on every rollout so far: a checkpoint taken there holds everything the run's next
step depends on, so a resumed run goes on exactly as if it had not stopped.

Every file is written whole or not at all (:mod:`lagav_env._atomic`): a kill at any moment
leaves each file old or new, never torn, and at most a stray ``.<stem>.<pid>.tmp<suffix>`` that
:func:`remove_partial` clears.
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from lagav_env._atomic import TMP, atomic_write_text

CHECKPOINTS = "checkpoints"
LATEST = "latest"
STATE_FILE = "state.json"
SAFETY_CSV = "safety.csv"


def remove_partial(out: Path) -> None:
    """Delete what an interrupted write left in a run folder: ``.*.tmp*`` files and checkpoint folders."""
    for folder in (out, out / CHECKPOINTS):
        for path in folder.glob(f".*{TMP}*"):
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()


def agent_infos(info: Mapping[str, Any]) -> Iterable[Mapping[str, Any]]:
    """The agent infos in one SB3 slot's info: itself (parallel view) or ``info["agents"]`` (centralized)."""
    return info["agents"].values() if "agents" in info else (info,)


@dataclass
class SafetyCounts:
    """Counters over environment (swarm) steps; a collision is an agent-step with ``info["cost"] > 0``."""

    env_steps: int = 0
    agent_steps: int = 0
    collision_agent_steps: int = 0
    shield_active_agent_steps: int = 0
    episodes: int = 0
    collision_episodes: int = 0
    successes: int = 0  # episodes ending with every agent at its goal
    min_distance: float = math.inf  # smallest distance between two agents seen

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["min_distance"] = None if math.isinf(self.min_distance) else self.min_distance
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SafetyCounts:
        values = {f.name: d[f.name] for f in fields(cls)}
        values["min_distance"] = math.inf if values["min_distance"] is None else values["min_distance"]
        return cls(**values)

    def rates(self) -> dict[str, float]:
        """Collision rate per agent-step, and per episode; success rate; shield activity."""
        per_step = self.agent_steps or math.nan
        per_episode = self.episodes or math.nan
        return {
            "collision_rate": self.collision_agent_steps / per_step,
            "episode_collision_rate": self.collision_episodes / per_episode,
            "success_rate": self.successes / per_episode,
            "shield_active_rate": self.shield_active_agent_steps / per_step,
        }


class SafetyTracker:
    """Collisions and arrivals of ``copies`` swarms stepped side by side, in total and per window."""

    def __init__(
        self, copies: int, total: SafetyCounts | None = None, collided: Sequence[bool] | None = None
    ):
        self.total = total or SafetyCounts()
        self.window = SafetyCounts()
        self.collided = np.zeros(copies, dtype=bool) if collided is None else np.array(collided, dtype=bool)

    def step(self, copy: int, infos: Sequence[Mapping[str, Any]], done: bool) -> None:
        """One environment step of swarm ``copy``: its agents' infos, and whether the episode ended."""
        hits = sum(info["cost"] > 0 for info in infos)
        active = sum(bool(info.get("shield_active", False)) for info in infos)
        nearest = min(info["min_distance"] for info in infos)
        self.collided[copy] |= hits > 0
        for counts in (self.total, self.window):
            counts.env_steps += 1
            counts.agent_steps += len(infos)
            counts.collision_agent_steps += hits
            counts.shield_active_agent_steps += active
            counts.min_distance = min(counts.min_distance, nearest)
            if done:
                counts.episodes += 1
                counts.collision_episodes += int(self.collided[copy])
                counts.successes += int(all(info["arrived"] for info in infos))
        if done:
            self.collided[copy] = False

    def take_window(self) -> SafetyCounts:
        """The counts since the last call; starts a new window."""
        window, self.window = self.window, SafetyCounts()
        return window


class SafetyCallback(BaseCallback):
    """Tracks collisions during training; logs them to TensorBoard (``safety/*``) and ``safety.csv``.

    ``safety.csv`` has one row per rollout with the running totals of :class:`SafetyCounts` and the
    smallest inter-agent distance of that rollout; it is rewritten whole (:mod:`lagav_env._atomic`)
    at every rollout's end. On resume, the rows after the checkpoint go. ``total`` and ``collided``
    (which copies' episodes in progress had a collision) continue a resumed run's counts.
    """

    COLUMNS = (
        "timesteps",
        *(f.name for f in fields(SafetyCounts) if f.name != "min_distance"),
        "min_distance",
    )

    def __init__(
        self,
        out: Path,
        slots_per_env: int,
        copies: int,
        shielded: bool,
        total: SafetyCounts | None = None,
        collided: Sequence[bool] | None = None,
    ):
        super().__init__()
        self.tracker = SafetyTracker(copies, total, collided)
        self.slots = slots_per_env
        self.shielded = shielded
        self.csv_path = out / SAFETY_CSV
        self.rows: list[Mapping[str, Any]] = []

    def start_csv(self, keep_until: int | None) -> None:
        """Create ``safety.csv``, or keep the rows of a resumed run up to timestep ``keep_until``."""
        if keep_until is not None and self.csv_path.exists():
            with self.csv_path.open(newline="") as f:
                self.rows = [row for row in csv.DictReader(f) if int(row["timesteps"]) <= keep_until]
        self._write_csv()

    def _write_csv(self) -> None:
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, self.COLUMNS)
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write_text(self.csv_path, text.getvalue())

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        for copy, first in enumerate(range(0, len(infos), self.slots)):
            agents = [a for info in infos[first : first + self.slots] for a in agent_infos(info)]
            self.tracker.step(copy, agents, bool(dones[first]))
        return True

    def _on_rollout_end(self) -> None:
        window, total = self.tracker.take_window(), self.tracker.total
        for key in ("collision_agent_steps", "collision_episodes", "episodes", "successes"):
            self.logger.record(f"safety/{key}", getattr(total, key))
        rates = window.rates()
        self.logger.record("safety/collision_rate", rates["collision_rate"])
        if window.episodes:
            for key in ("episode_collision_rate", "success_rate"):
                self.logger.record(f"safety/{key}", rates[key])
        if self.shielded:
            self.logger.record("shield/active_rate", rates["shield_active_rate"])
        self.logger.record("safety/min_distance", window.min_distance)
        row = {"timesteps": self.num_timesteps, **total.as_dict(), "min_distance": window.min_distance}
        self.rows.append(row)
        self._write_csv()


class ThroughputCallback(BaseCallback):
    """Environment (swarm) steps per second: while collecting, and overall (updates included)."""

    def __init__(self, copies: int):
        super().__init__()
        self.copies = copies
        self.collect_time = 0.0
        self.env_steps = 0

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_rollout_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        self.env_steps += self.copies
        return True

    def _on_rollout_end(self) -> None:
        self.collect_time += time.perf_counter() - self._t0
        self.logger.record("time/env_steps_per_s", self.env_steps / self.collect_time)
        self.logger.record("time/env_steps_per_s_overall", self.env_steps / self.elapsed)

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def summary(self) -> dict[str, float]:
        return {
            "env_steps_per_s": self.env_steps / self.elapsed,
            "collect_env_steps_per_s": self.env_steps / self.collect_time if self.collect_time else math.nan,
        }


def latest_checkpoint(out: Path) -> Path | None:
    """The folder of the last complete checkpoint of the run in ``out``, if any."""
    pointer = out / CHECKPOINTS / LATEST
    return out / CHECKPOINTS / pointer.read_text().strip() if pointer.exists() else None


def save_checkpoint(
    out: Path, save: Callable[[Path], None], state: Mapping[str, Any], timesteps: int
) -> Path:
    """Write ``checkpoints/step_<timesteps>`` (``save(folder)``, ``state.json``) and point ``latest`` at it.

    The folder is filled under a temporary name and renamed, then ``latest`` (the manifest) is
    replaced atomically, last: an interruption at any point leaves the previous checkpoint in
    force, complete. A ``step_<timesteps>`` already there is a leftover of an interrupted run
    written after its ``latest`` (a checkpoint is only ever written past ``latest``), so it goes.
    """
    root = out / CHECKPOINTS
    name = f"step_{timesteps:012d}"
    tmp = root / f".{name}{TMP}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    save(tmp)
    atomic_write_text(tmp / STATE_FILE, json.dumps({"timesteps": timesteps, **state}, indent=2))
    final = root / name
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    atomic_write_text(root / LATEST, name)
    return final


class CheckpointCallback(BaseCallback):
    """Saves a checkpoint at the first rollout boundary at or after every ``every`` timesteps."""

    def __init__(self, out: Path, every: int, save: Callable[[Path], None], state: Callable[[], dict]):
        super().__init__()
        self.out, self.every, self.save, self.state = out, every, save, state

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.num_timesteps // self.every > self.last // self.every:
            save_checkpoint(self.out, self.save, self.state(), self.num_timesteps)
            self.last = self.num_timesteps

    def _on_step(self) -> bool:
        return True


class EvalCallback(BaseCallback):
    """Every ``every`` timesteps, ``episodes`` deterministic episodes on a separate env (``eval/*``).

    ``make_policy()`` gives the current model as a policy on observation dicts; episode ``e``
    is reset with ``seed + e`` each time, so the evaluations compare the same episodes.
    """

    def __init__(self, env, make_policy: Callable[[], Callable], every: int, episodes: int, seed: int):
        super().__init__()
        self.env, self.make_policy = env, make_policy
        self.every, self.episodes, self.seed = every, episodes, seed

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.num_timesteps // self.every <= self.last // self.every:
            return
        self.last = self.num_timesteps
        policy, tracker, returns = self.make_policy(), SafetyTracker(1), []
        for e in range(self.episodes):
            obs, _ = self.env.reset(seed=self.seed + e)
            policy.reset(obs)
            total = 0.0
            while self.env.agents:
                obs, rewards, _, _, infos = self.env.step(policy(obs))
                total += sum(rewards.values()) / len(rewards)
                tracker.step(0, list(infos.values()), not self.env.agents)
            returns.append(total)
        counts = tracker.total
        self.logger.record("eval/return_per_agent", float(np.mean(returns)))
        self.logger.record("eval/collision_agent_steps", counts.collision_agent_steps / self.episodes)
        self.logger.record("eval/success_rate", counts.rates()["success_rate"])
        self.logger.record("eval/min_distance", counts.min_distance)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.env.close()


class ProgressBarCallback(BaseCallback):
    """A tqdm bar over the run's timesteps (agent-steps), with the collisions so far."""

    def __init__(self, total: int, safety: SafetyCallback):
        super().__init__()
        self.total, self.safety = total, safety

        self.bar: tqdm | None = None

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_rollout_end(self) -> None:
        self.bar.set_postfix(collisions=self.safety.tracker.total.collision_agent_steps, refresh=False)

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
