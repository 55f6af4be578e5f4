"""The shared argument checks (lagav_env.checks) and the norm saturation (lagav_env.saturation)."""

from __future__ import annotations

import argparse
import math
import re
from fractions import Fraction

import numpy as np
import pytest

from lagav_env import checks
from lagav_env._cli_checks import integer as cli_integer
from lagav_env._cli_checks import seconds
from lagav_env.saturation import row_norms, saturate
from lagav_env.training.config import ConfigError, boolean, real
from lagav_env.training.config import integer as config_integer

NUMERIC = {
    "finite": lambda v: checks.finite("x", v),
    "positive": lambda v: checks.positive("x", v),
    "nonnegative": lambda v: checks.nonnegative("x", v),
    "in_range": lambda v: checks.in_range("x", v, -10, 10),
}
#: Never a number, whatever its truth value or its text: bools, strings, None, containers.
NOT_NUMBERS = [True, False, np.True_, np.False_, "1.5", "nan", None, [1.0], np.array([1.0]), 1 + 0j]
NONFINITE = [math.nan, math.inf, -math.inf, np.float64("nan"), np.float32("inf")]


def _refuses(check, value, message: str) -> None:
    with pytest.raises(checks.CheckError, match=re.escape(message)):
        check(value)


# -- numbers ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(NUMERIC))
@pytest.mark.parametrize(
    "value", [3, 3.0, np.int64(3), np.uint8(3), np.float32(3.0), np.float64(3.0), Fraction(3, 1)]
)
def test_numbers_of_every_kind_come_back_as_python_floats(name, value):
    out = NUMERIC[name](value)
    assert type(out) is float and out == 3.0


@pytest.mark.parametrize("name", sorted(NUMERIC))
@pytest.mark.parametrize("value", NOT_NUMBERS + NONFINITE, ids=repr)
def test_bools_strings_and_nonfinite_values_are_never_numbers(name, value):
    with pytest.raises(ValueError, match=r"^x must .*, got "):
        NUMERIC[name](value)


def test_a_bool_is_not_one():
    """``True == 1`` in Python, but ``mu=True`` is a mistake, not an actuation limit of 1 N."""
    _refuses(lambda v: checks.positive("mu", v), True, "mu must be a finite number > 0, got True")
    _refuses(lambda v: checks.positive("mu", v), np.True_, "mu must be a finite number > 0, got np.True_")
    _refuses(lambda v: checks.nonnegative("a", v), False, "a must be a finite number >= 0, got False")
    _refuses(lambda v: checks.integer("N", v, 1), True, "N must be an integer >= 1, got True")
    _refuses(lambda v: checks.in_range("p", v, 0, 1), True, "p must lie in [0, 1], got True")


def test_finite_takes_any_sign_and_zero():
    assert [checks.finite("x", v) for v in (-1e308, -0.0, 0, 5e-324, 1e308)] == [
        -1e308,
        0.0,
        0.0,
        5e-324,
        1e308,
    ]
    _refuses(lambda v: checks.finite("R", v), math.nan, "R must be a finite number, got nan")


def test_positive_and_nonnegative_boundaries():
    assert checks.positive("dt", 5e-324) == 5e-324
    for zero in (0, 0.0, -0.0):
        _refuses(lambda v: checks.positive("dt", v), zero, f"dt must be a finite number > 0, got {zero!r}")
        assert checks.nonnegative("noise", zero) == 0.0
    _refuses(
        lambda v: checks.nonnegative("noise", v), -5e-324, "noise must be a finite number >= 0, got -5e-324"
    )
    _refuses(lambda v: checks.positive("dt", v), math.inf, "dt must be a finite number > 0, got inf")


@pytest.mark.parametrize(
    ("kwargs", "inside", "outside", "shown"),
    [
        ({}, [0.0, 0.5, 1.0], [-1e-12, 1 + 1e-12], "[0, 1]"),
        ({"low_open": True}, [1e-300, 1.0], [0.0, -1.0], "(0, 1]"),
        ({"high_open": True}, [0.0, 1 - 1e-16], [1.0, 2.0], "[0, 1)"),
        ({"low_open": True, "high_open": True}, [0.5], [0.0, 1.0], "(0, 1)"),
    ],
)
def test_in_range_ends(kwargs, inside, outside, shown):
    for value in inside:
        assert checks.in_range("p", value, 0, 1, **kwargs) == value
    for value in outside:
        _refuses(
            lambda v: checks.in_range("p", v, 0, 1, **kwargs), value, f"p must lie in {shown}, got {value!r}"
        )


