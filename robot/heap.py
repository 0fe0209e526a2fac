"""The C heap's free pages given back to the system between the steps of a long job (glibc's
malloc_trim): resident memory that is free but kept.

numpy's arrays up to 32 MB come from the C heap (glibc raises its mmap threshold to the largest block
freed, so that such arrays are reused rather than mapped afresh), and the heap keeps what is freed
inside it: a 2.4M-point job's pieces leave 250-450 MB free yet resident. malloc_trim(0) gives back every
whole free page of every arena (about 4 ms on such a heap); where the C library has no malloc_trim it
does nothing.
"""

from __future__ import annotations

import ctypes

try:
    _TRIM = ctypes.CDLL(None).malloc_trim
    _TRIM.argtypes, _TRIM.restype = [ctypes.c_size_t], ctypes.c_int
except (OSError, AttributeError):  # not glibc
    _TRIM = None


#: Work on fewer rows than this (moves, path points) leaves a small heap: nothing to give back.
LONG_ROWS = 50_000


def release_free_memory(rows: int = LONG_ROWS) -> None:
    """Give the heap's free pages back to the system (they are mapped again as they are used), after
    work on `rows` rows (nothing for fewer than LONG_ROWS)."""
    if _TRIM is not None and rows >= LONG_ROWS:
        _TRIM(0)
