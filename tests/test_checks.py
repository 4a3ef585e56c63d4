"""The one range check: what passes, what is refused, and how the refusal reads."""

import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from arm_control import checks
from arm_control.errors import ModelError, OptionError

finite = st.floats(allow_nan=False, allow_infinity=False)
#: Everything that is not a real number: bools, text, None, containers, complex.
not_numbers = st.one_of(
    st.booleans(),
    st.just(np.bool_(True)),
    st.text(max_size=3),
    st.none(),
    st.lists(st.integers(), max_size=2),
    st.complex_numbers(),
)


@given(finite, finite, finite)
def test_a_finite_number_in_range_passes_and_comes_back_as_a_float(v, a, b):
    lo, hi = min(a, b, v), max(a, b, v)
    out = checks.number(v, "x", minimum=lo, maximum=hi)
    assert out == v and type(out) is float
    if lo < v < hi:
        assert checks.number(v, "x", above=lo, below=hi) == v


@given(finite, finite)
def test_a_number_out_of_range_is_refused_naming_the_field_and_the_range(v, bound):
    def refused(relation: str, **bounds: float) -> None:
        text = f"gain must be a finite number {relation} {checks._show(bound)}, got {v!r}"
        with pytest.raises(ValueError, match=f"^{re.escape(text)}$"):
            checks.number(v, "gain", **bounds)

    assert float(checks._show(bound)) == bound  # the message shows the bound exactly
    if v <= bound:
        refused(">", above=bound)
    if v < bound:
        refused(">=", minimum=bound)
    if v > bound:
        refused("<=", maximum=bound)
    if v >= bound:
        refused("<", below=bound)


@given(st.one_of(not_numbers, st.sampled_from([math.nan, math.inf, -math.inf, 10**400])))
def test_anything_but_a_finite_real_number_is_refused_bools_included(v):
    with pytest.raises(ValueError, match=r"^Gains\.K must be a finite number, got ") as e:
        checks.number(v, "Gains.K")
    assert "\n" not in str(e.value)


@given(st.integers(), st.integers(), st.integers())
def test_an_integer_in_range_passes_and_any_other_is_refused(v, a, b):
    lo, hi = sorted((a, b))
    if lo <= v <= hi:
        assert checks.integer(v, "n", minimum=lo, maximum=hi) == v
        assert checks.integer(np.int64(np.clip(v, -(2**62), 2**62)), "n") == np.clip(
            v, -(2**62), 2**62
        )
    else:
        with pytest.raises(ValueError, match=rf"^n must be an integer in \[{lo}, {hi}\], got {v}$"):
            checks.integer(v, "n", minimum=lo, maximum=hi)


@given(st.one_of(not_numbers, finite, st.just(3.0)))
def test_a_float_or_a_bool_is_not_an_integer(v):
    if isinstance(v, list):
        v = tuple(v)
    with pytest.raises(ValueError, match=r"^hold must be an integer >= 1, got "):
        checks.integer(v, "hold", minimum=1)


@given(st.lists(finite, min_size=1, max_size=7), st.integers(0, 6), finite)
def test_numbers_name_the_first_bad_entry(values, i, bad):
    lo = min(values)
    assert checks.numbers(values, "umax", minimum=lo).tolist() == values
    assert checks.numbers(np.array(values), "umax", minimum=lo).tolist() == values
    i = min(i, len(values) - 1)
    values = values[:i] + [lo - 1.0 if bad >= lo else bad] + values[i + 1 :]
    if values[i] < lo:
        first = next(k for k, v in enumerate(values) if v < lo)
        for form in (values, tuple(values), np.array(values)):
            with pytest.raises(ValueError, match=rf"^umax\[{first}\] must be a finite number >= "):
                checks.numbers(form, "umax", minimum=lo)


def test_the_caller_names_the_exception_and_the_message_reads_in_one_line():
    with pytest.raises(ModelError, match=r"^arm\.xml: timestep must be a finite number > 0, "):
        checks.number(-1.0, "arm.xml: timestep", above=0, error=ModelError)
    with pytest.raises(OptionError, match=r"^noise must be a finite number >= 0 rad/s, got -1"):
        checks.number(-1, "noise", minimum=0, unit="rad/s", error=OptionError)
    with pytest.raises(ValueError, match=r"^F must be a finite number in \(0, 2\], got 2\.5$"):
        checks.number(2.5, "F", above=0, maximum=2)
    with pytest.raises(ValueError, match=r"^scales\[0\] must be a finite number > 0, got True$"):
        checks.numbers(np.array([True, False]), "scales", above=0)
    assert checks.numbers(2.0, "umax", above=0).tolist() == [2.0]
    with pytest.raises(ValueError, match=r"^umax must be a finite number > 0, got 0$"):
        checks.numbers(0, "umax", above=0)
