"""The second controller writer (a motion list): the same parse-back shape as the NACHI writer."""

import numpy as np
from test_nachi import _line_poses, every_instruction

from postproc.motion_csv import MotionCsvPost, motion_csv_texts, read_motion_csv
from postproc.nachi import program_texts
from postproc.nachi_parse import FRAMES, INTERPS, scan_moves
from postproc.verify import verify
from robot.pathsolve import solve_path
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath


def test_round_trip_every_instruction(nachi, tmp_path):
    T = _line_poses()
    q = solve_path(nachi, T).q
    post = MotionCsvPost(nachi, joint_speed_pct=20.0, tool=1)
    every_instruction(post, T, q, note="linear part\nwith a newline")
    (path,) = post.save(tmp_path)
    raw = path.read_bytes()
    assert raw.isascii() and raw.endswith(b"end\n") and b"\r" not in raw
    table = read_motion_csv(path)
    assert not table.problems and len(table.values) == 12
    assert [FRAMES[f] for f in table.frame] == ["M1J"] + ["M1X"] * 11
    assert [INTERPS[i] for i in table.interp] == ["P"] + ["L"] * 9 + ["C1", "C2"]
    assert np.allclose(table.values[0], q[0], atol=5e-4) and table.pct[0] and table.speed[0] == 20.0
    # the linear targets are the poses: through the controller's Rz Ry Rx convention back to 4x4
    back = pose_matrix(table.values[1:])
    want = T[[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12]]
    assert np.allclose(back[:, :3, 3], want[:, :3, 3], atol=5e-4) and np.allclose(
        back[:, :3, :3], want[:, :3, :3], atol=1e-4
    )
    assert np.all(table.speed[1:] == 25.0) and np.all(table.tool == 2)
    assert [line for line in raw.decode().splitlines() if line.startswith(("do", "wait", "pause"))] == [
        "do,11,1",
        "wait,3,1",
        "wait,4,0",
        "pause,0.50",
        "do,11,0",
    ]
    assert "# linear part?with a newline" in raw.decode()  # one comment line, control characters replaced


def test_the_same_path_gives_the_nachi_program_s_moves(nachi):
    """NACHI program and motion list of one path: parsed back, the same targets, kinds, speeds and
    tools (two writers, two readers), and both pass the same re-simulation."""
    path = block_toolpath().transformed(pose_matrix([0, -1500, 1000, 0, 0, 0])[0], frame="base")
    nachi_texts, nachi_report, jp_a = program_texts(nachi, path)
    csv_texts, csv_report, jp_b = motion_csv_texts(nachi, path)
    (text,) = nachi_texts.values()
    a = scan_moves(text, "nachi")
    b = read_motion_csv(next(iter(csv_texts.values())), "motion.csv")
    assert (
        np.array_equal(a.values, b.values) and np.array_equal(a.frame, b.frame) and np.array_equal(a.interp, b.interp)
    )
    assert np.array_equal(a.speed, b.speed) and np.array_equal(a.pct, b.pct) and np.array_equal(a.tool, b.tool)
    assert nachi_report.ok and csv_report.ok and np.array_equal(jp_a.q, jp_b.q)
    assert abs(nachi_report.duration_s - csv_report.duration_s) < 1e-9


def test_a_damaged_list_fails_closed(nachi):
    path = block_toolpath().transformed(pose_matrix([0, -1500, 1000, 0, 0, 0])[0], frame="base")
    (text,) = motion_csv_texts(nachi, path)[0].values()
    lines = text.splitlines()
    cut = "\n".join(lines[: len(lines) // 2]) + "\n"  # a copy cut short: no end line
    r = verify([read_motion_csv(cut, "cut.csv")], nachi)
    assert not r.ok and any("cut short" in p.reason for p in r.problems)
    k = next(i for i, line in enumerate(lines) if line.startswith("move,L"))
    bad = lines[:k] + ["move,L,1,2,3,x,0,0,10,mm/s,1,1"] + lines[k + 1 :]
    r = verify([read_motion_csv("\n".join(bad) + "\n", "bad.csv")], nachi)
    assert not r.ok and r.problems[0].line == k + 1 and "not a finite number" in r.problems[0].reason
    jump = lines[:k] + ["goto,3"] + lines[k:]
    r = verify([read_motion_csv("\n".join(jump) + "\n", "jump.csv")], nachi)
    assert not r.ok and "not an instruction" in r.problems[0].reason
