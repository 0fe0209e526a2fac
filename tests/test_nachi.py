"""NACHI writer and parser: round trips, chunking, the real controller files, signals."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.nachi import NachiPost, _Body, program_name, write_program
from postproc.nachi_parse import _scan_fast, _scan_lines, parse_program
from postproc.settings import NachiSettings
from postproc.verify import verify
from robot.exceptions import InputError, VerificationError
from robot.kinematics import fk
from robot.pathsolve import solve_path
from robot.poses import pose_matrix, pose_vector
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT

# programs saved by real NACHI controllers (public repositories, see SOURCES.md)
EXAMPLES = Path(__file__).resolve().parent / "data" / "nachi-examples"


def _line_poses(n=20):
    v = np.zeros((n, 6))
    v[:, 0] = np.linspace(-300, 300, n)
    v[:, 1] = -1600
    v[:, 2] = 900
    v[:, 3] = np.linspace(-20, 20, n)
    v[:, 5] = 180
    return pose_matrix(v)


def every_instruction(post, T, q, note="linear part"):
    """Drive a Post through every call of its interface: tool 2, a joint move, output 11 on, waits for
    inputs 3 (on) and 4 (off), a 0.5 s dwell, a comment, nine linear moves at 25 mm/s with a 2 mm zone,
    an exact-stop circle through T[10] to T[12], output 11 off."""
    post.prog_start("rt")
    post.set_tool(2)
    post.move_j(q[0])
    post.set_do(11, 1)
    post.wait_di(3, 1)
    post.wait_di(4, 0)
    post.pause(0.5)
    post.comment(note)
    post.set_speed(25.0)
    post.set_zone(2.0)
    for k in range(1, 10):
        post.move_l(T[k])
    post.set_zone(-1)
    post.move_c(T[10], q[10], T[12], q[12])
    post.set_do(11, 0)
    post.prog_finish()


def test_round_trip_every_instruction(nachi, tmp_path):
    T = _line_poses()
    q = solve_path(nachi, T).q  # the branch with the most joint-limit margin
    post = NachiPost(nachi, NachiSettings(number=7, job="round trip"))
    every_instruction(post, T, q)
    files = post.save(tmp_path)
    assert [f.name for f in files] == ["SC300F-01-A.007"]
    raw = files[0].read_bytes()
    assert raw.endswith(b"END\r\n") and b"\n" not in raw.replace(b"\r\n", b"") and raw.isascii()
    prog = parse_program(files[0])
    kinds = [i.kind for i in prog.instructions]
    assert kinds.count("move") == 12 and "other" not in kinds
    moves = prog.moves
    assert moves[0].target_kind == "joints" and np.allclose(moves[0].values, q[0], atol=5e-4)
    assert moves[0].tool == 2 and moves[0].speed_unit == "%"
    lin = [m for m in moves if m.interp == "L"]
    assert np.allclose([m.values for m in lin], np.round(pose_vector(T[1:10]), 3), atol=5e-4)
    assert all(m.speed == 25.0 and m.speed_unit == "mm/s" and m.accuracy == 4 for m in lin)
    assert [m.interp for m in moves[-2:]] == ["C1", "C2"] and moves[-1].exact and moves[-1].accuracy == 1
    sig = [(i.kind, i.port, i.value) for i in prog.instructions if i.kind in ("set_output", "wait_input")]
    assert sig == [("set_output", 11, 1), ("wait_input", 3, 1), ("wait_input", 4, 0), ("set_output", 11, 0)]
    assert [i.seconds for i in prog.instructions if i.kind == "delay"] == [0.5]


def test_real_controller_files_parse_completely():
    for name, moves in (("MZ04-01-A.003", 16), ("MZ07-01-A.100", 2)):
        path = EXAMPLES / name
        prog = parse_program(path)
        lines = path.read_bytes().decode("ascii").splitlines()
        assert len(prog.instructions) == len(lines)  # nothing dropped
        assert [i.line for i in prog.instructions] == list(range(1, len(lines) + 1))
        movex = [i for i, text in zip(prog.instructions, lines) if text.strip().startswith("MOVEX")]
        assert len(movex) == moves and all(i.kind == "move" for i in movex)
        for i in prog.instructions:
            if i.kind == "other":
                assert i.text == lines[i.line - 1].strip()
    first = parse_program(EXAMPLES / "MZ04-01-A.003").moves[0]
    assert first.values == (309.732, 4.361, 494.75, -2.677, 0.987, -178.214)
    assert first.accuracy == 8 and first.speed == 4000.0 and first.conf == "0000" and first.frame == "M1X"
    lc = parse_program(EXAMPLES / "MZ04-01-A.003").moves[1]
    assert lc.extra == {"LC1": "793"}
    var = parse_program(EXAMPLES / "MZ07-01-A.100").moves
    assert [m.target_kind for m in var] == ["variable", "variable"] and var[0].frame == "M1W"


def test_chunked_program_calls_chunks_in_order(nachi, tmp_path):
    path = block_toolpath((20, 20, 1), 0.5, 2.0).transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    for style, call in (("plain", "CALLP 11"), ("bracket", "CALLP [011]")):
        out = tmp_path / style
        files = write_program(nachi, path, out, 10, NachiSettings(number=10, chunk_steps=25, callp_style=style))
        names = [f.name for f in files]
        assert names[0] == "SC300F-01-A.010" and len(names) > 3
        main = parse_program(files[0])
        calls = [i for i in main.instructions if i.kind == "call"]
        assert [c.target for c in calls] == list(range(11, 10 + len(names)))
        assert call in files[0].read_text()
        for k, f in enumerate(files[1:]):
            prog = parse_program(f)
            steps = [i for i in prog.instructions if i.kind not in ("comment", "blank", "end")]
            assert prog.instructions[-1].kind == "end"
            # cut only where every output is off; each chunk after the first opens with a joint move
            outputs = {}
            for i in steps:
                if i.kind == "set_output":
                    outputs[i.port] = i.value
            assert not any(outputs.values()), f"{f.name} ends with an output on"
            if k > 0:
                assert steps[0].kind == "move" and steps[0].target_kind == "joints"
            # at most chunk_steps instructions plus the opening move, unless one work segment is longer
            assert len(steps) <= 26 + 1 or sum(i.kind == "set_output" for i in steps) == 2
        report = verify(files, nachi, planned=path)
        assert report.ok and report.moves == len(path) + len(names) - 2


def test_write_program_signals_follow_segments(nachi, tmp_path):
    path = block_toolpath((10, 10, 1), 0.25, 2.0).transformed(pose_matrix([200, -1500, 700, 30, 0, 0])[0], frame="base")
    files = write_program(nachi, path, tmp_path, 3)
    prog = parse_program(files[0])
    on = [i for i in prog.instructions if i.kind == "set_output" and i.value == 1]
    deposits = [s for s in path.segments() if s[0] == DEPOSIT]
    assert len(on) == len(deposits) and all(i.port == 11 for i in on)
    # the TCP of every move (FK of the joint target, the pose of the others) is the planned point
    moves = prog.moves
    first = fk(nachi, np.array(moves[0].values))[0, :3, 3]
    rest = np.array([m.values[:3] for m in moves[1:]])
    assert np.allclose(np.vstack([first, rest]), path.points, atol=0.05)


def test_part_frame_path_is_refused(nachi, tmp_path):
    with pytest.raises(InputError, match="world frame"):
        write_program(nachi, block_toolpath(), tmp_path, 1)


def test_failing_program_is_never_written(nachi, tmp_path):
    post = NachiPost(nachi)
    post.prog_start("bad")
    post.move_j([0, 170, 0, 0, 30, 0])  # J2 beyond its 150 deg limit
    with pytest.raises(VerificationError, match="J2"):
        post.save(tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_program_name_and_number_limits():
    assert program_name("SC300F-01", 5) == "SC300F-01-A.005"
    assert program_name("SC300F-01", 1234) == "SC300F-01-A.1234"
    with pytest.raises(InputError, match="0..9999"):
        NachiSettings(number=10000)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(1, 6), min_size=0, max_size=12), st.data(), st.booleans())
def test_the_body_cut_anywhere_is_its_lines_joined(tmp_path_factory, sizes, data, on_disk):
    """The writer's body kept as blocks of lines (a batch of moves is one block), in memory or on disk,
    gives, for any range of lines, what a plain list of the same lines joined by CRLF gives: across
    blocks, inside one, empty."""
    body, plain = _Body(tmp_path_factory.mktemp("body") if on_disk else None), []
    for k, n in enumerate(sizes):
        rows = [f"L{k}.{i}" for i in range(n)]
        if n == 1 and k % 2:
            body.append(rows[0])
        else:
            body.add("\r\n".join(rows), n)
        plain += rows
    assert len(body) == len(plain) and body.lines() == plain
    a = data.draw(st.integers(0, len(plain)))
    b = data.draw(st.integers(0, len(plain)))
    assert body.text(a, b) == "\r\n".join(plain[a:b])
    assert body.block(a, b) == (["\r\n".join(plain[a:b])] if b > a else [])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.sampled_from(["move", "move", "move", "comment", "blank", "setm", "delay", "rem"]), max_size=60))
def test_a_moves_line_and_step_from_the_strict_reading_are_the_texts(kinds):
    """The strict reading finds move k's line from the lines that are not moves it kept: the line and
    program step the text itself gives (counted here line by line), and what the line-by-line reading says."""
    forms = {
        "move": "MOVEX A=3,AC=0,SM=0,M1X,L,(1.0,2.0,3.0,4.0,5.0,6.0),S=20.0,H=1,MS",
        "comment": "' a note",
        "blank": "",
        "setm": "SETM O11,1",
        "delay": "DELAY 0.5",
        "rem": "REM a note",
    }
    lines = ["MOVEX A=1P,AC=0,SM=0,M1J,P,(0.0,90.0,0.0,0.0,-90.0,0.0),R=10.0,H=1,MS"]
    lines += [forms[k] for k in kinds] + ["END"]
    text = "\r\n".join(lines) + "\r\n"
    fast, slow = _scan_fast(text, "p"), _scan_lines(text, "p")
    assert fast is not None and fast.other_lines is not None
    expected, step = [], 0
    for number, line in enumerate(lines, start=1):
        step += line not in (forms["comment"], forms["blank"], forms["rem"])
        if line.startswith("MOVEX"):
            expected.append((number, step))
    assert [fast.line_step(k) for k in range(len(expected))] == expected
    assert [slow.line_step(k) for k in range(len(expected))] == expected


def test_the_whole_text_reading_of_every_head_is_the_line_by_line_one():
    """Every accuracy level (A=1..8, exact stops A=1P..8P), AC= and SM=, both frames and the
    interpolations: the fast reading (each kind of head read once) gives the line-by-line table."""
    lines = ["' every head"]
    for a in [*(str(k) for k in range(1, 9)), *(f"{k}P" for k in range(1, 9))]:
        for ac in range(4):
            for frame, interp, unit in (("M1X", "L", "S=20.0"), ("M1J", "P", "R=10.0"), ("M1X", "P", "S=5.5")):
                sm = (int(a[0]) + ac) % 4
                lines.append(f"MOVEX A={a},AC={ac},SM={sm},{frame},{interp},(1.0,2.0,3.0,4.0,5.0,6.0),{unit},H=1,MS")
    text = "\r\n".join([*lines, "END"]) + "\r\n"
    fast, slow = _scan_fast(text, "p"), _scan_lines(text, "p")
    assert fast is not None and not slow.problems and not slow.unverified
    assert len(fast.values) == 16 * 4 * 3
    for f in ("values", "frame", "interp", "speed", "pct", "tool", "accuracy", "accel_level"):
        assert np.array_equal(getattr(fast, f), getattr(slow, f)), f
    assert sorted(set(fast.accuracy.tolist())) == list(range(9)) and sorted(set(fast.accel_level.tolist())) == [
        0,
        1,
        2,
        3,
    ]
