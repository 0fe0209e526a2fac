"""robohm against the papers' own tables (tests/data/paper, transcribed from the dissertation's text).

Each test prints the figures docs/fidelity.md quotes (pytest -s shows them) and asserts what
robohm reaches; where the paper's figure is not reached the assertion pins what is, and
docs/fidelity.md says why.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import MultiPolygon, box

from robot.error_model import joint_sensitivity
from robot.evaluate import (
    PAPER_ERROR_GROUPS,
    ZIGZAG_ANGLES,
    accuracy_value,
    best_cell,
    candidate_transforms,
    counted_moves,
    evaluate_placements,
    paper_cube_centres,
    paper_path,
    zigzag_accuracy_study,
)
from robot.kinematics import fk
from robot.pathsolve import solve_path
from robot.placement import _subsampled_moves, best_placement
from robot.poses import tool_frames
from robot.stiffness import cartesian_stiffness, stiffness_index
from robot.stiffness_study import (
    PAPER_II_ANGLES,
    fit_joint_stiffness,
    index_of,
    mirror_partner,
    rotational_share,
    stiffness_basis,
    stiffness_study,
)
from robot.trackwidth import spacing_change_first_order, track_widths
from slicing.layers import slice_layers
from slicing.parametric import block
from slicing.raster import zigzag_toolpath

PAPER = Path(__file__).parent / "data" / "paper"


def _table(name: str) -> np.ndarray:
    return np.loadtxt(PAPER / name, delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def table_7_1():
    return _table("table_7_1.csv")[:, 1:]


@pytest.fixture(scope="module")
def paper_ii():
    return _table("paper_ii_stiffness.csv")[:, 1::2]  # the values; the rank columns are every second


def test_table_5_1(nachi):
    t = _table("table_5_1.csv")
    s = joint_sensitivity(nachi)
    print("\nTable 5.1 paper", t[:, 1], "robohm", np.round(s.average, 4))
    assert np.allclose(s.average, t[:, 1], atol=2.5e-3)  # the table rounds to 3 decimals; J1-J3 1 % high
    assert np.array_equal(s.rank, t[:, 2].astype(int))


def test_cube_numbering_matches_the_papers_quoted_corners():
    """Both papers quote a best cube as its (x+100, y+100, z+100) corner: Paper I's [100, -1600,
    1000] is Table 7.1's No. 39, Paper II's [500, (-)1200, 1000] its No. 31."""
    c = paper_cube_centres()
    assert len(c) == 45 and len(np.unique(c, axis=0)) == 45
    assert np.allclose(c[38] + 100.0, [100.0, -1600.0, 1000.0])
    assert np.allclose(c[30] + 100.0, [500.0, -1200.0, 1000.0])
    assert np.allclose(c[0], [400.0, -1300.0, 1300.0])


def test_paper_path_is_the_slicers_zigzag_of_the_stated_track_field():
    """paper_path() built directly equals the slicer's zigzag of layers whose bead-inset outline
    is the stated 10 mm x 8.4 mm track field (0 deg layers) and 8.4 x 10 mm (90 deg)."""
    p = paper_path()
    layers = slice_layers(block((12.0, 12.0, 1.0)), 0.1)
    rect = [
        dataclasses.replace(
            la, polygon=MultiPolygon([box(-6, -5.2, 6, 5.2) if la.index % 2 == 0 else box(-5.2, -6, 5.2, 6)])
        )
        for la in layers
    ]
    z = zigzag_toolpath(rect, 2.0, 0.3, (0.0, 90.0), 0, 0.0)
    keep = np.r_[True, np.linalg.norm(np.diff(z.points, axis=0), axis=1) > 1e-12]
    assert np.allclose(z.points[keep], p.points, atol=1e-9)
    assert np.array_equal(z.layer[keep], p.layer)
    assert len(p.tracks) == 70 and np.allclose(np.linalg.norm(np.diff(p.points[p.tracks], axis=1), axis=2), 10.0)


def _summary(E, table):
    r = float(np.corrcoef(E.ravel(), table.ravel())[0, 1])
    med = float(np.median(np.abs(E / table - 1.0)))
    turn = float(np.abs(E[:, :9] / E[:, 3:] - 1.0).max())  # E(theta) vs E(theta + 90)
    return r, med, float(np.median(E / table)), turn


def test_paper_metric_reproduces_table_7_1(nachi, table_7_1):
    E = zigzag_accuracy_study(nachi, metric="paper")
    r, med, ratio, turn = _summary(E, table_7_1)
    i, j = best_cell(E)
    ti, tj = np.unravel_index(np.argmin(table_7_1), table_7_1.shape)
    print(f"\npaper metric: best No. {i + 1} at {ZIGZAG_ANGLES[j]:g} deg (table No. {ti + 1} at {ZIGZAG_ANGLES[tj]:g})")
    print(
        f"Pearson r {r:.3f}, median |robohm/paper - 1| {med:.3f}, median ratio {ratio:.3f}, theta/theta+90 {turn:.2e}"
    )
    assert (i, j) == (ti, tj) == (38, 3)
    assert turn <= 0.01
    assert r >= 0.85
    assert med <= 0.15


def test_physical_metric_and_the_other_hypotheses(nachi, table_7_1):
    """What the other readings of Table 7.1 reach (docs/fidelity.md): the physical metric keeps
    the ranking (r >= 0.85, same best cube) on a mm scale 4.5x the paper's ranks; rank weights on
    the tracks alone fall 21 % short, over every move (with the layer changes) they match in size
    but break the 90 deg symmetry the paper's table shows."""
    p = paper_path()
    T = candidate_transforms(paper_cube_centres(), ZIGZAG_ANGLES)
    phys = zigzag_accuracy_study(nachi)
    r, med, ratio, turn = _summary(phys, table_7_1)
    print(f"\nphysical: r {r:.3f}, median ratio {ratio:.2f}, theta/theta+90 {turn:.2e}, best {best_cell(phys)}")
    assert r >= 0.85 and 3.5 < ratio < 5.5 and best_cell(phys) == (38, 3)
    ranks = joint_sensitivity(nachi).rank.astype(float)
    from_study = {}
    tracks_only = np.zeros(len(p.points) - 1, dtype=bool)
    tracks_only[p.tracks[:, 0]] = True
    for name, moves in (("tracks only", tracks_only), ("every move", np.ones(len(p.points) - 1, dtype=bool))):
        E, _ = evaluate_placements(nachi, p.points, p.axis, T, ranks, moves=moves)
        from_study[name] = _summary(E.reshape(45, 12), table_7_1)
        print(name, "r %.3f median %.3f ratio %.3f turn %.2e" % from_study[name])
    assert from_study["tracks only"][1] > 0.15 and from_study["tracks only"][2] < 0.85
    assert from_study["every move"][1] <= 0.15 and from_study["every move"][3] > 0.005


