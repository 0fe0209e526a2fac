"""robot.pathstream: the sampled path followed in pieces gives what the whole-path search gives."""

from __future__ import annotations

import numpy as np
import pytest

from robot import pathsolve, pathstream
from robot.exceptions import UnreachableError
from robot.pathsolve import solve_path
from robot.poses import pose_matrix


def zigzag(n: int, reach_x: float = 1600.0, turn_deg: float = 0.0, wind: bool = False) -> np.ndarray:
    """A zigzag of n targets, the tool tilted 30 deg from down, turning about z by turn_deg on every
    move (back and forth, or with wind always the same way)."""
    x = np.linspace(1200.0, reach_x, n)
    y = np.where(np.arange(n) % 2, -200.0, 200.0)
    rz = turn_deg * (np.arange(n) if wind else np.arange(n) % 2)
    v = np.column_stack([x, y, np.full(n, 500.0), rz, np.full(n, 150.0), np.full(n, 20.0)])
    return pose_matrix(v)


def both(monkeypatch, nachi, T, **kw):
    """solve_path's result (or its UnreachableError) in memory, and followed in pieces of 997 samples."""
    out = []
    for piece in (10**9, 997):
        monkeypatch.setattr(pathstream, "PIECE_SAMPLES", piece)
        monkeypatch.setattr(pathsolve, "PIECE_SAMPLES", piece)
        try:
            out.append(solve_path(nachi, T, **kw))
        except UnreachableError as exc:
            out.append(exc)
    return out


@pytest.mark.parametrize(
    "kw",
    [
        {"sample_mm": 2.0},
        {"sample_mm": 2.0, "q_start": [0, 60, -40, 0, 60, 0]},
        {"sample_mm": 1.0, "sample_deg": 1.0, "turn": 3.0},
        {"sample_mm": 3.0, "joints_every": 7, "turn": 40.0},
    ],
)
def test_pieces_give_the_whole_paths_joints_bit_for_bit(monkeypatch, nachi, kw):
    kw = dict(kw)
    T = zigzag(600, turn_deg=kw.pop("turn", 0.0))
    if "joints_every" in kw:
        kw["joint_moves"] = np.arange(len(T)) % kw.pop("joints_every") == 0
    whole, pieces = both(monkeypatch, nachi, T, **kw)
    assert not isinstance(whole, Exception), whole
    assert pathstream.split(T, kw["sample_mm"], kw.get("sample_deg", 5.0), kw.get("joint_moves")).total > 5 * 997
    assert whole.label == pieces.label and whole.branch == pieces.branch
    for a, b in ((whole.q, pieces.q), (whole.flags, pieces.flags), (whole.margin, pieces.margin)):
        assert a.shape == b.shape and np.array_equal(a, b)


@pytest.mark.parametrize(
    "case",
    ["out of reach", "margin", "jump", "winds past its limits"],
)
def test_pieces_fail_where_and_as_the_whole_path_fails(monkeypatch, nachi, case):
    """The same UnreachableError (message, target, pose) for a path that leaves the robot's reach, one
    that comes nearer its limits than asked, one whose joints step further than allowed, and one
    that winds the tool past J6's limits."""
    kw = {"sample_mm": 2.0}
    if case == "out of reach":
        T = zigzag(600, reach_x=4000.0)
    elif case == "margin":
        T, kw["min_margin_deg"] = zigzag(600), 50.0
    elif case == "jump":
        T = zigzag(600, turn_deg=2.0)
        T[450:, :3, 3] += [0.0, 0.0, 300.0]  # a sudden climb: there the joints step further than allowed
        kw["sample_mm"], kw["max_step_deg"] = 20.0, 1.5
    else:
        T = zigzag(600, turn_deg=3.0, wind=True)
    whole, pieces = both(monkeypatch, nachi, T, **kw)
    assert isinstance(whole, UnreachableError) and isinstance(pieces, UnreachableError)
    assert str(whole) == str(pieces) and whole.index == pieces.index and whole.pose == pieces.pose
