"""Training configuration: the schema, its defaults, TOML/JSON loading, ``--set`` overrides, validation.

A configuration is a mapping ``section -> key -> value`` with the sections of :data:`SCHEMA`:

* ``[env]``: ``view`` ("parallel": one SB3 slot per agent, parameters shared; "centralized": the
  whole swarm as one Gymnasium agent), ``scenario`` (preset name), ``shield`` ("none" or a mode of
  :data:`lagav_env.shield_modes.SHIELD_MODES`), ``shield_strict``, and the free tables
  ``[env.overrides]`` (scenario overrides and environment options, checked by the environment itself) and
  ``[env.shield_options]`` (checked by :func:`lagav_env.shield`);
* ``[ppo]``: the SB3 PPO hyperparameters allowed here;
* ``[run]``: length, seed, copies of the environment, normalisation, checkpoints, evaluation.

:func:`resolve` fills in the defaults and checks every key and value; checks that need the built
environment (rollout size, batch size) live in :func:`check_rollout`. Errors are
:class:`ConfigError` and name the key and the allowed values.
"""

from __future__ import annotations

import difflib
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from lagav_env import checks
from lagav_env.shield_modes import SHIELD_MODES

if sys.version_info >= (3, 11):
    import tomllib
else:  # the same parser, from PyPI
    import tomli as tomllib

#: The configuration's free tables: passed on as keyword arguments, checked by their receiver.
TABLES = ("env.overrides", "env.shield_options")
VIEWS = ("parallel", "centralized")
SHIELDS = ("none", *SHIELD_MODES)
ACTIVATIONS = ("tanh", "relu")
LR_SCHEDULES = ("constant", "linear")


class ConfigError(ValueError):
    """A configuration key or value that is not allowed; the message names the key."""


Check = Callable[[str, Any], Any]


def _fail(name: str, allowed: str, value: Any) -> ConfigError:
    return ConfigError(f"{name} must be {allowed}, got {value!r}")


def _config(check: Callable[..., Any], *args: Any, **kwargs: Any) -> Check:
    """``check(name, value, *args, **kwargs)`` (:mod:`lagav_env.checks`), its error a :class:`ConfigError`."""

    def run(name: str, value: Any) -> Any:
        try:
            return check(name, value, *args, **kwargs)
        except ValueError as err:
            raise ConfigError(str(err)) from None

    return run


def integer(minimum: int) -> Check:
    """An integer >= ``minimum`` (not a bool)."""
    return _config(checks.integer, minimum)


def real(low: float, high: float = math.inf, *, low_open: bool = False, high_open: bool = False) -> Check:
    """A finite number in the interval from ``low`` to ``high`` (open ends as flagged)."""
    return _config(checks.in_range, low, high, low_open=low_open, high_open=high_open)


def optional(inner: Check) -> Check:
    """``inner`` or None (``None`` cannot be written in TOML: leave the key out)."""

    def check(name: str, value: Any) -> Any:
        return None if value is None else inner(name, value)

    return check


#: True or False (numpy bools too).
boolean = _config(checks.flag)


def choice(*options: str) -> Check:
    def check(name: str, value: Any) -> str:
        if value not in options:
            raise _fail(name, "one of " + ", ".join(repr(o) for o in options), value)
        return value

    return check


