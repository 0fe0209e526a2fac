"""The program lines of path points, for the viewer's program pane: the MOVEX line that moves to each
point (found in the written NACHI files by its target) and the extruder G-code line that drives the
screw through it (the G-code's "; segment k: points a..b" comments, its steps' G4 times against the
motion model's arrival at each point)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

_MOVE = re.compile(r"^MOVEX [^(]*,M1X,L,\(([-0-9.]+),([-0-9.]+),([-0-9.]+),")
_SEGMENT = re.compile(r"^; segment (\d+): points (\d+)\.\.(\d+)")
#: How far (mm) a written target may lie from its path point (the targets are written to 0.001 mm).
MATCH_MM = 0.01
#: How many path points ahead a written move is looked for (points reached by joint moves have none).
LOOK_AHEAD = 8


def move_lines(programs: list[Path], points: np.ndarray) -> dict[int, tuple[str, int, str]]:
    """{path point: (program file, line number, line)} for the straight moves of NACHI files given in
    execution order (a main program, then its chunks), matched in order to the path's points (N,3) mm."""
    out: dict[int, tuple[str, int, str]] = {}
    pts = np.asarray(points, dtype=float).reshape(-1, 3).tolist()  # plain floats: one look-up per move
    p, n = 0, len(pts)
    for f in programs:
        for no, line in enumerate(f.read_text(encoding="ascii", errors="replace").splitlines(), start=1):
            if p >= n or not line.startswith("MOVEX") or (m := _MOVE.match(line)) is None:
                continue
            x, y, z = float(m.group(1)), float(m.group(2)), float(m.group(3))
            for j in range(p, min(p + LOOK_AHEAD, n)):
                a = pts[j]
                if abs(a[0] - x) < MATCH_MM and abs(a[1] - y) < MATCH_MM and abs(a[2] - z) < MATCH_MM:
                    out[j] = (f.name, no, line.strip())
                    p = j + 1
                    break
    return out


def gcode_lines(gcode: Path, arrivals: list[np.ndarray] | None = None) -> list[tuple[int, int, int, str]]:
    """(first point, last point, line number, line) rows of an extruder G-code file: for each deposit
    segment (its "; segment k: points a..b" comment) the screw command that runs while the robot moves
    to each stretch of its points. arrivals: per segment, the seconds from its enable edge at which the
    robot reaches each of its points a..b (the motion model); without them (or when the file's segments
    do not match), each segment's first command for all its points."""
    lines = gcode.read_text(encoding="utf-8", errors="replace").splitlines()
    out = []
    segments = [(k, m) for k, line in enumerate(lines) if (m := _SEGMENT.match(line))]
    timed = arrivals is not None and len(arrivals) == len(segments)
    for n, (k, m) in enumerate(segments):
        a, b = int(m.group(2)), int(m.group(3))
        end = segments[n + 1][0] if n + 1 < len(segments) else len(lines)
        steps = _steps(lines, k + 1, end)
        if not steps:
            continue
        if not timed or len(arrivals[n]) != b - a + 1:
            out.append((a, b, steps[0][1] + 1, steps[0][2]))
            continue
        t = np.asarray(arrivals[n], dtype=float)
        start = np.concatenate([[t[0]], t[:-1]])  # the robot moves to point j between these two times
        on = np.searchsorted([s[0] for s in steps], 0.5 * (start + t), side="right") - 1
        on = np.clip(on, 0, len(steps) - 1)
        cuts = np.flatnonzero(np.diff(on)) + 1
        for lo, hi in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(on)]])):
            _, no, text = steps[int(on[lo])]
            out.append((a + int(lo), a + int(hi) - 1, no + 1, text))
    return out


def _steps(lines: list[str], lo: int, hi: int) -> list[tuple[float, int, str]]:
    """(start s from the segment's enable edge, line index, line) of each screw command in lines lo..hi-1
    of robohm's extruder G-code: M3/M4/M5 held for the G4 P after them, or G1 E at F (E over F)."""
    steps, now = [], 0.0
    for j in range(lo, hi):
        line = lines[j]
        word = line.split(" ", 1)[0]
        if word in ("M3", "M4", "M5"):
            steps.append((now, j, line.strip()))
        elif word == "G4" and (m := re.match(r"G4 P(\d+)", line)):
            now += int(m.group(1)) / 1000.0
        elif word == "G1" and (m := re.match(r"G1 E(-?[0-9.]+) F([0-9.]+)", line)):
            steps.append((now, j, line.strip()))
            now += abs(float(m.group(1))) / max(float(m.group(2)) / 60.0, 1e-12)
    return steps
