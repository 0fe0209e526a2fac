"""Toolpath type: file round trips, segments, transforms and malformed files."""

import numpy as np
import pytest

from robot.exceptions import InputError
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT, TRAVEL, Toolpath, load_toolpath


@pytest.fixture
def path():
    return block_toolpath((6, 4, 0.4), layer_height=0.2, track_width=1.0)


@pytest.mark.parametrize("ext", ["csv", "json"])
def test_round_trip(tmp_path, path, ext):
    p = tmp_path / f"path.{ext}"
    getattr(path, f"to_{ext}")(p)
    back = load_toolpath(p)
    assert np.allclose(back.points, path.points, atol=1e-6)
    assert np.allclose(back.axis, path.axis, atol=1e-6)
    assert np.array_equal(back.kind, path.kind) and np.array_equal(back.layer, path.layer)
    assert np.allclose(back.speed, path.speed, atol=1e-3) and back.frame == path.frame


def test_segments_cover_the_path_in_order(path):
    segs = path.segments()
    assert segs[0][1] == 0 and segs[-1][2] == len(path)
    assert all(a[2] == b[1] for a, b in zip(segs, segs[1:]))
    assert all(a[0] != b[0] for a, b in zip(segs, segs[1:]))
    assert {k for k, _, _ in segs} == {TRAVEL, DEPOSIT}


def test_transform_moves_points_and_axes(path):
    T = pose_matrix([100, -1600, 800, 90, 0, 180])[0]
    moved = path.transformed(T, frame="base")
    assert moved.frame == "base"
    assert np.allclose(moved.points, path.points @ T[:3, :3].T + T[:3, 3])
    assert np.allclose(moved.axis[0], T[:3, :3] @ path.axis[0])

    def d(p):
        return np.linalg.norm(np.diff(p.points, axis=0), axis=1)

    assert np.allclose(d(moved), d(path))  # rigid: move lengths unchanged
    assert abs(moved.duration_s() - path.duration_s()) < 1e-9


def test_bad_csv_names_the_line(tmp_path, path):
    p = tmp_path / "bad.csv"
    path.to_csv(p)
    lines = p.read_text().splitlines()
    lines[5] = lines[5].replace(",deposit", ",squirt").replace(",travel", ",squirt")
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"bad.csv, line 6: kind must be one of"):
        load_toolpath(p)
    lines[5] = "1,2,3"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 6: expected 10 comma-separated fields"):
        load_toolpath(p)


def test_bad_json_and_suffix(tmp_path):
    p = tmp_path / "x.json"
    p.write_text('{"format": "something-else"}')
    with pytest.raises(InputError, match="not a robohm toolpath"):
        load_toolpath(p)
    with pytest.raises(InputError, match="expected a toolpath .npz, .json or .csv"):
        load_toolpath(tmp_path / "x.gcode")


def test_shape_checks():
    with pytest.raises(InputError, match="axis"):
        Toolpath(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3), np.zeros(3), np.zeros(3))
