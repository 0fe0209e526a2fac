"""A controller-neutral motion list (CSV): the second writer of the Post interface, and its reader.

One line per instruction, ASCII, LF, comma-separated (lengths mm, angles deg, speeds mm/s or %):

    move,J,j1,j2,j3,j4,j5,j6,speed_pct,%,zone_mm,tool      joint move (controller joints)
    move,L,x,y,z,rz,ry,rx,speed,mm/s,zone_mm,tool          linear move (robot base frame, R = Rz Ry Rx)
    move,C1|C2,x,y,z,rz,ry,rx,speed,mm/s,zone_mm,tool      circular move: via point, end point
    do,output,0|1      wait,input,0|1      pause,seconds      call,program      # comment      end

A negative zone is an exact stop. The reader gives the same MoveTable as the NACHI parser, so
postproc.verify re-simulates a motion list exactly as it does a NACHI program.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from postproc.motion import ToolUse, default_tools, emit_toolpath, plan_motion
from postproc.nachi_parse import (
    EVENT_CALL,
    EVENT_DELAY,
    EVENT_OUTPUT,
    EVENT_WAIT,
    FRAMES,
    INTERPS,
    MAX_IO,
    MAX_PROGRAM_BYTES,
    MoveTable,
)
from postproc.post import Post, comment_text, target_values
from postproc.settings import CellSignals, MotionSettings, VerifySettings
from postproc.verify import VerifyReport, verify
from robot.exceptions import InputError
from robot.jointpath import JointPath
from robot.model import RobotModel
from robot.poses import invert
from robot.toolchange import ToolChange

FILE_NAME = "motion.csv"
_INTERP = {"J": ("M1J", "P"), "L": ("M1X", "L"), "C1": ("M1X", "C1"), "C2": ("M1X", "C2")}


class MotionCsvPost(Post):
    """Writes a motion list: the moves, signals and dwells of a program, one per line."""

    def __init__(self, model: RobotModel, joint_speed_pct: float = 10.0, tool: int = 1, file_name: str = FILE_NAME):
        super().__init__(tool)
        if not 0 < joint_speed_pct <= 100:
            raise InputError(f"joint speed must be in (0, 100] %, got {joint_speed_pct!r}")
        self.model = model
        self.joint_speed_pct = float(joint_speed_pct)
        self.file_name = file_name
        self.name = "robohm"
        self._lines: list[str] = []
        self._header: list[str] = []
        self._base_inv = invert(model.base)

    def prog_start(self, name: str) -> None:
        self.name = name
        self._header = [f"# robohm motion list {comment_text(name)}", f"# robot {comment_text(self.model.name)}"]
        self._lines = []

    def add_header(self, line: str) -> None:
        """One more comment line in the list's head: the cycle time, once the program is emitted."""
        self._header.append(f"# {comment_text(line)}")

    def prog_finish(self) -> None:
        self._lines.append("end")

    def texts(self) -> dict[str, str]:
        return {self.file_name: "\n".join(self._header + self._lines) + "\n"}

    def _rows(self, interp: str, values: np.ndarray, speed: np.ndarray, unit: str, zone: np.ndarray) -> None:
        rows = np.column_stack([values, np.round(speed, 1), zone])
        line = f"move,{interp}," + ",".join(["%.3f"] * 6) + f",%.1f,{unit.replace('%', '%%')},%g,{self.tool}"
        self._lines.extend(line % tuple(r) for r in rows.tolist())

    def moves_j(self, joints: np.ndarray, zone: np.ndarray | None = None) -> None:
        q = np.round(np.asarray(joints, dtype=float).reshape(-1, 6), 3) + 0.0
        z = np.full(len(q), self.zone) if zone is None else np.asarray(zone, dtype=float)
        self._rows("J", q, np.full(len(q), self.joint_speed_pct), "%", z)

    def moves_l(self, poses: np.ndarray, speed: np.ndarray, zone: np.ndarray, branch: str | None = None) -> None:
        self._rows(
            "L",
            target_values(self._base_inv, poses),
            np.asarray(speed, dtype=float),
            "mm/s",
            np.asarray(zone, dtype=float),
        )

    def move_c(self, pose1, joints1, pose2, joints2) -> None:
        v = target_values(self._base_inv, np.stack([np.asarray(pose1), np.asarray(pose2)]))
        for interp, row in (("C1", v[:1]), ("C2", v[1:])):
            self._rows(interp, row, np.array([self.speed]), "mm/s", np.array([self.zone]))

    def set_do(self, n: int, value: int) -> None:
        self._lines.append(f"do,{int(n)},{1 if value else 0}")

    def wait_di(self, n: int, value: int) -> None:
        self._lines.append(f"wait,{int(n)},{1 if value else 0}")

    def pause(self, s: float) -> None:
        self._lines.append(f"pause,{float(s):.2f}")

    def comment(self, text: str) -> None:
        self._lines.append(f"# {comment_text(text)}")

    def call_program(self, number: int) -> None:
        self._lines.append(f"call,{int(number)}")

    def instruction_count(self) -> int:
        return len(self._lines)