def test_in_range_with_infinite_ends_refuses_infinity_and_says_open():
    assert checks.in_range("c", 1e300, 0, math.inf) == 1e300
    _refuses(lambda v: checks.in_range("c", v, 0, math.inf), math.inf, "c must lie in [0, inf), got inf")
    _refuses(lambda v: checks.in_range("c", v, -math.inf, 0), 1.0, "c must lie in (-inf, 0], got 1.0")


def test_the_note_follows_the_requirement():
    _refuses(
        lambda v: checks.in_range("turn", v, 0, 90, note="degrees"),
        120.0,
        "turn must lie in [0, 90] degrees, got 120.0",
    )
    _refuses(
        lambda v: checks.positive("R", v, note="(m)"), -6.0, "R must be a finite number > 0 (m), got -6.0"
    )


def test_the_error_carries_its_parts():
    with pytest.raises(checks.CheckError) as err:
        checks.positive("mu", "fast", note="(N)")
    assert isinstance(err.value, ValueError)
    assert (err.value.name, err.value.requirement, err.value.value) == (
        "mu",
        "be a finite number > 0 (N)",
        "fast",
    )
    assert str(err.value) == "mu must be a finite number > 0 (N), got 'fast'"


# -- integers and flags ----------------------------------------------------------------------------


@pytest.mark.parametrize("value", [2, np.int8(2), np.int64(2), np.uint64(2)])
def test_integers_come_back_as_python_ints(value):
    out = checks.integer("N", value, 2)
    assert type(out) is int and out == 2


@pytest.mark.parametrize(
    "value", [2.0, np.float64(2.0), "2", True, np.True_, None, math.nan, Fraction(2, 1)], ids=repr
)
def test_integral_floats_strings_and_bools_are_not_integers(value):
    _refuses(lambda v: checks.integer("N", v, 0), value, f"N must be an integer >= 0, got {value!r}")


def test_integer_bounds_are_inclusive():
    assert checks.integer("seed", 0, 0, 2**63 - 1) == 0
    assert checks.integer("seed", 2**63 - 1, 0, 2**63 - 1) == 2**63 - 1
    _refuses(
        lambda v: checks.integer("seed", v, 0, 2**63 - 1),
        2**63,
        "seed must be an integer in [0, 9223372036854775807], got 9223372036854775808",
    )
    _refuses(lambda v: checks.integer("N", v, 2), 1, "N must be an integer >= 2, got 1")
    _refuses(
        lambda v: checks.integer("delay", v, 0, note="(kernel steps)"),
        -1,
        "delay must be an integer >= 0 (kernel steps), got -1",
    )


@pytest.mark.parametrize("value", [True, False, np.True_, np.False_])
def test_flags_are_bools_numpy_ones_too(value):
    out = checks.flag("strict", value)
    assert type(out) is bool and out == bool(value)


@pytest.mark.parametrize("value", [1, 0, 1.0, np.int64(1), "yes", "True", None, [True]], ids=repr)
def test_nothing_else_is_a_flag(value):
    _refuses(lambda v: checks.flag("strict", v), value, f"strict must be True or False, got {value!r}")


# -- the wrappers: argparse types and configuration checks -----------------------------------------


@pytest.mark.parametrize(("text", "ok"), [("3", 3), ("0", None), ("2.5", None), ("abc", None), ("", None)])
def test_cli_integer_quotes_the_text(text, ok):
    parse = cli_integer(1)
    if ok is not None:
        assert parse(text) == ok
        return
    with pytest.raises(argparse.ArgumentTypeError, match=re.escape(f"must be an integer >= 1, got {text!r}")):
        parse(text)


@pytest.mark.parametrize("text", ["-1", "0", "nan", "inf", "fast"])
def test_cli_seconds_refuses_what_positive_refuses(text):
    assert seconds("0.25") == 0.25
    with pytest.raises(
        argparse.ArgumentTypeError, match=re.escape(f"must be a finite number > 0, got {text!r}")
    ):
        seconds(text)


def test_config_checks_raise_config_errors_naming_the_key():
    assert config_integer(1)("ppo.n_steps", np.int64(4)) == 4
    assert real(0, 1, low_open=True)("ppo.gamma", 1) == 1.0
    assert boolean("run.progress_bar", np.False_) is False
    for check, value, message in [
        (config_integer(1), True, "ppo.n_epochs must be an integer >= 1, got True"),
        (real(0, 1, low_open=True), 0.0, "ppo.n_epochs must lie in (0, 1], got 0.0"),
        (real(0), math.inf, "ppo.n_epochs must lie in [0, inf), got inf"),
        (boolean, 1, "ppo.n_epochs must be True or False, got 1"),
    ]:
        with pytest.raises(ConfigError, match=re.escape(message)):
            check("ppo.n_epochs", value)


# -- norm saturation --------------------------------------------------------------------------------