def string(name: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(name, "a non-empty string", value)
    return value


def table(name: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(name, "a table of keyword arguments", value)
    return dict(value)


def net_arch(name: str, value: Any) -> list[int] | dict[str, list[int]]:
    """Hidden layer widths shared by policy and value nets, or ``{pi = [...], vf = [...]}``."""
    allowed = "a list of layer widths (integers >= 1) or a table {pi = [...], vf = [...]}"

    def widths(v: Any) -> list[int]:
        if not isinstance(v, Sequence) or isinstance(v, str):
            raise _fail(name, allowed, value)
        try:
            return [checks.integer(name, w, 1) for w in v]
        except ValueError:
            raise _fail(name, allowed, value) from None

    if isinstance(value, Mapping):
        if set(value) != {"pi", "vf"}:
            raise _fail(name, allowed, value)
        return {"pi": widths(value["pi"]), "vf": widths(value["vf"])}
    return widths(value)


#: section -> key -> (default, check). Every key of a section is listed here; nothing else is allowed.
SCHEMA: dict[str, dict[str, tuple[Any, Check]]] = {
    "env": {
        "view": ("parallel", choice(*VIEWS)),
        "scenario": ("circle", string),
        "overrides": ({}, table),
        "shield": ("none", choice(*SHIELDS)),
        "shield_strict": (False, boolean),
        "shield_options": ({}, table),
    },
    "ppo": {
        "learning_rate": (3e-4, real(0, 1, low_open=True)),
        "lr_schedule": ("constant", choice(*LR_SCHEDULES)),
        "n_steps": (512, integer(1)),
        "batch_size": (2048, integer(2)),
        "n_epochs": (10, integer(1)),
        "gamma": (0.99, real(0, 1, low_open=True)),
        "gae_lambda": (0.95, real(0, 1)),
        "clip_range": (0.2, real(0, 1, low_open=True)),
        "clip_range_vf": (None, optional(real(0, low_open=True))),
        "normalize_advantage": (True, boolean),
        "ent_coef": (0.0, real(0)),
        "vf_coef": (0.5, real(0)),
        "max_grad_norm": (0.5, real(0, low_open=True)),
        "target_kl": (None, optional(real(0, low_open=True))),
        "net_arch": ([64, 64], net_arch),
        "activation": ("tanh", choice(*ACTIVATIONS)),
        "log_std_init": (0.0, real(-20, 2)),
        "ortho_init": (True, boolean),
    },
    "run": {
        "total_timesteps": (1_000_000, integer(1)),
        "seed": (0, integer(0)),
        "n_envs": (1, integer(1)),
        "normalize_obs": (True, boolean),
        "normalize_reward": (True, boolean),
        "checkpoint_every": (0, integer(0)),
        "eval_every": (0, integer(0)),
        "eval_episodes": (1, integer(1)),
        "torch_threads": (1, integer(1)),
        "progress_bar": (True, boolean),
    },
}

#: Keys that may differ between a run and its ``--resume``: they change neither the result so far
#: nor, with the default constant learning rate, how it goes on (a ``"linear"`` schedule decays
#: toward the new total from the resumed step on), only where it stops and what is shown.
RESUMABLE = frozenset({"run.total_timesteps", "run.progress_bar"})


def _unknown(section: str | None, name: str, allowed: Sequence[str]) -> ConfigError:
    """Unknown section (``section=None``) or key of ``[section]``, with the allowed names."""
    close = difflib.get_close_matches(name, allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    what, where = ("section", "sections") if section is None else ("key", f"keys of [{section}]")
    full = name if section is None else f"{section}.{name}"
    return ConfigError(f"unknown {what} {full!r}{hint}; allowed {where}: {', '.join(sorted(allowed))}")


def resolve(config: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The full, checked configuration: ``config`` with every missing key set to its default."""
    if not isinstance(config, Mapping):
        raise ConfigError(f"a configuration is a table of sections, got {type(config).__name__}")
    for section in config:
        if section not in SCHEMA:
            raise _unknown(None, section, list(SCHEMA))
    resolved: dict[str, dict[str, Any]] = {}
    for section, keys in SCHEMA.items():
        given = config.get(section, {})
        if not isinstance(given, Mapping):
            raise ConfigError(f"[{section}] must be a table of keys, got {given!r}")
        for key in given:
            if key not in keys:
                raise _unknown(section, key, list(keys))
        resolved[section] = {
            key: check(f"{section}.{key}", given.get(key, default)) for key, (default, check) in keys.items()
        }
    return resolved


def load(path: str | Path) -> dict[str, Any]:
    """Read a configuration file: TOML (``.toml``) or the JSON that a run writes (``.json``)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"cannot read the configuration {path}: {err.strerror}") from None
    try:
        return json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"{path} is not valid {path.suffix.lstrip('.').upper() or 'TOML'}: {err}") from None


def parse_value(text: str) -> Any:
    """A ``--set`` value as TOML (``1e-4``, ``true``, ``[64, 64]``, ``"x"``), else the plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_set(config: Mapping[str, Any], assignment: str) -> dict[str, Any]:
    """``config`` with one ``section.key=value`` (or ``env.overrides.KEY=value``) applied; a copy."""
    key, sep, text = assignment.partition("=")
    if not sep or not key:
        raise ConfigError(f"--set takes section.key=value, got {assignment!r}")
    parts = key.strip().split(".")
    section = parts[0]
    if section not in SCHEMA:
        raise _unknown(None, section, list(SCHEMA))
    if len(parts) < 2:
        raise ConfigError(
            f"--set {assignment!r}: name a key, as in {section}.{next(iter(SCHEMA[section]))}=..."
        )
    name = parts[1]
    if name not in SCHEMA[section]:
        raise _unknown(section, name, list(SCHEMA[section]))
    tabled = f"{section}.{name}" in TABLES
    if len(parts) != (3 if tabled else 2):
        shape = f"{section}.{name}.KEY=value" if tabled else f"{section}.{name}=value"
        raise ConfigError(f"--set {assignment!r}: expected {shape}")
    out = {s: dict(v) if isinstance(v, Mapping) else v for s, v in config.items()}
    target = out.setdefault(section, {})
    if not isinstance(target, dict):
        raise ConfigError(f"[{section}] must be a table of keys, got {target!r}")
    value = parse_value(text.strip())
    if tabled:
        target[name] = {**dict(target.get(name, {})), parts[2]: value}
    else:
        target[name] = value
    return out


def check_rollout(config: Mapping[str, Mapping[str, Any]], slots_per_env: int) -> int:
    """Check the sizes that depend on the environment; returns the samples of one rollout.

    One rollout is ``ppo.n_steps`` steps of ``run.n_envs`` copies with ``slots_per_env`` SB3 slots
    each (the agents, or 1 for the centralized view). PPO splits it into minibatches of
    ``ppo.batch_size``, and the run stops at a whole number of rollouts.
    """
    ppo, run = config["ppo"], config["run"]
    rollout = ppo["n_steps"] * run["n_envs"] * slots_per_env
    sizes = (
        f"ppo.n_steps x run.n_envs x slots = {ppo['n_steps']} x {run['n_envs']} x {slots_per_env} = {rollout}"
    )
    if ppo["batch_size"] > rollout or rollout % ppo["batch_size"]:
        divisors = [d for d in range(2, rollout + 1) if rollout % d == 0]
        nearest = sorted(divisors, key=lambda d: abs(d - ppo["batch_size"]))[:4]
        raise ConfigError(
            f"ppo.batch_size must divide one rollout ({sizes} samples), got {ppo['batch_size']}; "
            f"nearest allowed: {sorted(nearest)}"
        )
    if run["total_timesteps"] % rollout:
        below = run["total_timesteps"] // rollout * rollout
        nearest = [n for n in (below, below + rollout) if n > 0]
        raise ConfigError(
            f"run.total_timesteps must be a whole number of rollouts ({sizes} samples each), got "
            f"{run['total_timesteps']}; nearest allowed: {nearest}"
        )
    return rollout


def differences(a: Mapping[str, Mapping[str, Any]], b: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """``section.key`` of every value that differs between two resolved configurations."""
    return [
        f"{section}.{key}"
        for section in SCHEMA
        for key in SCHEMA[section]
        if json.dumps(a[section][key], sort_keys=True) != json.dumps(b[section][key], sort_keys=True)
    ]