def read_motion_csv(source: str | Path, name: str | None = None) -> MoveTable:
    """The moves of a motion list (a file path, or its text with a name) as a MoveTable.

    Fails closed as the NACHI reader does: a line it does not understand, a value out of range or
    a missing `end` is a problem of the table (the verdict is FAILED), never skipped."""
    if isinstance(source, Path) or "\n" not in str(source):
        path = Path(source)
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        if path.stat().st_size > MAX_PROGRAM_BYTES:
            raise InputError(f"{path}: larger than {MAX_PROGRAM_BYTES // 2**20} MB")
        try:
            text = path.read_bytes().decode("ascii")
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: not ASCII (byte {exc.start})") from None
        name = name or path.name
    else:
        text, name = str(source), name or FILE_NAME
    values, frame, interp, speed, pct, tool, lines, zone = [], [], [], [], [], [], [], []
    call_before, call_target, call_lines = [], [], []
    events = []  # (moves before, kind, port, value)
    problems: list[tuple[int, int, str]] = []
    ended = False
    for k, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if ended:
            problems.append((k, k, "text after end"))
            break
        why = _check_line(line.split(","))
        if why is not None:
            problems.append((k, k, f"{why}: {comment_text(line, 60)}"))
            continue
        f = line.split(",")
        if f[0] == "end":
            ended = True
        elif f[0] == "call":
            call_before.append(len(values))
            call_target.append(int(f[1]))
            call_lines.append(k)
            events.append((len(values), EVENT_CALL, int(f[1]), 1))
        elif f[0] in ("do", "wait"):
            events.append((len(values), EVENT_OUTPUT if f[0] == "do" else EVENT_WAIT, int(f[1]), int(f[2])))
        elif f[0] == "pause":
            events.append((len(values), EVENT_DELAY, 0, round(float(f[1]) * 1000.0)))
        elif f[0] == "move":
            fr, ip = _INTERP[f[1]]
            values.append([float(v) for v in f[2:8]])
            frame.append(FRAMES.index(fr))
            interp.append(INTERPS.index(ip))
            speed.append(float(f[8]))
            pct.append(f[9] == "%")
            zone.append(float(f[10]))
            tool.append(int(f[11]))
            lines.append(k)
    if not ended:
        problems.append((len(text.split("\n")), 0, "no end line: the list is cut short"))
    n = len(values)
    ev = np.asarray(events, dtype=np.int64).reshape(-1, 4)
    return MoveTable(  # by keyword: the table's fields are many, and the list fills some of them
        name=name,
        text=text,
        values=np.asarray(values, dtype=float).reshape(n, 6),
        frame=np.asarray(frame, dtype=np.int8),
        interp=np.asarray(interp, dtype=np.int8),
        speed=np.asarray(speed, dtype=float),
        pct=np.asarray(pct, dtype=bool),
        tool=np.asarray(tool, dtype=np.int64),
        variable=np.zeros(n, dtype=bool),
        call_before=np.asarray(call_before, dtype=np.int64),
        call_target=np.asarray(call_target, dtype=np.int64),
        problems=problems,
        unverified=[],
        move_lines=np.asarray(lines, dtype=np.int64),
        call_lines=np.asarray(call_lines, dtype=np.int64),
        event_before=ev[:, 0],
        event_kind=ev[:, 1].astype(np.int8),
        event_port=ev[:, 2],
        event_value=ev[:, 3],
        zone_mm=np.asarray(zone, dtype=float),
    )


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def _check_line(f: list[str]) -> str | None:
    """Why the fields of a line are not a valid instruction, or None."""
    if f[0] == "end" and len(f) == 1:
        return None
    if f[0] == "move":
        if len(f) != 12 or f[1] not in _INTERP:
            return "expected move,J|L|C1|C2, six values, speed, unit, zone, tool"
        if any(_number(v) is None for v in f[2:9] + f[10:11]):
            return "a value is not a finite number"
        if f[9] != ("%" if f[1] == "J" else "mm/s"):
            return f"the speed unit of a {f[1]} move is {'%' if f[1] == 'J' else 'mm/s'}"
        if f[1] == "J" and not 0 < float(f[8]) <= 100 or f[1] != "J" and not float(f[8]) > 0:
            return "the speed is out of range"
        if not f[11].isdigit() or not 1 <= int(f[11]) <= 999:
            return "the tool is not a number 1..999"
        return None
    if f[0] in ("do", "wait"):
        if len(f) != 3 or not f[1].isdigit() or not 1 <= int(f[1]) <= MAX_IO or f[2] not in ("0", "1"):
            return f"expected {f[0]},1..{MAX_IO},0|1"
        return None
    if f[0] == "call":
        return None if len(f) == 2 and f[1].isdigit() and int(f[1]) <= 9999 else "expected call,0..9999"
    if f[0] == "pause":
        v = _number(f[1]) if len(f) == 2 else None
        return None if v is not None and 0 <= v <= 600 else "expected pause,0..600 (seconds)"
    return "not an instruction of a motion list"


def motion_csv_texts(
    model: RobotModel,
    path,
    motion: MotionSettings | None = None,
    signals: CellSignals | None = None,
    verify_settings: VerifySettings | None = None,
    tool: int = 1,
    joint_speed_pct: float = 10.0,
    name: str = "toolpath",
    tools: dict[int, ToolUse] | None = None,
    change: ToolChange | None = None,
) -> tuple[dict[str, str], VerifyReport, JointPath]:
    """The verified motion list of a robot-frame Toolpath: planned and emitted as the NACHI
    program is (postproc.motion), read back and re-simulated. ({file: text}, VerifyReport, JointPath)."""
    vs = verify_settings or VerifySettings(tools=(tool,))
    plan = plan_motion(model, path, motion, vs, tools or default_tools(model, tool, signals), change)
    post = MotionCsvPost(model, joint_speed_pct, tool)
    for line in emit_toolpath(post, path, plan, name, motion, signals).header_lines():
        post.add_header(line)
    texts = post.texts()
    report = verify([read_motion_csv(t, n) for n, t in texts.items()], model, planned=path, settings=vs)
    return texts, report, plan.joints
