"""Flat index arithmetic shared by the vectorised slicer and linker."""

from __future__ import annotations

import numpy as np


def concat_ranges(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The ranges start[i] .. start[i] + count[i] - 1, concatenated (int64, vectorised)."""
    start, count = np.asarray(start, dtype=np.int64), np.asarray(count, dtype=np.int64)
    return np.repeat(start - (np.cumsum(count) - count), count) + np.arange(int(count.sum()))


def take_points(points: np.ndarray, index: np.ndarray) -> np.ndarray:
    """points[index] of an (N,2) float64 array (mm), gathered as one complex128 per row.

    numpy's fancy indexing copies a 2D array's rows one at a time; seen as one 16-byte element
    per row the gather is a flat one, several times faster, with the same values."""
    flat = np.ascontiguousarray(points, dtype=np.float64).view(np.complex128).reshape(-1)
    return np.take(flat, index).view(np.float64).reshape(-1, 2)
