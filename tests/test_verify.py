"""Verification catches injected faults at the right step."""

import gc
from pathlib import Path

import numpy as np
import pytest

from postproc import verify as verify_module
from postproc.fd_instructions import FD_UNSIMULATED
from postproc.nachi import NachiPost, write_program
from postproc.nachi_parse import parse_program, scan_moves
from postproc.settings import NachiSettings
from postproc.verify import verify
from robot.kinematics import fk
from robot.pathsolve import solve_path
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath


@pytest.fixture
def good(nachi, tmp_path):
    path = block_toolpath().transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    files = write_program(nachi, path, tmp_path, 1)
    return files[0], path


def _edit(file, step, fn):
    lines = file.read_bytes().decode("ascii").split("\r\n")
    prog = parse_program(file)
    ins = next(i for i in prog.instructions if i.step == step)
    lines[ins.line - 1] = fn(lines[ins.line - 1])
    file.write_bytes("\r\n".join(lines).encode("ascii"))
    return ins.line


def _move_steps(file):
    return [i.step for i in parse_program(file).moves]


def test_good_program_passes(nachi, good):
    report = verify([good[0]], nachi, planned=good[1])
    assert report.ok, report.summary()
    assert report.moves == len(good[1]) and report.path_error_mm < 0.05


def _set_xyz(line, x):
    """A MOVEX line with its target's x replaced."""
    head, rest = line.split(",L,(")
    nums, tail = rest.split(")", 1)
    return head + ",L,(" + ",".join([f"{x:.3f}"] + nums.split(",")[1:]) + ")" + tail


def test_unreachable_pose_named_by_step(nachi, good):
    file, _ = good
    step = _move_steps(file)[40]
    _edit(file, step, lambda s: _set_xyz(s, 9000.0))
    report = verify([file], nachi)
    assert not report.ok
    assert report.problems[0].step == step and "out of reach" in report.problems[0].reason


def test_joint_beyond_limit_named_by_step(nachi, good):
    file, _ = good
    step = _move_steps(file)[0]  # the joint move
    _edit(file, step, lambda s: s.split("(")[0] + "(-90.000,150.200,-30.000,0.000,-40.000,-90.000),R=10.0,H=1,MS")
    report = verify([file], nachi)
    assert not report.ok
    p = next(p for p in report.problems if "J2" in p.reason)
    assert p.step == step and "150" in p.reason


def test_wrist_flip_mid_segment_named_by_step(nachi, tmp_path):
    # J5 passes through 0 while the TCP moves linearly: the posture of the first point cannot
    # follow without J4/J6 turning half a turn
    q = np.array([[-90, 80, -30, 20, d, 10] for d in np.linspace(-12, 12, 25)])
    T = fk(nachi, q)
    post = NachiPost(nachi)
    post.prog_start("flip")
    post.move_j(q[0])
    post.set_speed(20)
    for k in range(1, len(q)):
        post.move_l(T[k])
    text = "\r\n".join(post._header + post._body.lines() + ["END"]) + "\r\n"
    prog = parse_program(text, name="SC300F-01-A.001")
    report = verify([prog], nachi)
    assert not report.ok
    p = report.problems[0]
    assert "flip" in p.reason
    crossing = int(np.argmin(np.abs(q[:, 4])))  # the move where J5 crosses zero
    assert abs(p.step - prog.moves[crossing].step) <= 1


@pytest.mark.parametrize("piece", [20_000, 2])
def test_joint_speed_limit(nachi, piece, monkeypatch):
    """A 30 deg turn of J6 over 1 mm at 1000 mm/s is found at its move, after slow moves (the moves'
    joint speeds checked a piece at a time: the same move named)."""
    monkeypatch.setattr(verify_module, "RUN_PIECE", piece)
    slow = [pose_matrix([x, -1600, 900, 0, 0, 180])[0] for x in (-5, -4, -3, -2, -1, 0)]
    T1 = pose_matrix([1, -1600, 900, 30, 0, 180])[0]  # 1 mm and 30 deg about the tool axis
    post = NachiPost(nachi)
    post.prog_start("fast")
    q = solve_path(nachi, np.stack([*slow, T1]), max_step_deg=None).q
    post.move_j(q[0])
    post.set_speed(20)
    for T in slow[1:]:
        post.move_l(T)
    post.set_speed(1000)
    post.move_l(T1)
    prog = parse_program("\r\n".join(post._header + post._body.lines() + ["END"]), name="SC300F-01-A.001")
    report = verify([prog], nachi)
    assert not report.ok
    (p,) = [p for p in report.problems if "deg/s" in p.reason]
    assert p.step == prog.moves[-1].step and "J6" in p.reason and "S=1000 mm/s" in p.reason


