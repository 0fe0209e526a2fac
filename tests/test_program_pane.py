"""The viewer's program pane: which written MOVEX line reaches each path point."""

from __future__ import annotations

import numpy as np

from pipeline.report.program_pane import MATCH_MM, move_lines
from postproc.nachi_parse import INTERPS, scan_moves
from slicing.toolpath import load_toolpath


def test_every_straight_move_is_named_at_the_path_point_it_reaches(sample_run):
    """Against the verifier's own reading of the same files (a second parser): every straight move of
    the main program and its chunks, in order, is named once, at a path point its target lies on, and
    the points follow the program's order (bearing-seat: tool changes and joint moves between them)."""
    out = sample_run("bearing-seat") / "out"
    placed = load_toolpath(out / "toolpath_robot.npz")
    programs = sorted((out / "programs").glob("*-A.*"), key=lambda f: int(f.suffix[1:]))
    named = sorted(move_lines(programs, placed.points).items())
    expected = []
    for f in programs:
        table = scan_moves(f.read_text(encoding="ascii"), f.name)
        for k in np.flatnonzero(table.interp == INTERPS.index("L")):
            expected.append((f.name, table.line_step(int(k))[0], table.values[k, :3]))
    assert len(expected) > 100
    assert [(f, no) for _, (f, no, _) in named] == [(f, no) for f, no, _ in expected]
    points = np.array([p for p, _ in named])
    assert np.all(np.diff(points) > 0)
    targets = np.array([v for _, _, v in expected])
    assert np.abs(placed.points[points] - targets).max() < MATCH_MM
    assert all(text.startswith("MOVEX") and ",L,(" in text for _, (_, _, text) in named)
