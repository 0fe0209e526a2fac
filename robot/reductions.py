"""Reductions of arrays with a few columns (a configuration's 6 joints), a column at a time.

numpy reduces an (N, 6) array along its short last axis row by row (and along its long axis a few
values at a time), 5 to 10 times slower than the same reduction of each column on its own; min and
max give the same values in any order (NaN included; only the sign of a zero among zeros may differ),
so these do the same work by columns.
"""

from __future__ import annotations

import numpy as np


def max_over_last(a: np.ndarray) -> np.ndarray:
    """a (..., k) -> (...): the largest value of each row (NaN where a row holds one)."""
    out = np.array(a[..., 0], dtype=a.dtype)
    for j in range(1, a.shape[-1]):
        np.maximum(out, a[..., j], out=out)
    return out


def min_over_last(a: np.ndarray) -> np.ndarray:
    """a (..., k) -> (...): the smallest value of each row (NaN where a row holds one)."""
    out = np.array(a[..., 0], dtype=a.dtype)
    for j in range(1, a.shape[-1]):
        np.minimum(out, a[..., j], out=out)
    return out


def column_min(a: np.ndarray) -> np.ndarray:
    """a (..., N, k) -> (..., k): the smallest value of each column over its N rows."""
    return np.stack([a[..., j].min(axis=-1) for j in range(a.shape[-1])], axis=-1)


def column_max(a: np.ndarray) -> np.ndarray:
    """a (..., N, k) -> (..., k): the largest value of each column over its N rows."""
    return np.stack([a[..., j].max(axis=-1) for j in range(a.shape[-1])], axis=-1)


def row_norm(a: np.ndarray) -> np.ndarray:
    """a (..., k) -> (...): each row's Euclidean length, the squares summed in order as numpy sums a
    short row (np.linalg.norm(a, axis=-1), to the bit, for k up to 8)."""
    out = a[..., 0] * a[..., 0]
    for j in range(1, a.shape[-1]):
        out += a[..., j] * a[..., j]
    return np.sqrt(out, out=out)
