"""The viewer's program pane: which written MOVEX line reaches each path point."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.report.program_pane import LOOK_AHEAD, MATCH_MM, _match_in_order, move_lines
from postproc.nachi_parse import INTERPS, scan_moves
from slicing.toolpath import load_toolpath


def test_every_straight_move_is_named_at_the_path_point_it_reaches(sample_run):
    """Against the verifier's own reading of the same files (a second parser): every straight move of
    the main program and its chunks, in order, is named once, at a path point its target lies on, and
    the points follow the program's order (bearing-seat: tool changes and joint moves between them)."""
    out = sample_run("bearing-seat") / "out"
    placed = load_toolpath(out / "toolpath_robot.npz")
    programs = sorted((out / "programs").glob("*-A.*"), key=lambda f: int(f.suffix[1:]))
    named = move_lines(programs, placed.points)
    expected = []
    for f in programs:
        table = scan_moves(f.read_text(encoding="ascii"), f.name)
        for k in np.flatnonzero(table.interp == INTERPS.index("L")):
            expected.append((f.name, table.line_step(int(k))[0], table.values[k, :3]))
    assert len(expected) > 100
    assert [(named.files[f], no) for f, no in zip(named.file, named.line)] == [(f, no) for f, no, _ in expected]
    assert np.all(np.diff(named.point) > 0)
    targets = np.array([v for _, _, v in expected])
    assert np.abs(placed.points[named.point] - targets).max() < MATCH_MM
    pane = named.pane()
    assert len(pane) == len(expected)  # under the pane's limit: every line is shown
    assert all(text.startswith("MOVEX") and ",L,(" in text for _, _, _, text in pane)
    assert [(f, no) for _, f, no, _ in pane] == [(f, no) for f, no, _ in expected]


def _one_by_one(xyz: np.ndarray, pts: np.ndarray) -> list[int]:
    """The matching asked target by target (the definition): -1 where none of the points ahead is near."""
    out, p = [], 0
    for x in xyz:
        hit = -1
        for j in range(p, min(p + LOOK_AHEAD, len(pts))):
            if np.all(np.abs(pts[j] - x) < MATCH_MM):
                hit = j
                break
        out.append(hit)
        p = hit + 1 if hit >= 0 else p
    return out


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.sampled_from(["next", "skip", "extra", "repeat", "off"]), min_size=0, max_size=300),
    st.integers(0, 2**31 - 1),
)
def test_blockwise_matching_is_the_target_by_target_search(steps, seed):
    """Programs built from a path by following it (next point), skipping points (joint moves), adding
    targets on no point (approaches), repeating a point and moving off it by less than the tolerance
    ("off"): the block search gives exactly the target-by-target answer."""
    rng = np.random.default_rng(seed)
    pts = np.round(rng.uniform(-50, 50, (len(steps) + 20, 3)), 3)
    pts[rng.random(len(pts)) < 0.1] = pts[0]  # some points repeat, so a later one can also be near
    xyz, p = [], 0
    for s in steps:
        if s == "next":
            xyz.append(pts[p % len(pts)])
            p += 1
        elif s == "skip":
            p += int(rng.integers(1, 2 * LOOK_AHEAD))
        elif s == "extra":
            xyz.append(rng.uniform(-60, 60, 3))
        elif s == "repeat":
            xyz.append(pts[max(p - 1, 0) % len(pts)])
        else:
            xyz.append(pts[p % len(pts)] + rng.uniform(-1.5, 1.5, 3) * MATCH_MM)
            p += 1
    xyz = np.array(xyz).reshape(-1, 3)
    assert _match_in_order(xyz, pts).tolist() == _one_by_one(xyz, pts)


def test_long_runs_and_a_program_that_reaches_no_point():
    """A long program that follows the path (the blocks grow), and one whose every target is off the
    path by more than the tolerance (a sag-compensated program): the same as target by target."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(-500, 500, (50_000, 3))
    follow = np.delete(pts, np.arange(100, 50_000, 997), axis=0)  # a joint move every 997 points
    assert _match_in_order(follow, pts).tolist() == _one_by_one(follow, pts)
    shifted = pts + np.array([0.0, 0.0, 0.4])
    assert np.all(_match_in_order(shifted, pts) == -1)


def test_a_program_with_bytes_that_are_not_ascii_still_names_its_lines(tmp_path):
    """A file edited by hand (a comment in Latin-1 before the moves): each move is named at its own line."""
    f = tmp_path / "SC300F-01-A.001"
    moves = [f"MOVEX A=3,AC=0,SM=1,M1X,L,({x}.000,-1600.000,800.000,0.000,0.000,180.000),S=20.0,H=1,MS" for x in (1, 2)]
    f.write_bytes(b"' r\xe9glage\r\n" + "\r\n".join([*moves, "END"]).encode("ascii") + b"\r\n")
    named = move_lines([f], np.array([[1.0, -1600.0, 800.0], [2.0, -1600.0, 800.0]]))
    assert named.point.tolist() == [0, 1] and named.line.tolist() == [2, 3]
    assert [text for _, _, _, text in named.pane()] == moves
