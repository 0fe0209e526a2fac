"""One cycle time (issues 33, 36): the programs' headers, the G-code's, the verdict line and the report
state one figure, the motion model's, and beside it the programmed-speed figure, which is the
program's moves and dwells at their programmed speeds (computed here from the program text alone)."""

import html
import re
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc import cycle as cycle_module
from postproc.cycle import program_cycle, stop_sections
from postproc.nachi import program_texts
from postproc.settings import MotionSettings
from robot.poses import pose_matrix
from robot.trajectory import MotionLimits, profile
from slicing.parametric import block_toolpath
from slicing.toolpath import TRAVEL, hours_minutes

MOVE = re.compile(r"^MOVEX [^(\n]*,M1X,L,\(([^)]*)\),S=([0-9.]+),", re.M)
DELAY = re.compile(r"^DELAY ([0-9.]+)", re.M)


def test_the_cycle_time_is_the_programs_moves_and_dwells(nachi):
    path = block_toolpath((40.0, 30.0, 4.0), 2.0, 5.0).transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], "base")
    texts, report, _ = program_texts(nachi, path, motion=MotionSettings(prime_s=0.7, retract_s=0.4))
    ((name, text),) = texts.items()
    # the first move is a joint move to the first point; then straight moves between the written targets
    moves = [(np.array([float(v) for v in m.group(1).split(",")[:3]]), float(m.group(2))) for m in MOVE.finditer(text)]
    xyz = np.array([path.points[0]] + [p for p, _ in moves])
    speeds = np.array([s for _, s in moves])
    expected = float((np.linalg.norm(np.diff(xyz, axis=0), axis=1) / speeds).sum())
    dwell = sum(float(d) for d in DELAY.findall(text))
    segments = sum(1 for kind, a, b in path.segments() if kind != TRAVEL and b > max(a, 1))
    assert dwell == pytest.approx(segments * (0.7 + 0.4))
    # (the first straight move leaves from the joint move's pose, written to 0.001 deg: within a millisecond)
    assert report.cycle.programmed_total_s == pytest.approx(expected + dwell, abs=1e-3)
    assert report.cycle.dwell_s == pytest.approx(dwell) and report.cycle.tool_changes == 0
    assert f"' {hours_minutes(expected + dwell)} at the programmed speeds without acceleration" in text
    assert f"' cycle time {hours_minutes(report.duration_s)} with acceleration and blending" in text


@pytest.mark.parametrize("sample", ["bearing-seat", "fpm-large"])
def test_the_report_the_verdict_and_every_header_state_one_cycle_time(sample_run, sample):
    out = sample_run(sample) / "out"
    page = html.unescape((out / "report.html").read_text())
    (shown,) = re.findall(r"cycle time</th><td>([^<]+)</td>", page)
    verdict = re.search(r"verification PASSED: [^\n]*", page).group(0)
    assert f"cycle time {shown}" in verdict
    headers = {}
    for f in sorted((out / "programs").iterdir()):
        text = f.read_text(errors="replace")
        headers[f.name] = re.findall(r"^[';] cycle time (.+?) with acceleration and blending", text, re.M)
    assert headers and all(v == [shown] for v in headers.values()), (shown, headers)
    if sample == "bearing-seat":  # three operator tool changes: counted and timed at the cell's 120 s each
        assert "with 3 tool changes of 2 min 00 s each (the cell's provisional time)" in verdict


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 40))
def test_a_long_program_profiled_in_sections_is_the_whole_profile(nachi, seed, size):
    """Cut where the TCP stands still (dwells, joint moves, the ends), the sections' seconds are the
    motion model's over the whole program (robot.trajectory.profile), and the sections cover every move
    once: a section starts where the one before ends, at a stop."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 400))
    xyz = np.cumsum(rng.normal(0.0, 3.0, (m, 3)), axis=0)
    q = np.cumsum(rng.normal(0.0, 0.5, (m, 6)), axis=0)
    pct = rng.random(m) < 0.05
    speed = np.where(pct, 30.0, rng.uniform(5.0, 80.0, m))
    zone = rng.choice([0.0, 0.5, 2.0], m)
    stop = rng.random(m) < 0.03
    level = rng.integers(0, 4, m)
    dwell = np.where(stop, 0.5, 0.0)
    lim = MotionLimits.of(nachi)
    whole = profile(xyz, q, speed, pct, zone, stop, lim, lim.accel_scale(level), dwell).seconds
    sections = stop_sections(stop, pct, size)
    assert sections[0][0] == 0 and sections[-1][1] == m - 1
    assert all(b == a2 for (_, b), (a2, _) in zip(sections, sections[1:]))
    still = stop | pct | np.append(pct[1:], False)
    assert all(still[b] for _, b in sections[:-1]) and all(b - a >= size for a, b in sections[:-1])
    on = rng.random(m) < 0.5
    args = (xyz, q, speed, pct, on, zone, stop, level, dwell, float(dwell.sum()), 0, 0.0)
    with patch.object(cycle_module, "SECTION_MOVES", size):
        cycle, seconds = program_cycle(nachi, *args)
    np.testing.assert_allclose(seconds, whole, rtol=1e-9, atol=1e-9)
    assert cycle.total_s == pytest.approx(float(whole.sum()) + float(dwell.sum()), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 9), min_size=1, max_size=8), st.data())
def test_stacked_pieces_slice_as_their_join(lengths, data):
    pieces = [np.arange(6 * n, dtype=float).reshape(n, 6) + 100 * k for k, n in enumerate(lengths)]
    whole = np.concatenate(pieces)
    a = data.draw(st.integers(0, len(whole) - 1))
    b = data.draw(st.integers(a + 1, len(whole)))
    stacked = cycle_module._Stacked(pieces)
    assert len(stacked) == len(whole) and np.array_equal(stacked[a:b], whole[a:b])


def test_the_headers_cycle_time_counted_in_sections_is_the_verifiers(nachi, monkeypatch):
    """Emitted and verified in sections of 8 moves or more (the long-program path), the programs' headers state
    the cycle time the verifier finds, and it is the one-section figure."""
    path = block_toolpath((40.0, 30.0, 4.0), 2.0, 5.0).transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], "base")
    motion = MotionSettings(prime_s=0.7, retract_s=0.4)
    _, whole, _ = program_texts(nachi, path, motion=motion)
    monkeypatch.setattr(cycle_module, "SECTION_MOVES", 8)
    texts, report, _ = program_texts(nachi, path, motion=motion)
    assert len(path) > 32 and report.duration_s == pytest.approx(whole.duration_s, rel=1e-9)
    assert report.cycle.programmed_total_s == pytest.approx(whole.cycle.programmed_total_s, rel=1e-12)
    ((_, text),) = texts.items()
    assert f"' cycle time {hours_minutes(report.duration_s)} with acceleration and blending" in text
