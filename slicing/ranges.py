"""Flat index arithmetic shared by the vectorised slicer and linker."""

from __future__ import annotations

import numpy as np


def concat_ranges(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The ranges start[i] .. start[i] + count[i] - 1, concatenated (int64, vectorised)."""
    start, count = np.asarray(start, dtype=np.int64), np.asarray(count, dtype=np.int64)
    return np.repeat(start - (np.cumsum(count) - count), count) + np.arange(int(count.sum()))
