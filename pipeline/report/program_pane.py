"""The program lines of path points, for the viewer's program pane: the MOVEX line that moves to each
point (found in the written NACHI files by its target) and the extruder G-code line that drives the
screw through it (the G-code's "; segment k: points a..b" comments, its steps' G4 times against the
motion model's arrival at each point)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: One match per line: a straight move's target "x,y,z", or "" for any other line.
_TARGETS = re.compile(r"^(?:MOVEX [^(\n]*,M1X,L,\(([-0-9.]+,[-0-9.]+,[-0-9.]+),)?.*$", re.M)
_SEGMENT = re.compile(r"^; segment (\d+): points (\d+)\.\.(\d+)")
#: How far (mm) a written target may lie from its path point (the targets are written to 0.001 mm).
MATCH_MM = 0.01
#: How many path points ahead a written move is looked for (points reached by joint moves have none).
LOOK_AHEAD = 8
#: The most program lines the viewer's page carries, evenly spaced over the moves beyond it (the pane
#: shows the nearest at or before the point).
MAX_PANE_LINES = 20_000


@dataclass(frozen=True)
class MoveLines:
    """The straight moves of a job's NACHI files matched to the path points they reach: row r is path
    point point[r] (increasing), reached by line line[r] (1-based) of files[file[r]]; the text of the
    rows the viewer's pane shows (at most MAX_PANE_LINES, evenly spaced) in pane_text."""

    files: tuple[str, ...]
    point: np.ndarray
    file: np.ndarray
    line: np.ndarray
    pane_text: dict[int, str]

    def __len__(self) -> int:
        return len(self.point)

    def pane(self) -> list[tuple[int, str, int, str]]:
        """(path point, program file, line number, line) of the rows the viewer's pane shows."""
        return [(int(self.point[r]), self.files[self.file[r]], int(self.line[r]), t) for r, t in self.pane_text.items()]

    def first_from(self, points: np.ndarray) -> list[tuple[str, int] | None]:
        """(program file, line number) of the first matched move at or after each of points (K,), None
        past the last."""
        at = np.searchsorted(self.point, np.asarray(points, dtype=np.int64))
        return [None if r >= len(self) else (self.files[self.file[r]], int(self.line[r])) for r in at.tolist()]


def move_lines(programs: list[Path], points: np.ndarray) -> MoveLines:
    """The straight moves of NACHI files given in execution order (a main program, then its chunks),
    matched in order to the path's points (N,3) mm: each MOVEX ...,M1X,L line to the first of the next
    LOOK_AHEAD points its target lies within MATCH_MM of (per axis)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    rows_file, rows_line, targets = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros((0, 3))]
    for k, f in enumerate(programs):  # one file at a time: a long program's text is not held whole
        found = _TARGETS.findall(_text(f))  # one per line: "x,y,z" of a straight move, else ""
        at = np.flatnonzero(np.fromiter(map(len, found), dtype=np.int64, count=len(found)))
        if len(at):
            targets.append(np.fromstring(",".join(filter(None, found)), sep=",").reshape(-1, 3))
        rows_line.append(at)
        rows_file.append(np.full(len(at), k))
    matched = _match_in_order(np.concatenate(targets), pts)
    good = np.flatnonzero(matched >= 0)
    file = np.concatenate(rows_file)[good]
    line = np.concatenate(rows_line)[good]  # 0-based
    shown = np.arange(len(good))
    if len(good) > MAX_PANE_LINES:
        shown = np.unique(np.linspace(0, len(good) - 1, MAX_PANE_LINES).astype(int))
    pane = {}
    for k in np.unique(file[shown]).tolist():  # the shown lines' text, read again file by file
        text = _text(programs[k])
        starts = np.concatenate(
            [[0], np.flatnonzero(np.frombuffer(text.encode("ascii", "replace"), np.uint8) == 10) + 1]
        )
        for r in shown[file[shown] == k].tolist():
            a = int(starts[line[r]])
            end = text.find("\n", a)
            pane[r] = text[a : end if end >= 0 else len(text)].strip()
    return MoveLines(tuple(f.name for f in programs), matched[good], file, line + 1, dict(sorted(pane.items())))


def _text(f: Path) -> str:
    return f.read_text(encoding="ascii", errors="replace")


def _match_in_order(xyz: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """For targets (M,3) mm in program order, the path point (of pts (N,3) mm) each reaches, or -1:
    the first of the LOOK_AHEAD points from the one after the last match that lies within MATCH_MM
    of it per axis. The same as asking target by target, in blocks: a run of targets that each reach
    the very next point is checked at once, and so is a run that reaches none of the points ahead."""
    m, n = len(xyz), len(pts)
    out = np.full(m, -1, dtype=np.int64)
    k = p = 0
    run, stuck = 16, 16  # block sizes, doubled while they hold
    while k < m and p < n:
        b = min(run, m - k, n - p)
        near = np.all(np.abs(xyz[k : k + b] - pts[p : p + b]) < MATCH_MM, axis=1)
        c = b if near.all() else int(np.argmin(near))  # targets that reach the next point in turn
        out[k : k + c] = np.arange(p, p + c)
        k, p = k + c, p + c
        if c == b:
            run = min(2 * run, 1 << 16)
            continue
        run = 16
        while k < m:  # target k does not reach point p: it and the next look over the points p.. ahead
            b = min(stuck, m - k)
            hit = np.all(np.abs(xyz[k : k + b, None, :] - pts[None, p : p + LOOK_AHEAD]) < MATCH_MM, axis=2)
            reach = hit.any(axis=1)
            if not reach.any():
                k, stuck = k + b, min(2 * stuck, 1 << 12)  # none of them reaches a point: unmatched
                continue
            first = int(np.argmax(reach))
            d = int(np.argmax(hit[first]))
            k += first
            out[k], p, k, stuck = p + d, p + d + 1, k + 1, 16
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
