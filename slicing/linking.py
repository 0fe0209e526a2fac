"""Zigzag linking and ordering of raster tracks, vectorised over every layer at once.

Runs: a track on line k is linked to a track on line k+1 when each is the other's best
overlapping neighbour (the longest overlap along the raster: a mutual choice, so every track
has at most one link up and one down); the linked tracks form paths up the lines, ranked by
pointer jumping. A run is walked as a boustrophedon: its first track along the raster
direction, the next one back, and so on.

Chains (runs cut where a link would leave the region, and perimeter loops) are ordered in
each layer by nearest neighbour from the layer's first chain, all layers in lock step; each
layer's tour is then walked forwards or backwards, whichever starts nearer to where the
previous layer ended.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slicing.ranges import concat_ranges

#: Layers x chains of one lock-step batch of the nearest-neighbour ordering (bounds its memory).
_ORDER_BATCH = 2_000_000


def _line_span(line: np.ndarray, *xs: np.ndarray) -> tuple[float, int]:
    """(span, base) of sortable float keys (line - base) * span + x: line-major, then position x along
    the line (every |x| is below a quarter of the span)."""
    return 4.0 * (max(float(np.abs(x).max()) for x in xs) + 1.0), line.min()


def path_ranks(pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For paths given by predecessors (pred[i] = -1 at a path's head): each node's head and its
    distance from it, by pointer jumping (Wyllie; log2 of the longest path rounds)."""
    n = len(pred)
    jump = np.where(pred >= 0, pred, np.arange(n))
    depth = (pred >= 0).astype(np.int64)
    while True:
        nxt = jump[jump]
        if np.array_equal(nxt, jump):
            return jump, depth
        depth = depth + depth[jump]
        jump = nxt


