"""Reductions a column at a time (robot.reductions) against numpy's own, to the bit, NaN and infinities included."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robot.reductions import column_max, column_min, max_over_last, min_over_last, row_norm

VALUES = st.floats(allow_nan=True, allow_infinity=True, width=64).map(lambda v: 0.0 if v == 0 else v)
SHAPES = st.tuples(st.integers(0, 3), st.integers(1, 40), st.integers(1, 7)).map(lambda s: s[1:] if s[0] == 0 else s)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, SHAPES, elements=VALUES))
def test_column_reductions_are_numpys(a):
    assert np.array_equal(max_over_last(a), a.max(axis=-1), equal_nan=True)
    assert np.array_equal(min_over_last(a), a.min(axis=-1), equal_nan=True)
    assert np.array_equal(column_max(a), a.max(axis=-2), equal_nan=True)
    assert np.array_equal(column_min(a), a.min(axis=-2), equal_nan=True)
    assert max_over_last(a).dtype == column_min(a).dtype == a.dtype
    with np.errstate(over="ignore", invalid="ignore"):
        assert np.array_equal(row_norm(a), np.linalg.norm(a, axis=-1), equal_nan=True)