def test_rows_inside_the_ball_are_returned_bit_for_bit():
    x = np.array([[0.3, -0.4], [1.0, 0.0], [0.0, 0.0], [-0.6, 0.8]])
    out = saturate(x)
    np.testing.assert_array_equal(out, x)
    assert out is not x and out.dtype == np.float64


def test_rows_outside_go_to_the_sphere_along_their_direction():
    x = np.array([[3.0, 4.0], [-50.0, 0.0], [0.0, 0.0], [0.5, 0.5]])
    out = saturate(x, 2.0)
    np.testing.assert_allclose(out, [[1.2, 1.6], [-2.0, 0.0], [0.0, 0.0], [0.5, 0.5]], rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(out[:2], axis=1), 2.0, rtol=1e-15)


def test_a_limit_per_row_and_leading_dimensions():
    x = np.full((2, 3, 2), 3.0)  # every row has norm 3 sqrt(2) = 4.24
    limit = np.array([[1.0, 5.0, np.inf], [0.0, 4.0, 10.0]])
    out = saturate(x, limit)
    np.testing.assert_allclose(
        np.linalg.norm(out, axis=-1),
        [[1.0, 3 * math.sqrt(2), 3 * math.sqrt(2)], [0.0, 4.0, 3 * math.sqrt(2)]],
        rtol=1e-15,
    )
    np.testing.assert_array_equal(out[0, 1], x[0, 1])  # inside its own ball
    np.testing.assert_allclose(out[1, 1], [4 / math.sqrt(2)] * 2, rtol=1e-15)
    np.testing.assert_array_equal(saturate(x, np.array([[1.0], [2.0]]))[1], np.full((3, 2), math.sqrt(2)))


def test_a_single_vector():
    np.testing.assert_allclose(saturate([3.0, 4.0]), [0.6, 0.8], rtol=1e-15)
    np.testing.assert_array_equal(saturate([0.0, 0.0, 0.0], 0.0), [0.0, 0.0, 0.0])


def test_the_ball_of_the_shields_is_the_division_by_the_norm():
    """Outside the unit ball the result is ``x / ||x||`` exactly (the shields' runs keep their bits)."""
    x = np.random.default_rng(0).normal(scale=3.0, size=(200, 3))
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    np.testing.assert_array_equal(saturate(x), x / np.maximum(norm, 1.0))


def test_huge_and_tiny_rows_keep_their_direction():
    x = np.array([[1e200, -1e200], [1e308, 1e308], [3e-200, 4e-200]])
    with np.errstate(all="raise"):
        out = saturate(x, np.array([1.0, 1.0, 1e-200]))
    np.testing.assert_allclose(
        out, [[2**-0.5, -(2**-0.5)], [2**-0.5, 2**-0.5], [0.6e-200, 0.8e-200]], rtol=1e-14
    )
    np.testing.assert_allclose(row_norms(x), [math.sqrt(2) * 1e200, math.sqrt(2) * 1e308, 5e-200], rtol=1e-15)


def test_random_rows_end_inside_and_parallel():
    rng = np.random.default_rng(1)
    x = rng.normal(scale=10.0, size=(500, 4)) * rng.choice([0.0, 1e-3, 1.0, 1e3], size=(500, 1))
    limit = rng.uniform(0.0, 20.0, 500)
    out = saturate(x, limit)
    norm, new = np.linalg.norm(x, axis=1), np.linalg.norm(out, axis=1)
    inside = norm <= limit
    assert 0 < inside.sum() < 500
    np.testing.assert_array_equal(out[inside], x[inside])
    np.testing.assert_allclose(new[~inside], limit[~inside], rtol=1e-14)
    cos = np.einsum("ij,ij->i", out[~inside], x[~inside]) / (new[~inside] * norm[~inside])
    np.testing.assert_allclose(cos[new[~inside] > 0], 1.0, rtol=1e-14)


def test_the_input_is_left_alone():
    x = np.array([[3.0, 4.0]], dtype=np.float32)
    before = x.copy()
    assert saturate(x).dtype == np.float64
    np.testing.assert_array_equal(x, before)


@pytest.mark.parametrize(
    ("limit", "message"),
    [
        (np.ones(3), r"limit must be one number or one per row \(shape \(2,\)\), got shape \(3,\)"),
        (-1.0, r"limit must be >= 0 \(inf for none\), got -1.0"),
        (np.array([1.0, -2.0]), r"limit must be >= 0 \(inf for none\), got array\(\[ 1., -2.\]\)"),
        (math.nan, r"limit must be >= 0"),
    ],
)
def test_bad_limits_are_refused(limit, message):
    with pytest.raises(ValueError, match=message):
        saturate(np.ones((2, 2)), limit)
