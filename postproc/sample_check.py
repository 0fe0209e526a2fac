"""The collision check of a program's joint samples as the verifier solves them: each piece of samples
is checked and let go, so that a long program's samples (about ten a move) are never held at once.

What it finds is what checking all the samples joined would find (postproc.verify): the first
collision in the samples' order, how many were checked up to it, and the smallest clearance on the
CLEARANCE_SAMPLES samples spread evenly over them all. The spread is placed from the sample count each
piece will have, known before it is solved; should a piece fail (the program then fails
verification), the smallest clearance is measured on the spread samples that exist.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import wait as futures_wait
from dataclasses import dataclass, field

import numpy as np

from robot.collision import CLEARANCE_SAMPLES, NO_WORK, CellCollisions, Collision


@dataclass
class CollisionContext:
    """Per move (M,): the tool number, the operation and how far its piece stands (None: the part is not
    checked), what the working end does; the planned point each move reaches (None: no plan); whether
    its samples lie on one straight Cartesian move (robot.collision's check: straight)."""

    tool: np.ndarray
    op: np.ndarray | None
    built: np.ndarray | None
    work: np.ndarray
    at: np.ndarray | None
    unverified: list[str] = field(default_factory=list)  # why parts of the check could not be made
    straight: np.ndarray | None = None


def sample_work(work: np.ndarray, move: np.ndarray) -> np.ndarray:
    """What the working end does at each sample (K,) of moves `move` (K,): its move's work, and a
    move's target (the last sample of its move) counts as the work of the next move where it has none
    (there the next move's work starts)."""
    out = work[move]
    target = np.append(move[1:] != move[:-1], True)
    ahead = np.minimum(move + 1, len(work) - 1)
    out[target] = np.where(out[target] == NO_WORK, work[ahead[target]], out[target])
    return out


class SampleCheck:
    """The check fed piece by piece: feed(k, q, move) for the pieces in order, k the piece's number
    among `expected` (the sample count each piece will have)."""

    def __init__(self, collisions: CellCollisions, context: CollisionContext, expected: list[int]):
        self.collisions, self.context = collisions, context
        self.expected = np.asarray(expected, dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(self.expected)])
        total = int(self.offsets[-1])
        self.spread = np.unique(np.linspace(0, total - 1, min(total, CLEARANCE_SAMPLES)).astype(int)) if total else []
        self.first: Collision | None = None
        self.first_move = -1
        self.checked = 0
        self.fed = False  # has any piece come?
        self._q: list[np.ndarray] = []
        self._move: list[np.ndarray] = []
        self._behind: ThreadPoolExecutor | None = None  # feed_behind's thread
        self._pending: Future | None = None

    def feed_behind(self, k: int, q: np.ndarray, move: np.ndarray) -> None:
        """feed() on the check's own thread, one piece behind the caller (which solves the next piece
        meanwhile): it first waits for the piece before, so the pieces are checked in order, and at
        most one is held beyond the caller's."""
        self.wait()
        if self._behind is None:
            self._behind = ThreadPoolExecutor(max_workers=1, thread_name_prefix="sample-check")
        self._pending = self._behind.submit(self.feed, k, q, move)

    def wait(self) -> None:
        """Every piece fed behind checked (a failure in one raised here)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def close(self) -> None:
        """Wait for the piece being checked (its failure not raised: the caller is failing already) and
        end the check's thread."""
        if self._pending is not None:
            futures_wait([self._pending])
            self._pending = None
        if self._behind is not None:
            self._behind.shutdown(wait=True)
            self._behind = None

    def feed(self, k: int, q: np.ndarray, move: np.ndarray) -> None:
        """Piece k's samples (K,6) deg and the move each lies on (K,)."""
        c = self.context
        self.fed = True
        if self.first is None:
            work = sample_work(c.work, move)
            r = self.collisions.check(q, c.tool, c.op, c.built, work, smallest=False, rows=move, straight=c.straight)
            self.checked += r.checked
            if r.first is not None:
                self.first, self.first_move = r.first, int(move[r.first.index])
        off = self.offsets[k]
        mine = self.spread[(self.spread >= off) & (self.spread < off + len(q))] - off
        if len(mine):
            self._q.append(q[mine])
            self._move.append(move[mine])

    def clearance(self) -> tuple[float, int, str]:
        """The smallest clearance (mm) on the spread samples, the move it is at (-1: none) and what to."""
        if not self._q:
            return np.inf, -1, ""
        q, move = np.concatenate(self._q), np.concatenate(self._move)
        dist, at, to = self.collisions.clearance_of(q)
        return dist, (int(move[at]) if at >= 0 else -1), to
