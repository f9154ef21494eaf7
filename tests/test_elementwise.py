"""elementwise: each function gives a float what numpy gives an array element, NaN and ±inf
included, so a formula means the same in a replay and in a batch."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sirius_cli import elementwise as ew
from sirius_cli.path import PathArrays

values = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.nan, math.inf, -math.inf, 0.0,
                                                          -0.0, math.pi, -math.pi]))


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@given(st.lists(st.tuples(values, values), min_size=1, max_size=20))
def test_floats_and_arrays_agree(pairs: list[tuple[float, float]]) -> None:
    x = np.array([p[0] for p in pairs])
    y = np.array([p[1] for p in pairs])
    with np.errstate(all="ignore"):
        unary = {ew.cos: x, ew.sin: x, ew.fabs: x, ew.floor: x, ew.exp: np.clip(x, -700, 700),
                 ew.sqrt: np.abs(x), ew.log: np.abs(x) + 1e-300}
        for f, arg in unary.items():
            got = f(arg)
            for i, v in enumerate(arg):
                if math.isfinite(v) or f in (ew.fabs, ew.sqrt, ew.exp):
                    assert same(f(float(v)), float(got[i])), (f.__name__, v)
        for f in (ew.minimum, ew.maximum, ew.hypot, ew.copysign):
            got = f(x, y)
            for i in range(len(x)):
                assert same(f(float(x[i]), float(y[i])), float(got[i])), (f.__name__, x[i], y[i])
        clipped = ew.clip(x, -1.0, 2.0)
        selected = ew.select(x < y, x, y)
        for i in range(len(x)):
            assert same(ew.clip(float(x[i]), -1.0, 2.0), float(clipped[i]))
            assert same(ew.select(bool(x[i] < y[i]), float(x[i]), float(y[i])),
                        float(selected[i]))
    assert ew.negate(True) is False and list(ew.negate(np.array([True, False]))) == [False, True]
    assert ew.any_true(np.array([False, True])) and not ew.any_true(False)


def test_codes_and_conditions_select_as_values_do() -> None:
    take = np.array([True, False, True])
    codes = ew.select_code(take, 1, np.array([4, 5, 6], dtype=np.intp))
    assert codes.tolist() == [1, 5, 1]
    assert ew.select_code(False, 2, 3) == 3
    truths = ew.select_truth(take, np.array([False, False, False]), True)
    assert truths.tolist() == [False, True, False]
    assert ew.select_truth(True, False, True) is False


def test_select_fields_takes_each_field_and_each_field_of_a_point() -> None:
    take = np.array([True, False])
    new_point = PathArrays(*(np.array([1.0, 2.0]) * k for k in range(7)))
    old_point = PathArrays(*(np.array([-1.0, -2.0]) * k for k in range(7)))
    new = (np.array([1.0, 2.0]), new_point, 7)
    old = (np.array([3.0, 4.0]), old_point, np.array([8, 9]))
    got = ew.select_fields(take, new, old)
    assert got[0].tolist() == [1.0, 4.0]
    assert isinstance(got[1], PathArrays)
    assert [field.tolist() for field in got[1]] == [[k, -2.0 * k] for k in range(7)]
    assert got[2].tolist() == [7, 9]


def test_as_array_and_as_float_check_the_kind_they_narrow_to() -> None:
    a = np.array([1.0, 2.0])
    assert ew.as_array(a) is a and ew.as_float(2.5) == 2.5
    assert ew.as_float(np.float64(1.5)) == 1.5  # a numpy scalar is one trial's value
    with pytest.raises(AssertionError):
        ew.as_array(2.5)
    with pytest.raises(AssertionError):
        ew.as_float(a)