def test_linear_move_through_the_base_is_caught(nachi):
    """Both ends reachable, the straight line between them sweeps past the J1 axis."""
    a = pose_matrix([900, -300, 1200, 0, 0, 180])[0]
    b = pose_matrix([-900, 300, 1200, 0, 0, 180])[0]
    qa, _qb = solve_path(nachi, a).q[0], solve_path(nachi, b).q[0]  # each end alone is reachable
    post = NachiPost(nachi)
    post.prog_start("through")
    post.move_j(qa)
    post.set_speed(50)
    post.move_l(b)
    prog = parse_program("\r\n".join(post._header + post._body.lines() + ["END"]), name="SC300F-01-A.001")
    report = verify([prog], nachi)
    assert not report.ok
    assert report.problems[0].step == prog.moves[1].step
    assert any(w in report.problems[0].reason for w in ("flip", "reach", "limits", "deg/s"))


def test_planned_path_mismatch(nachi, good):
    file, path = good
    moved = path.transformed(pose_matrix([0.5, 0, 0, 0, 0, 0])[0])
    report = verify([file], nachi, planned=moved)
    assert not report.ok and "planned path" in report.problems[0].reason


def test_missing_chunk_is_reported(nachi, tmp_path):
    main = parse_program("' main\r\nCALLP 5\r\nEND\r\n", name="SC300F-01-A.004")
    report = verify([main], nachi)
    assert not report.ok and "calls program 5" in report.problems[0].reason


def test_long_runs_verified_in_pieces_give_the_one_pass_result(nachi, good, monkeypatch):
    """A long run of linear moves is solved in pieces (bounded memory); each piece keeps the posture the
    run began in: the same joints, samples, verdict and figures as one pass, and a fault is still found."""
    file, path = good
    whole = verify([file], nachi, planned=path)
    monkeypatch.setattr(verify_module, "RUN_PIECE", 7)
    pieces = verify([file], nachi, planned=path)
    assert whole.ok and pieces.ok and pieces.branches == whole.branches
    assert (pieces.moves, pieces.min_margin_deg, pieces.max_speed_ratio) == (
        whole.moves,
        whole.min_margin_deg,
        whole.max_speed_ratio,
    )
    assert pieces.path_error_mm == whole.path_error_mm and pieces.duration_s == whole.duration_s
    assert pieces.min_singularity == whole.min_singularity  # the samples between the targets are the same
    step = _move_steps(file)[40]  # a fault in a later piece is found, at its step
    _edit(file, step, lambda s: _set_xyz(s, 9000.0))
    bad = verify([file], nachi)
    assert not bad.ok and bad.problems[0].step == step and "out of reach" in bad.problems[0].reason


def _insert_line(file, text: str) -> None:
    """A line inserted after the program's second line (its first move and what follows)."""
    lines = file.read_bytes().decode("ascii").split("\r\n")
    file.write_bytes("\r\n".join([*lines[:5], text, *lines[5:]]).encode("ascii"))


def test_fd_instructions_robohm_does_not_simulate_are_not_verified(nachi, good):
    """A real FD multitask instruction (FORKMCR) is NOT VERIFIED, named with what it does; a word that
    is not FD at all stays a problem (FAILED)."""
    file, path = good
    _insert_line(file, "FORKMCR 71,26")
    report = verify([file], nachi, planned=path)
    assert not report.ok and not report.problems
    assert any("FORKMCR 71,26" in u.reason and "multitask" in u.reason for u in report.unverified)
    _insert_line(file, "FROBNICATE 3")
    report = verify([file], nachi, planned=path)
    assert any("FROBNICATE" in p.reason and "not a NACHI instruction" in p.reason for p in report.problems)


def test_fd_list_sources_show_their_instructions():
    """Every instruction the list says a real controller file holds is in that file."""
    examples = Path(__file__).resolve().parent / "data" / "nachi-examples"
    checked = 0
    for word, (_, source) in FD_UNSIMULATED.items():
        f = examples / source
        if f.is_file():
            words = {ln.split()[0] for ln in f.read_text(encoding="ascii").splitlines() if ln.split()}
            assert word in words, (word, source)
            checked += 1
    assert checked >= 15