def zigzag_runs(line: np.ndarray, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boustrophedon runs over raster tracks sorted by line, then position along the line.

    line (M,) global line ids (neighbouring lines of an island differ by 1, lines of different
    islands by 2 or more); xs (M,2) each track's two ends along the raster direction, ascending.
    Returns visit (M,) track ids in walking order, rev (M,) True where a track is walked against
    the raster direction, run (M,) the run of each visit (ascending, runs contiguous).
    """
    m = len(line)
    if m == 0:
        e = np.empty(0, dtype=np.int64)
        return e, e.astype(bool), e
    lo, hi = xs[:, 0], xs[:, 1]
    span, base = _line_span(line, lo, hi)
    key_lo, key_hi = (line - base) * span + lo, (line - base) * span + hi
    # the tracks on line + 1 that overlap track s are a contiguous block: [first, last)
    up = (line + 1 - base) * span
    first = np.searchsorted(key_hi, up + lo, side="left")
    last = np.searchsorted(key_lo, up + hi, side="right")
    count = np.maximum(last - first, 0)
    s = np.repeat(np.arange(m), count)
    t = concat_ranges(first, count)
    overlap = np.minimum(hi[s], hi[t]) - np.maximum(lo[s], lo[t])
    # each side's best partner: the longest overlap, ties to the lower id (stable sorts)
    by_s = np.lexsort((-overlap, s))
    best_up = np.full(m, -1)
    head = np.flatnonzero(np.diff(np.concatenate([[-1], s[by_s]])) != 0)
    best_up[s[by_s][head]] = t[by_s][head]
    by_t = np.lexsort((-overlap, t))
    best_down = np.full(m, -1)
    head = np.flatnonzero(np.diff(np.concatenate([[-1], t[by_t]])) != 0)
    best_down[t[by_t][head]] = s[by_t][head]
    pred = np.full(m, -1)
    linked = np.flatnonzero(best_up >= 0)
    linked = linked[best_down[best_up[linked]] == linked]
    pred[best_up[linked]] = linked
    root, depth = path_ranks(pred)
    visit = np.lexsort((depth, root))
    r = root[visit]
    run = np.cumsum(np.r_[True, r[1:] != r[:-1]]) - 1
    return visit, depth[visit] % 2 == 1, run


def on_segments(line: np.ndarray, xs: np.ndarray, q_line: np.ndarray, q_x: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """For queries (line, x): does x fall in one of that line's intervals xs (M,2)? Vectorised."""
    if len(line) == 0:
        return np.zeros(len(q_line), dtype=bool)
    lo = np.minimum(xs[:, 0], xs[:, 1])
    hi = np.maximum(xs[:, 0], xs[:, 1])
    order = np.lexsort((lo, line))
    lo, hi, line = lo[order], hi[order], line[order]
    # one sorted key per interval, line-major: the candidate is the last interval of the
    # query's line that starts at or before x (intervals of one line are disjoint)
    span, base = _line_span(line, lo, hi, q_x)
    j = np.searchsorted((line - base) * span + lo, (q_line - base) * span + q_x + tol, side="right") - 1
    jj = np.clip(j, 0, len(lo) - 1)
    return (j >= 0) & (line[jj] == q_line) & (lo[jj] <= q_x + tol) & (hi[jj] >= q_x - tol)


@dataclass(frozen=True)
class Chains:
    """Chains of a path, flat: points (P,2) in layer coordinates, width (P,) of the move into each
    point (0 at a chain's first point), ptr (C+1,) point offsets, layer (C,) position of each
    chain's layer, closed (C,) loops (entered only at their first point), alt (C,) 1 where the next
    chain is this one's alternative (the same tracks zigzagged the other way: one of the two is
    walked), -1 on that alternative, 0 elsewhere."""

    points: np.ndarray
    width: np.ndarray
    ptr: np.ndarray
    layer: np.ndarray
    closed: np.ndarray
    alt: np.ndarray

    @staticmethod
    def concat(parts: list[Chains]) -> Chains:
        """The chain sets one after the other."""
        if not parts:
            z = np.empty(0, dtype=np.int64)
            return Chains(np.empty((0, 2)), np.empty(0), np.zeros(1, dtype=np.int64), z, z.astype(bool), z)
        shift = np.cumsum([0] + [p.ptr[-1] for p in parts[:-1]])
        ptr = np.concatenate([[0]] + [p.ptr[1:] + s for p, s in zip(parts, shift)])
        return Chains(
            np.vstack([p.points for p in parts]),
            np.concatenate([p.width for p in parts]),
            ptr,
            np.concatenate([p.layer for p in parts]),
            np.concatenate([p.closed for p in parts]),
            np.concatenate([p.alt for p in parts]),
        )

    @staticmethod
    def join(parts: list[Chains]) -> Chains:
        """The chain sets, ordered by layer (stable: each set's order kept, alternatives side by side)."""
        chains = Chains.concat(parts)
        if np.all(np.diff(chains.layer) >= 0):
            return chains
        return chains.take(np.argsort(chains.layer, kind="stable"))

    def take(self, which: np.ndarray) -> Chains:
        """The chains `which` (C',) ids, in that order."""
        length = np.diff(self.ptr)[which]
        idx = concat_ranges(self.ptr[:-1][which], length)
        ptr = np.concatenate([[0], np.cumsum(length)])
        return Chains(self.points[idx], self.width[idx], ptr, self.layer[which], self.closed[which], self.alt[which])


def order_tours(chains: Chains) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour tour of each layer's chains, from its first chain, every layer in lock step
    (a chain with an alternative offers both, and the nearer end of either is taken); then each
    layer's tour is walked forwards or backwards, whichever starts nearer to the previous layer's
    end. Returns (sequence chain ids in walking order, reversed per visit): one per chain, or per
    pair of alternatives."""
    logical = np.flatnonzero(chains.alt >= 0)
    other = logical + chains.alt[logical]  # the alternative, or the chain itself
    ends = [chains.points[chains.ptr[:-1]], chains.points[chains.ptr[1:] - 1]]
    layer = chains.layer[logical]
    first = np.flatnonzero(np.r_[True, layer[1:] != layer[:-1]])  # chains come sorted by layer
    count = np.diff(np.r_[first, len(layer)])
    n = len(logical)
    seq = np.empty(n, dtype=np.int64)
    rev = np.zeros(n, dtype=bool)
    # layers in batches of similar chain counts, padded to the batch's largest
    by_count = np.argsort(count, kind="stable")
    at = 0
    while at < len(by_count):
        end = at + 1
        while end < len(by_count) and count[by_count[end]] <= 2 * count[by_count[at]]:
            end += 1
        end = min(end, at + max(1, _ORDER_BATCH // (4 * int(count[by_count[end - 1]]))))
        batch = by_count[at:end]
        r = int(count[batch].max())
        valid = np.arange(r) < count[batch][:, None]
        slot = first[batch][:, None] + np.where(valid, np.arange(r), 0)  # (B, r) logical chain positions
        cand = np.stack([logical[slot], other[slot]], axis=-1)  # (B, r, 2) chain ids
        picked, back = _lock_step(cand, valid, ends, chains.closed)
        for row, li in enumerate(batch):
            m = int(count[li])
            seq[first[li] : first[li] + m] = picked[row, :m]
            rev[first[li] : first[li] + m] = back[row, :m]
        at = end
    # each layer forwards or backwards, its entry chain in either of its variants: whichever starts
    # nearest the previous layer's end (one small choice a layer)
    alt_of = np.arange(len(chains.layer)) + chains.alt
    prev = None
    for f, m in zip(first, count):
        a, b = f, f + m
        if prev is not None:
            head_f, rev_f = seq[a], rev[a]  # forwards: enter the first chain
            head_b, rev_b = seq[b - 1], ~rev[b - 1]  # backwards: enter the last chain from its other end
            options = [(0, head_f, rev_f), (1, head_b, rev_b), (0, alt_of[head_f], rev_f), (1, alt_of[head_b], rev_b)]
            gap = [np.hypot(*(ends[int(r)][c] - prev)) for _, c, r in options]
            back, c, r = options[int(np.argmin(gap))]
            if back:
                seq[a:b], rev[a:b] = seq[a:b][::-1].copy(), ~rev[a:b][::-1]
            seq[a], rev[a] = c, r
        last = seq[b - 1]
        prev = ends[0][last] if rev[b - 1] else ends[1][last]
    return seq, rev


def _lock_step(cand: np.ndarray, valid: np.ndarray, ends: list, closed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour tours of a batch of layers in lock step, each from its first chain's head:
    (picked (B, r) chain ids in tour order, back (B, r) walked from their tail). cand (B, r, 2) are
    the layers' chains and their alternatives, valid (B, r) the slots in use; a loop (closed) is
    entered at its head only. Squared distances; ties go to the first (slot, variant, end)."""
    nb, r = valid.shape
    rows = np.arange(nb)
    head, tail = ends[0][cand], ends[1][cand]  # (B, r, 2, 2): slot, variant, xy
    pos = head[:, 0, 0]
    # every candidate end as (slot, variant, end) columns; a taken, unused or loop-tail end is at inf
    xy = np.stack([head, tail], axis=3).reshape(nb, 4 * r, 2)
    off = np.repeat(~valid, 4, axis=1) | np.stack([np.zeros_like(closed[cand]), closed[cand]], axis=-1).reshape(nb, -1)
    x, y = np.where(off, np.inf, xy[..., 0]), np.where(off, np.inf, xy[..., 1])
    slots = np.broadcast_to(np.arange(r), (nb, r))  # the batch's slot of each column group
    left = valid.sum(axis=1)
    picked = np.empty((nb, r), dtype=np.int64)
    back = np.zeros((nb, r), dtype=bool)
    four = np.arange(4)
    for step in range(r):
        width = x.shape[1] // 4
        if width >= 32 and int(left.max()) <= width // 2:  # half the columns are taken: drop them
            # a slot is free while its first column (head of the first variant) is finite; free ones
            # keep their order, so ties still go to the first
            keep = np.argsort(np.isinf(x[:, ::4]), axis=1, kind="stable")[:, : width // 2]
            cols = (4 * keep[:, :, None] + four).reshape(nb, -1)
            x, y = np.take_along_axis(x, cols, 1), np.take_along_axis(y, cols, 1)
            slots = np.take_along_axis(slots, keep, 1)
        d = x - pos[:, :1]
        d *= d
        e = y - pos[:, 1:]
        e *= e
        d += e
        j = np.argmin(d, axis=1)
        col, variant, b = j // 4, (j // 2) % 2, (j % 2).astype(bool)
        k = slots[rows, col]
        picked[:, step], back[:, step] = cand[rows, k, variant], b
        cols = 4 * col[:, None] + four
        x[rows[:, None], cols] = np.inf
        y[rows[:, None], cols] = np.inf
        left -= 1
        pos = np.where(b[:, None], head[rows, k, variant], tail[rows, k, variant])
    return picked, back


def tour_points(chains: Chains, seq: np.ndarray, rev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chains' points in walking order: (points (P,2), width (P,) of the move into each, chain (P,)
    position in seq). A reversed chain's move into its point j is the original move out of it."""
    start, length = chains.ptr[:-1][seq], np.diff(chains.ptr)[seq]
    at = np.arange(int(length.sum())) - np.repeat(np.cumsum(length) - length, length)  # index within the chain
    back = np.repeat(rev, length)
    s, n = np.repeat(start, length), np.repeat(length, length)
    idx = np.where(back, s + n - 1 - at, s + at)
    width = np.where(back, chains.width[np.minimum(idx + 1, s + n - 1)], chains.width[idx])
    width[at == 0] = 0.0
    return chains.points[idx], width, np.repeat(np.arange(len(seq)), length)
