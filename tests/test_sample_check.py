"""The collision check fed one piece behind the solve (postproc.sample_check): the pieces are checked
in order on the check's own thread, a failure in one is raised to the caller, and the thread ends."""

import threading
from types import SimpleNamespace

import numpy as np
import pytest

from postproc.sample_check import CollisionContext, SampleCheck


class _Recorder:
    """A collision check that records the pieces it is given (and fails on one, if asked)."""

    def __init__(self, fail_at: int | None = None):
        self.seen, self.fail_at = [], fail_at

    def check(self, q, tool, op, built, work, smallest=False, rows=None, straight=None):
        k = int(q[0, 0])
        if k == self.fail_at:
            raise RuntimeError(f"piece {k} failed")
        self.seen.append(k)
        return SimpleNamespace(checked=len(q), first=None)


def _check(collisions, pieces: int) -> SampleCheck:
    n = 3 * pieces
    context = CollisionContext(np.ones(n, int), None, None, np.zeros(n, np.int8), None)
    return SampleCheck(collisions, context, [3] * pieces)


def _piece(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.full((3, 6), float(k)), np.arange(3 * k, 3 * k + 3)


def _threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("sample-check")]


def test_pieces_fed_behind_are_checked_in_order_and_counted():
    rec = _Recorder()
    check = _check(rec, 12)
    for k in range(12):
        check.feed_behind(k, *_piece(k))
    check.wait()
    assert rec.seen == list(range(12)) and check.checked == 36
    check.close()
    assert not _threads()


def test_a_failing_piece_is_raised_to_the_caller_and_the_thread_ends():
    check = _check(_Recorder(fail_at=4), 12)
    with pytest.raises(RuntimeError, match="piece 4 failed"):
        for k in range(12):
            check.feed_behind(k, *_piece(k))
        check.wait()
    check.close()
    assert not _threads()