def test_counted_moves_and_their_subsample():
    work = np.array([True, True, False, True, True, True])
    layer = np.array([0, 0, 0, 0, 1, 1])
    assert counted_moves(work, layer, "paper").tolist() == [True, False, True, False, True]
    assert counted_moves(work, layer).all()
    # a 0-10-20-30 mm line, the middle move not counted: kept points 0 and 3 see 2/3 of the length counted
    pts = np.column_stack([np.arange(4) * 10.0, np.zeros(4), np.zeros(4)])
    share = _subsampled_moves(pts, np.array([1.0, 0.0, 1.0]), np.array([0, 3]))
    assert np.allclose(share, [2.0 / 3.0])
    with pytest.raises(Exception, match="accuracy metric 'papr'"):
        counted_moves(work, layer, "papr")


def test_placement_in_the_paper_metric(nachi):
    p = paper_path()
    moves = counted_moves(p.work, p.layer, "paper")
    pl = best_placement(
        nachi,
        p.points,
        p.axis,
        region=((-200, 200), (-1700, -1500), (900, 900)),
        step_mm=200,
        angles_deg=(0, 90),
        refine=0,
        metric="paper",
        moves=moves,
    )
    assert pl.scores["accuracy_metric"] == "paper"
    q = solve_path(nachi, pl.T_base_part @ tool_frames(p.points, p.axis)).q
    ranks = joint_sensitivity(nachi).rank.astype(float)
    assert np.isclose(pl.scores["accuracy"], accuracy_value(q, ranks, moves), rtol=1e-6)


def test_track_width_under_a_constant_joint_offset(nachi):
    """Paper I Fig 7.7: a constant joint offset moves the 10 mm patch almost rigidly. The
    spacing change of robohm's simulation is the first-order s * n.(de/dn) of the error field;
    the paper's claims (group 2 beyond +10 %, groups 1 and 3 inside, group 3 wider than 1) are
    met by none of the definitions tried (docs/fidelity.md)."""
    p = paper_path()
    tracks = (p.tracks, p.layer[p.tracks[:, 0]])
    T = candidate_transforms(paper_cube_centres()[38:39], [90.0])[0]
    world = T @ tool_frames(p.points, p.axis)
    q = solve_path(nachi, world).q
    nominal = world[:, :3, 3]
    a, b = p.tracks[:, 0], p.tracks[:, 1]
    u = nominal[b] - nominal[a]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    n = np.cross([0.0, 0.0, 1.0], u)
    print("\ngroup: simulated spacing, first order, 1.4 + |e|, 1.4 + |n.e| (mm)")
    rows = []
    for g, err in enumerate(PAPER_ERROR_GROUPS, start=1):
        w = track_widths(nachi, T, err, p, tracks)
        d = spacing_change_first_order(nachi, T, err, p, tracks)
        e = fk(nachi, q + np.asarray(err))[:, :3, 3] - nominal
        em = 0.5 * (e[a] + e[b])
        absolute = 1.4 + np.linalg.norm(em, axis=1)
        normal = 1.4 + np.abs(np.sum(em * n, axis=1))
        rows.append((w, absolute, normal))
        print(
            g,
            f"{w.min():.4f}..{w.max():.4f}",
            f"{(1.4 + d).min():.4f}..{(1.4 + d).max():.4f}",
            f"{absolute.min():.3f}..{absolute.max():.3f}",
            f"{normal.min():.3f}..{normal.max():.3f}",
        )
        assert len(w) == 60
        assert np.abs(w - 1.4 - d).max() <= 0.05 * np.abs(w - 1.4).max() + 1e-6  # first order = simulation
        assert np.abs(w / 1.4 - 1.0).max() < 0.005  # well inside the +-10 % band
    (w1, a1, n1), (w2, a2, n2), (w3, a3, n3) = rows
    assert a1.min() > 1.54 and a2.min() > 1.54 and a3.min() > 1.54  # adding |e|: every group far out
    assert n1.min() > 1.54 and n2.min() > 1.54  # adding the across-track error: group 1 out too
    assert a3.mean() < a1.mean() and np.mean(w3) < np.mean(w1) + 1e-3  # group 3 never the wider


