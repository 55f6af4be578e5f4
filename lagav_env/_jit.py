"""The decorator of the kernel's per-agent and per-pair helpers, and when a batch takes threads.

``@njit_leaf`` is ``numba.njit(cache=True, _nrt=False)``: for small compiled helpers that the
kernel's loops call once per agent or pair, and that neither allocate nor return arrays. Numba
counts references to every array a compiled function receives (an atomic increment at its entry,
a decrement at each exit) and prunes those pairs only where the callee's control flow is simple;
a helper with a loop inside a branch keeps them, some ten atomic operations per call for a helper
of five arrays, many times the arithmetic it does. Compiled without numba's runtime a helper emits
none (its arrays belong to the caller, which outlives the call), and one that allocated would not
compile. The option is numba's own, underscored (numba/numba#2350 is the pruning limit): should a
release drop it, the import fails here, loudly.

Numba compiles a function once for every tuple of argument types it is called with, and a literal
(``0``, ``True``), an omitted default or a read-only array is a type of its own: the kernel
compiled for each costs seconds to tens of seconds. So compiled callers pass flags and counts to
the kernel's large functions typed ``np.bool_(...)`` / ``np.int64(...)``, as Python's values
arrive, and the Python callers pass them writable float64 arrays.
"""

from __future__ import annotations

from numba import njit

njit_leaf = njit(cache=True, _nrt=False)

#: ``@njit_inline``: a leaf that numba inlines into its compiled callers (``inline="always"``, at
#: numba's IR level), for the helpers of one agent's step that the kernel's agent loop calls, all
#: from leaves. LLVM does not inline them (they are too large with their rarely taken branches),
#: and a call passes every array as its separate fields: a call of ``acceleration`` (five arrays)
#: cost some 25 ns, against 10 ns for a whole double integrator's step written out.
njit_inline = njit(cache=True, _nrt=False, inline="always")

#: Batches of fewer swarms than this are stepped by one thread (:func:`lagav_env.sim.advance_batch`,
#: :func:`lagav_env.sensing.sense_swarms`): starting a parallel region costs tens of microseconds on
#: an idle machine and up to a scheduler slice, milliseconds, on a busy one (a trainer's own threads
#: included), against some 50 us per swarm of 12 agents. Measured on the shared 2-core machine
#: (circle N = 8, the SB3 VecEnv's step against PettingZoo copies): threads for every batch ran 2
#: swarms at 0.13x the copies; with this threshold, 2 swarms at 1.9x, 16 at 4.8x, 64 at 7.6x.
PARALLEL_MIN_SWARMS = 64

#: One swarm of at least this many agents (on the cell list) spreads its pair terms and its agents'
#: steps over numba's threads when it is stepped alone (:func:`lagav_env.sim.agent_threads`): two
#: parallel regions per kernel step. Measured on the idle 2-core machine (random preset, 2 threads
#: against 1): the pair terms 0.6x at N = 100, 1.0x at 250, 1.7x at 500; the agents' steps 0.6x,
#: 1.1x, 1.4x. On the hashed cell list (before the skip of lonely agents), a whole call of 10
#: kernel steps of the dispersing random swarm: 1.08x at N = 250, 1.17x at 500, 1.27x at 1,000,
#: 1.37x at 2,000.
PARALLEL_MIN_AGENTS = 500
