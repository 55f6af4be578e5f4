"""Hypothesis strategies of valid and invalid calls on the lagav environments (for test_fuzz.py).

Invalid values come with the regular expression their error message must match, so a test can
check that the error names what was wrong, not only that something was raised.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

#: The largest magnitude of a "valid extreme" action entry, near the float64 range: the env shrinks
#: such actions along their direction before ``||a||^2`` or ``mu a`` could overflow.
EXTREME = 1e300


def in_box(n: int) -> st.SearchStrategy:
    """Actions inside the action space ``[-1, 1]^n`` (float32, as ``action_space.sample()`` gives)."""
    return hnp.arrays(np.float32, (n,), elements=st.floats(-1.0, 1.0, width=32))


def extreme(n: int) -> st.SearchStrategy:
    """Finite float64 actions far outside the box (up to ``EXTREME``), subnormals included."""
    return hnp.arrays(np.float64, (n,), elements=st.floats(-EXTREME, EXTREME))


def valid_action(n: int) -> st.SearchStrategy:
    """Any action the env must take: in the box, extreme, integer lists, float16 and int8 arrays."""
    return st.one_of(
        in_box(n),
        extreme(n),
        st.lists(st.integers(-3, 3), min_size=n, max_size=n),
        hnp.arrays(np.float16, (n,), elements=st.floats(-2.0, 2.0, width=16)),
        hnp.arrays(np.int8, (n,)),
    )


def nonfinite_action(n: int) -> st.SearchStrategy:
    """A float action with at least one NaN or infinite entry (float32 or float64)."""

    def spoil(args):
        base, index, bad, dtype = args
        a = base.astype(dtype)
        a[index % n] = bad
        return a

    return st.tuples(
        in_box(n), st.integers(0, n - 1), st.sampled_from([np.nan, np.inf, -np.inf]),
        st.sampled_from([np.float32, np.float64]),
    ).map(spoil)  # fmt: skip


def wrong_shape_action(n: int) -> st.SearchStrategy:
    """Finite numeric arrays of any shape but ``(n,)`` (scalars and nested ones included)."""
    shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4).filter(lambda s: s != (n,))
    return shapes.flatmap(lambda s: hnp.arrays(np.float64, s, elements=st.floats(-1.0, 1.0)))


def non_numeric_action(n: int) -> st.SearchStrategy:
    """Values whose array has a non-numeric dtype: strings, objects, None, booleans, complex, dicts."""
    return st.one_of(
        st.none(),
        st.text(max_size=5),
        st.lists(st.text(min_size=1, max_size=3), min_size=n, max_size=n),
        st.builds(lambda a: a.astype(object), in_box(n)),
        hnp.arrays(np.bool_, (n,)),
        hnp.arrays(np.complex128, (n,), elements=st.complex_numbers(max_magnitude=1.0)),
        st.dictionaries(st.text(max_size=3), st.floats(-1, 1), max_size=2),
        st.just(object()),
    )


def invalid_action(n: int) -> st.SearchStrategy:
    """``(action, message)``: an action the env must reject, and what its error must say (the agent
    name is added by the caller)."""
    return st.one_of(
        nonfinite_action(n).map(lambda a: (a, r"must be finite")),
        wrong_shape_action(n).map(lambda a: (a, rf"must have shape \({n},\)")),
        non_numeric_action(n).map(lambda a: (a, r"must be numeric")),
    )


#: Hashable values that are not agent names (unhashable ones: test_fuzz.py's minimal examples).
junk_keys = st.one_of(
    st.text(max_size=8).filter(lambda s: not s.startswith("agent_")),
    st.integers(-2, 20),
    st.none(),
    st.tuples(st.integers(0, 3)),
    st.sampled_from(["agent_99", "agent_-1", "Agent_0", "agent_0 ", b"agent_0"]),
)

#: Action containers that are not mappings.
non_mappings = st.one_of(
    st.none(),
    st.text(max_size=8),
    st.integers(),
    st.lists(st.floats(-1, 1), max_size=3),
    st.builds(lambda k: np.zeros((k, 2)), st.integers(0, 4)),
    st.builds(lambda k: [np.zeros(2)] * k, st.integers(0, 4)),
)

#: Seeds reset must take: numpy's whole range and beyond (``SeedSequence`` takes any int >= 0).
valid_seeds = st.one_of(st.integers(0, 2**32 - 1), st.integers(2**32, 2**256), st.none())

#: Seeds reset must reject with an error naming the seed.
invalid_seeds = st.one_of(
    st.integers(max_value=-1),
    st.floats(allow_nan=True),
    st.text(max_size=4),
    st.builds(np.int64, st.integers(0, 100)),
    st.lists(st.integers(0, 3), min_size=1, max_size=2),
)

#: ``options`` for reset: none, empty, unused keys, and non-mappings.
reset_options = st.one_of(
    st.none(),
    st.just({}),
    st.dictionaries(st.text(max_size=6), st.integers() | st.floats() | st.none(), min_size=1, max_size=3),
    st.text(max_size=4),
    st.integers(),
)