@pytest.mark.parametrize("line", ["SETM O1 ,1", "SETM  O11,1", "SETM O11, 1", "WAITI  I3", "DELAY  0.5"])
def test_a_signal_line_in_another_spacing_is_not_passed(nachi, good, line):
    """make fuzz's finding: 'SETM O1 ,1' (the extruder's O11 turned into O1) read as a signal and PASSED;
    the independent oracle knows only the real files' form. It is a problem now, naming the form."""
    file, path = good
    _insert_line(file, line)
    report = verify([file], nachi, planned=path)
    assert any("is not of the form" in p.reason and line in p.reason for p in report.problems), report.summary()


def test_the_moves_go_when_verify_returns(nachi, good):
    """The verifier's per-move arrays (its moves' poses, joints, the tables read back) are let go as verify
    returns, not kept by a reference cycle until the garbage collector's next full pass: with the
    collector off, nothing of them is left."""
    file, path = good
    gc.collect()
    gc.disable()
    try:
        report = verify([file], nachi, planned=path)
        left = [o for o in gc.get_objects() if isinstance(o, verify_module._Moves)]
    finally:
        gc.enable()
    assert report.ok and not left


def test_programs_given_as_texts_tables_or_files_verify_alike(nachi, tmp_path):
    """A main program and its chunks verified from their files, from (name, text) pairs and from the
    caller's own tables: the same report; the caller's tables keep their columns (the ones verify read
    itself are let go), and a fault in a chunk is named at the line and step the parser gives it."""
    path = block_toolpath().transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    files = write_program(nachi, path, tmp_path, 10, NachiSettings(number=10, chunk_steps=40))
    assert len(files) > 3
    texts = [(f.name, f.read_bytes().decode("ascii")) for f in files]
    tables = [scan_moves(t, n) for n, t in texts]
    values = [t.values.copy() for t in tables]
    by_file, by_text, by_table = (verify(p, nachi, planned=path) for p in (files, iter(texts), tables))
    assert by_file.ok and by_text.summary() == by_file.summary() == by_table.summary()
    assert by_text.moves == by_table.moves == len(path) + len(files) - 2  # each chunk after the first opens at rest
    assert all(np.array_equal(t.values, v) for t, v in zip(tables, values))
    chunk = files[2]
    step = _move_steps(chunk)[5]
    line = _edit(chunk, step, lambda s: _set_xyz(s, 9000.0))
    bad = verify(((f.name, f.read_bytes().decode("ascii")) for f in files), nachi)
    first = bad.problems[0]
    assert (first.program, first.line, first.step) == (chunk.name, line, step) and "out of reach" in first.reason


def test_a_chunked_programs_path_error_is_the_nearest_points_and_a_stray_target_is_named(nachi, tmp_path, monkeypatch):
    """A main program and chunks (each chunk opening with a joint move where the one before ended: more
    moves than planned points) is matched to the plan point for point: its path error is the both-ways
    nearest-point distance that scipy's KD-tree finds (the reference: the matching turned off), and a
    target moved 0.5 mm off is named at its line."""
    path = block_toolpath().transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    files = write_program(nachi, path, tmp_path, 10, NachiSettings(number=10, chunk_steps=40))
    report = verify(files, nachi, planned=path)
    with monkeypatch.context() as mp:
        mp.setattr(verify_module, "plan_match", lambda *args: None)
        nearest = verify(files, nachi, planned=path)
    assert report.ok and report.moves > len(path) and report.summary() == nearest.summary()
    assert report.path_error_mm == pytest.approx(nearest.path_error_mm, rel=1e-12)
    chunk = files[3]
    step = _move_steps(chunk)[6]

    def off(line):
        head, rest = line.split(",L,(")
        nums, tail = rest.split(")", 1)
        v = [float(x) for x in nums.split(",")]
        return head + ",L,(" + ",".join(f"{x:.3f}" for x in [v[0] + 0.5, *v[1:]]) + ")" + tail

    line = _edit(chunk, step, off)
    bad = verify(files, nachi, planned=path)
    first = next(p for p in bad.problems if "planned path" in p.reason)
    assert (first.program, first.line, first.step) == (chunk.name, line, step) and "0.5000 mm" in first.reason
