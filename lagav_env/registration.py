"""Registry ids: every scenario preset in PettingZoo's registry and, as a centralized view, Gymnasium's.

``pettingzoo.make("parallel", "lagav/Circle-v0")``, ``pettingzoo.make("aec", "lagav/Circle-v0")``
and ``gymnasium.make("lagav/Circle-v0")`` work right after ``import lagav_env``; every keyword of
:func:`lagav_env.parallel_env` passes through, ``shield="tank"`` included.
``gymnasium.make_vec("lagav/Circle-v0", num_envs=B)`` builds the batched
:class:`lagav_env.vector.CentralizedVectorEnv` (no shield; ``vectorization_mode="sync"`` vectorizes
copies of the single env instead, shields included). PettingZoo has a
registry from 1.27 on; under older releases only the Gymnasium ids are registered (build the
PettingZoo envs with :func:`lagav_env.parallel_env`).
"""

from __future__ import annotations

import gymnasium
import pettingzoo

from lagav_env.scenarios import PRESETS

NAMESPACE = "lagav"
VERSION = 0


def env_id(preset: str) -> str:
    """The registry id of a preset, e.g. ``"circle"`` -> ``"lagav/Circle-v0"``."""
    return f"{NAMESPACE}/{preset.replace('_', ' ').title().replace(' ', '')}-v{VERSION}"


def register_all() -> list[str]:
    """Register every preset (idempotent); returns the ids."""
    has_registry = hasattr(pettingzoo, "register")  # PettingZoo >= 1.27
    ids = []
    for name, preset in PRESETS.items():
        id_ = env_id(name)
        max_cycles = int(preset.env_defaults["max_cycles"])
        kwargs = {"scenario": name}
        if has_registry and id_ not in pettingzoo.parallel_registry:
            pettingzoo.register("parallel", id_, entry_point="lagav_env.make:parallel_env", kwargs=kwargs,
                                max_cycles=max_cycles)  # fmt: skip
        if has_registry and id_ not in pettingzoo.aec_registry:
            pettingzoo.register(
                "aec", id_, entry_point="lagav_env.make:env", kwargs=kwargs, max_cycles=max_cycles
            )
        if id_ not in gymnasium.registry:
            # no max_episode_steps: the environment truncates itself at its own max_cycles, which
            # a user may override; a TimeLimit fixed at the preset's value would cut it short
            # no passive checker: Gymnasium marks the first reset checked before calling it, so a
            # rejected first reset (a bad seed) would break every later step; tests run check_env
            # make_vec builds the batched core's vector env (one kernel call for all swarms)
            gymnasium.register(
                id_, entry_point="lagav_env.wrappers:CentralizedEnv", kwargs=kwargs, disable_env_checker=True,
                vector_entry_point="lagav_env.vector:CentralizedVectorEnv",
            )  # fmt: skip
        ids.append(id_)
    return ids
