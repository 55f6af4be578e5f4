"""The decorator of the kernel's per-agent and per-pair helpers.

``@njit_leaf`` is ``numba.njit(cache=True, _nrt=False)``: for small compiled helpers that the
kernel's loops call once per agent or pair, and that neither allocate nor return arrays. Numba
counts references to every array a compiled function receives (an atomic increment at its entry,
a decrement at each exit) and prunes those pairs only where the callee's control flow is simple;
a helper with a loop inside a branch keeps them, some ten atomic operations per call for a helper
of five arrays, many times the arithmetic it does. Compiled without numba's runtime a helper emits
none (its arrays belong to the caller, which outlives the call), and one that allocated would not
compile. The option is numba's own, underscored (numba/numba#2350 is the pruning limit): should a
release drop it, the import fails here, loudly.
"""

from __future__ import annotations

from numba import njit

njit_leaf = njit(cache=True, _nrt=False)
