"""One cycle time (issues 33, 36): the programs' headers, the G-code's, the verdict line and the report
state one figure, the motion model's, and beside it the programmed-speed figure, which is the
program's moves and dwells at their programmed speeds (computed here from the program text alone)."""

import html
import re

import numpy as np
import pytest

from postproc.nachi import program_texts
from postproc.settings import MotionSettings
from robot.poses import pose_matrix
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
