"""The vectorised zigzag linking and ordering (slicing.linking) against plain-Python references."""

import numpy as np
import pytest
import shapely
from conftest import shuffled_groups
from hypothesis import given, settings
from hypothesis import strategies as st

from slicing.linking import Chains, order_tours, path_ranks, tour_points, zigzag_runs
from slicing.raster import scan_segments


def test_rectangle_is_one_boustrophedon_run():
    segs, k, _ = scan_segments([shapely.box(0, 0, 30, 10)], 1.0)
    xs = segs[:, :, 0]
    visit, rev, run = zigzag_runs(k, xs)
    assert np.all(run == 0)
    assert np.array_equal(k[visit], np.arange(10))  # up the lines, one after the other
    assert np.array_equal(rev, np.arange(10) % 2 == 1)  # there and back


def test_runs_around_a_hole_visit_every_track_once_stepping_to_an_overlapping_track():
    plate = shapely.box(0, 0, 40, 30).difference(shapely.Point(20, 15).buffer(6))
    segs, k, _ = scan_segments([plate], 1.0)
    xs = segs[:, :, 0]
    visit, rev, run = zigzag_runs(k, xs)
    assert sorted(visit.tolist()) == list(range(len(k)))
    same = run[1:] == run[:-1]
    a, b = visit[:-1][same], visit[1:][same]
    assert np.all(k[b] == k[a] + 1)
    assert np.all((xs[b, 1] >= xs[a, 0]) & (xs[b, 0] <= xs[a, 1]))
    # two tracks on a line beside the hole: the runs split there, and each track has one run
    assert run.max() >= 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=30), st.randoms(use_true_random=False))
def test_path_ranks_give_each_node_its_head_and_depth(lengths, rnd):
    n = sum(lengths)
    pred = np.full(n, -1)
    head_ref, depth_ref = np.empty(n, int), np.empty(n, int)
    for path in shuffled_groups(lengths, rnd):
        for d, node in enumerate(path):
            pred[node] = path[d - 1] if d else -1
            head_ref[node], depth_ref[node] = path[0], d
    head, depth = path_ranks(pred)
    assert np.array_equal(head, head_ref) and np.array_equal(depth, depth_ref)


def _random_chains(rng, n_chains, layers=1):
    pts, ptr, lay = [], [0], []
    for c in range(n_chains):
        m = int(rng.integers(2, 6))
        pts.append(rng.uniform(0, 100, (m, 2)))
        ptr.append(ptr[-1] + m)
        lay.append(c % layers)
    pts = np.vstack(pts)
    width = rng.uniform(0.5, 2.0, len(pts))
    width[np.array(ptr[:-1])] = 0.0
    order = np.argsort(lay, kind="stable")
    chains = Chains(pts, width, np.array(ptr), np.array(lay), np.zeros(n_chains, bool), np.zeros(n_chains, int))
    return chains.take(order)


@pytest.mark.parametrize("n", [25, 150])  # 150: the lock step also drops its taken columns on the way
def test_first_layer_tour_is_the_nearest_neighbour_tour(n):
    rng = np.random.default_rng(4)
    chains = _random_chains(rng, n)
    seq, rev = order_tours(chains)
    heads, tails = chains.points[chains.ptr[:-1]], chains.points[chains.ptr[1:] - 1]
    # the reference greedy: from the first chain's head, always the nearest free end
    left, pos, ref = list(range(n)), heads[0], []
    while left:
        d = [min(np.hypot(*(heads[c] - pos)), np.hypot(*(tails[c] - pos))) for c in left]
        c = left.pop(int(np.argmin(d)))
        back = np.hypot(*(tails[c] - pos)) < np.hypot(*(heads[c] - pos))
        ref.append((c, back))
        pos = heads[c] if back else tails[c]
    assert list(zip(seq.tolist(), rev.tolist())) == ref


def test_tours_walk_every_chain_once_and_keep_its_material():
    rng = np.random.default_rng(9)
    chains = _random_chains(rng, 60, layers=7)
    seq, rev = order_tours(chains)
    assert sorted(seq.tolist()) == list(range(60))
    assert np.all(np.diff(chains.layer[seq]) >= 0)  # layer by layer
    xy, width, visit = tour_points(chains, seq, rev)

    def material(p, w, owner):
        step = np.r_[0.0, np.hypot(*np.diff(p, axis=0).T)]
        step[np.r_[True, owner[1:] != owner[:-1]]] = 0.0
        return float(np.dot(w, step))

    own = np.repeat(np.arange(60), np.diff(chains.ptr))
    assert np.isclose(material(xy, width, visit), material(chains.points, chains.width, own), rtol=1e-12)
    # a walked-backwards chain is its points reversed
    for i, (c, r) in enumerate(zip(seq, rev)):
        pts = chains.points[chains.ptr[c] : chains.ptr[c + 1]]
        assert np.array_equal(xy[visit == i], pts[::-1] if r else pts)


def test_an_alternative_is_walked_instead_of_its_chain_never_with_it():
    a = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 1.0], [0.0, 1.0]])
    b = a[:, ::-1] * [1, 1]  # any other geometry of the same tracks
    pts = np.vstack([a, b, [[50.0, 50.0], [60.0, 50.0]]])
    chains = Chains(
        pts, np.ones(len(pts)), np.array([0, 4, 8, 10]), np.zeros(3, int), np.zeros(3, bool), np.array([1, -1, 0])
    )
    seq, rev = order_tours(chains)
    assert len(seq) == 2 and 2 in seq and (0 in seq) != (1 in seq)
