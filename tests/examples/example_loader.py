"""Loading the scripts of ``examples/`` (a folder of scripts, not a package) as modules."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

#: The info keys (and their Python types) at reset and at every step: the plain env's, then what
#: each shield mode adds.
ENV_INFO = {"cost": int, "min_distance": float, "arrived": bool, "saturated": bool,
            "control_ratio": float, "neighbors_in_range": int}  # fmt: skip
SHIELD_INFO = {"shield_active": bool, "shield_delta": float, "certified": bool}
ENERGY_INFO = {"w_increase": float, "w_step_increase": float}
MODE_INFO = {
    "none": {},
    "setpoint": {**SHIELD_INFO, **ENERGY_INFO, "bank": float},
    "tank": {**SHIELD_INFO, **ENERGY_INFO, "tank": float},
    "additive": {**SHIELD_INFO, **ENERGY_INFO},
    "cbf": {**SHIELD_INFO, "cbf_infeasible": int, "cbf_infeasible_total": int},
}


def load_example(name: str) -> ModuleType:
    """``examples/<name>.py`` as the module ``examples_<name>`` (imported once)."""
    module_name = f"examples_{name}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    spec.loader.exec_module(module)
    return module