def test_stiffness_basis_is_the_cartesian_stiffness(nachi, rng):
    q = rng.uniform([-150, 20, -100, -150, -100, -150], [150, 130, 40, 150, -20, 150], (30, 6))
    k = np.asarray(nachi.joint_stiffness, dtype=float) * 1000.0
    assert np.allclose(
        index_of(stiffness_basis(nachi, q), k), stiffness_index(cartesian_stiffness(nachi, q)), rtol=1e-9
    )


def test_paper_ii_mirror_symmetry_and_the_joint_stiffness_fit(nachi, paper_ii):
    """Eq 41 is blind to a reflection in x = 0, so robohm's map is mirror-symmetric for every K_q;
    the paper's own table is not (No. 31, x = +400: 88.6M; its mirror No. 43, x = -400: 56.4M), so
    no positive K_q fits it closely, and none gives the large path's 14 % spread."""
    c = paper_cube_centres()
    mirror = mirror_partner(c, PAPER_II_ANGLES)
    assert (mirror >= 0).all()
    paper_ratio = paper_ii.ravel() / paper_ii.ravel()[mirror]
    small = stiffness_study(nachi, paper_path(100.0, 30.0, 10.0, 20.0, 0.3), c, keep_basis=True)
    E = small.E.ravel()
    print(f"\npaper (x, t)/(-x, 180-t): {paper_ratio.min():.3f}..{paper_ratio.max():.3f}")
    print(f"robohm: {np.abs(E / E[mirror] - 1).max():.1e}; best No. {np.nanargmax(small.E[:, 0]) + 1}")
    assert paper_ratio.max() > 1.5
    assert np.allclose(E, E[mirror], rtol=1e-9)
    share = rotational_share(np.stack([b for b in small.basis if b is not None]), nachi.joint_stiffness * 1000.0)
    print(f"rotational block's share of the index: {share:.4f}")
    assert share > 0.998  # eq 41 adds N*mm/rad entries to N/mm ones: the rotations dominate
    # the best cube: the paper's No. 31 or its mirror image No. 43 (a tie in robohm)
    assert np.isclose(np.nanmax(small.E), small.E[30].max(), rtol=1e-9)
    fit = fit_joint_stiffness(small.basis, paper_ii.ravel(), nachi.joint_stiffness)
    print(
        "fit k (N*m/rad)",
        np.array2string(fit.k, precision=3),
        f"median |res| {np.median(np.abs(fit.residual)):.3f}, max {np.abs(fit.residual).max():.3f}",
        f"r {fit.pearson:.3f}",
    )
    assert (fit.k > 0).all()
    assert np.abs(fit.residual).max() > 0.15  # the asymmetry stays unexplained
    large = paper_path(800.0, 500.0, 10.0, 20.0, 0.3)
    centre = np.array([[0.0, -1600.0, 800.0]])
    basis = np.stack(stiffness_study(nachi, large, centre, keep_basis=True).basis)
    draws = np.exp(np.random.default_rng(3).uniform(np.log(1e2), np.log(1e8), (24, 6)))
    spreads = []
    for k in [np.asarray(nachi.joint_stiffness), fit.k, *draws]:  # 26 joint-stiffness sets, one batch each
        El = index_of(basis, k * 1000.0).sum(axis=-1)
        spreads.append((El.max() - El.min()) / El.max())
        assert np.isclose(El[1], El[2], rtol=1e-9)  # 60 and 120 deg: mirror images, always tied
    print(
        f"large path spread over the angles: placeholder {spreads[0]:.4f}, fit {spreads[1]:.4f}, max {max(spreads):.4f}"
    )
    assert max(spreads) < 0.05
