"""JSON arrays of numbers (samples, heights) as float64: the fast path against a plain reference.

The reference is the rule written out item by item: every item must be a JSON number (``int`` or
``float``, never ``bool``, ``None``, a string or a list), the first bad item is named, and every value
must be finite as a double. The validator must give the same array or the same error on every case,
including the ones its fast path hands to the slow one (booleans hiding among 0s and 1s)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic_core import PydanticCustomError

from service.schemas.common import validate_float_array_1d


def reference(values: Any) -> tuple[str, Any]:
    if not isinstance(values, list):
        return "error", "list_type"
    for i, value in enumerate(values):
        if type(value) not in (int, float):
            return "error", ("float_type", f"item {i} is not a number")
    try:
        floats = [float(v) for v in values]
    except OverflowError:
        return "error", ("finite_number", "holds a number too large for a double")
    for i, value in enumerate(floats):
        if not np.isfinite(value):
            return "error", ("finite_number", f"item {i} is not a finite number")
    if not floats:
        return "error", ("too_short", "must not be empty")
    return "ok", floats


def validated(values: Any) -> tuple[str, Any]:
    try:
        array = validate_float_array_1d(values)
    except PydanticCustomError as exc:
        return "error", ("list_type" if exc.type == "list_type" else (exc.type, exc.message()))
    assert array.dtype == np.float64
    assert array.ndim == 1
    return "ok", array.tolist()


CASES: list[Any] = [
    [0.5, -1.25, 3],
    [0, 1, 0, 1, 2],  # integers only, with 0s and 1s
    [1.0, True, 2.0],  # a boolean that NumPy would turn into 1.0
    [0.0, 0.5, False],
    [True, False],
    [1.5, None, 2.0],
    [1.5, "2.0", 3.0],
    [1.5, [2.0], 3.0],
    [[1.0, 2.0], [3.0, 4.0]],  # nested: a 2-D shape is not a row
    [1.0, 10**20],
    [10**20, 10**21],  # integers beyond int64
    [1.0, 10**400],  # too large for a double
    [1e308, 1.7e308],
    [],
]


@pytest.mark.parametrize("values", CASES, ids=lambda v: repr(v)[:40])
def test_the_validator_agrees_with_the_reference(values: list[Any]) -> None:
    got, want = validated(values), reference(values)
    if want[0] == "error" and want[1][0] == "finite_number" and "too large" in want[1][1]:
        # The reference converts item by item; a NumPy conversion of the same list also overflows.
        assert got[0] == "error"
        assert got[1][0] == "finite_number"
    else:
        assert got == want


json_numbers = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, 1, 0.0, 1.0, -0.0]),
)
json_items = st.one_of(json_numbers, st.booleans(), st.none(), st.text(max_size=3))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(json_numbers, json_numbers, json_numbers, json_items), max_size=40))
def test_random_json_arrays_agree_with_the_reference(values: list[Any]) -> None:
    values = orjson.loads(json.dumps(values))  # exactly what a JSON body gives (big integers as floats)
    assert validated(values) == reference(values)
