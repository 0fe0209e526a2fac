"""Batched numpy work on both cores: one shared thread pool, and chunks of a batch run on it.

numpy releases the GIL inside its elementwise loops, so chunks of one batch on threads use every
core; each element is computed by the same operations as in one pass (the same bits).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

#: rows per chunk: large enough that numpy's per-call overhead is small, small enough to share out
CHUNK = 8192
_POOL: ThreadPoolExecutor | None = None


def pool() -> ThreadPoolExecutor:
    """The process's worker pool (up to four threads, as many as there are cores)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1)))
    return _POOL


def _forget_pool() -> None:
    """In a forked child the parent's pool threads do not exist: a new pool is made when asked for."""
    global _POOL
    _POOL = None


os.register_at_fork(after_in_child=_forget_pool)


def chunked(n: int, work: Callable[[int, int], None], chunk: int = CHUNK) -> None:
    """Run work(start, stop) over rows [0, n) in chunks of `chunk` rows, on the pool when there
    are more than two chunks (work writes its rows of an output array: chunks are disjoint)."""
    if n <= 2 * chunk:
        work(0, n)
        return
    list(pool().map(lambda s: work(s, min(s + chunk, n)), range(0, n, chunk)))
