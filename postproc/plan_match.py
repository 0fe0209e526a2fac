"""How a program's moves line up with the path it was planned from: the planned point each move reaches
when the moves follow the plan point for point (the collision check's part as built, the plan check),
and the distances that pairing gives. Positions in mm; a piece of PIECE rows measured at a time.
"""

from __future__ import annotations

import numpy as np

from robot.reductions import row_norm

#: Rows measured at once (a bound on the temporaries of a long program's moves).
PIECE = 20_000


def plan_points(pos: np.ndarray, plan: np.ndarray, tol: float) -> np.ndarray | None:
    """The planned point (M,) each move's TCP position pos (M,3) reaches, when the moves follow the
    plan point for point (a move that repeats the one before, as a chunk's opening joint move does,
    reaches the same point; planned points closer than tol to the one before, a bead's tangent dot,
    count as one); None otherwise."""
    match = plan_match(pos, plan, tol)
    if match is None:
        return None
    point, distinct = match
    for a in range(0, len(pos), PIECE):  # each move's distance to its point, a piece at a time
        if row_norm(pos[a : a + PIECE] - plan[distinct[point[a : a + PIECE]]]).max() > tol:
            return None
    # of planned points counted as one, the last: the part stands highest there (the safe side)
    last = np.append(distinct[1:] - 1, len(plan) - 1)
    return last[point]


def plan_match(pos: np.ndarray, plan: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray] | None:
    """How moves at pos (M,3) line up with the planned points plan (N,3), as plan_points counts them: the
    group of planned points (M,) each move reaches and the first point of each group (G,) (a group: a
    point and those within tol after it); None when the moves' count of distinct places is not the plan's."""
    if not len(pos) or not np.isfinite(pos).all():
        return None
    repeat = np.concatenate([[False], step_lengths(pos) <= tol])
    point = np.cumsum(~repeat) - 1
    distinct = np.flatnonzero(np.concatenate([[True], step_lengths(plan) > tol]))
    return (point, distinct) if point[-1] == len(distinct) - 1 else None


def matched_errors(pos: np.ndarray, plan: np.ndarray, point: np.ndarray, distinct: np.ndarray) -> np.ndarray:
    """The distances (M + N,) from each move to the first point of the group it reaches, then from each
    planned point to the first move reaching its group (plan_match), a piece at a time: each at least
    the distance to the nearest point the other way, so their largest bounds the path error from above."""
    starts = np.zeros(len(plan), dtype=bool)
    starts[distinct] = True
    group = np.cumsum(starts) - 1  # each planned point's group
    first_move = np.searchsorted(point, np.arange(len(distinct)))  # (point is non-decreasing)
    moves, points = np.empty(len(pos)), np.empty(len(plan))
    for a in range(0, len(pos), PIECE):
        moves[a : a + PIECE] = row_norm(pos[a : a + PIECE] - plan[distinct[point[a : a + PIECE]]])
    for a in range(0, len(plan), PIECE):
        points[a : a + PIECE] = row_norm(plan[a : a + PIECE] - pos[first_move[group[a : a + PIECE]]])
    return np.concatenate([moves, points])


def group_of(distinct: np.ndarray, j: int) -> int:
    """The group (plan_match) of planned point j."""
    return int(np.searchsorted(distinct, j, side="right")) - 1


def step_lengths(x: np.ndarray) -> np.ndarray:
    """The lengths (N-1,) of the steps between consecutive rows of x (N,3), a piece at a time (no (N,3)
    temporaries for a long program's moves)."""
    out = np.empty(max(len(x) - 1, 0))
    for a in range(0, len(out), PIECE):
        b = min(a + PIECE, len(out))
        out[a:b] = row_norm(x[a + 1 : b + 1] - x[a:b])
    return out
