"""Parser for NACHI AX/FD program files (ours, and programs saved by real controllers).

Every line becomes one Instruction with its 1-based line number: understood kinds are
"move", "set_output", "wait_input", "delay", "call", "comment", "end"; anything else is
kept as kind "other" with its text, so nothing is dropped.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robot.exceptions import InputError

MAX_PROGRAM_BYTES = 256 * 1024 * 1024

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_SETM = re.compile(r"^SETM\s+O(\d+)\s*,\s*(\d+)$", re.I)
_SET = re.compile(r"^(SET|RESET)\s+O(\d+)$", re.I)
_WAIT = re.compile(r"^(WAITI|WAITJ)\s+I(\d+)$", re.I)
_DELAY = re.compile(r"^DELAY\s+([0-9.]+)$", re.I)
_CALL = re.compile(r"^CALLP\s+\[?\s*(\d+)\s*\]?$", re.I)
_REM = re.compile(r'^REM\s+"?(.*?)"?$', re.I)


@dataclass(slots=True)
class Instruction:
    """One program line. For moves: interp ("P", "L", "C1", "C2"), frame ("M1X" base frame,
    "M1W" work frame, "M1J" joints), target_kind ("pose", "joints" or "variable"), values
    (six floats, or the variable text), speed (S= mm/s or R= percent) with speed_unit
    ("mm/s" or "%"), accuracy (1..8, exact stop flag), accel, smoothing, tool, conf."""

    line: int
    kind: str
    text: str
    step: int = 0
    interp: str | None = None
    frame: str | None = None
    target_kind: str | None = None
    values: tuple | None = None
    speed: float | None = None
    speed_unit: str | None = None
    accuracy: int | None = None
    exact: bool = False
    accel: int | None = None
    smoothing: int | None = None
    tool: int | None = None
    conf: str | None = None
    port: int | None = None
    value: int | None = None
    seconds: float | None = None
    target: int | None = None
    extra: dict = field(default_factory=dict)


@dataclass
class Program:
    """A parsed program: its instructions (one a line), its name and its text."""

    name: str
    instructions: list[Instruction]
    text: str = ""

    @property
    def moves(self) -> list[Instruction]:
        return [i for i in self.instructions if i.kind == "move"]


def _split_args(text: str) -> list[str]:
    """Split MOVEX arguments on commas outside parentheses."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur).strip())
    return out


def _parse_move(ins: Instruction, body: str) -> bool:
    """Fill a MOVEX instruction; False when the line is not a form we understand."""
    args = _split_args(body)
    for arg in args:
        key, eq, val = arg.partition("=")
        key_u = key.strip().upper()
        if eq:
            val = val.strip()
            if key_u == "A":
                ins.exact = val.upper().endswith("P")
                ins.accuracy = int(val.rstrip("Pp"))
            elif key_u == "AC":
                ins.accel = int(val)
            elif key_u == "SM":
                ins.smoothing = int(val)
            elif key_u == "S":
                ins.speed, ins.speed_unit = float(val), "mm/s"
            elif key_u == "R":
                ins.speed, ins.speed_unit = float(val), "%"
            elif key_u == "H":
                ins.tool = int(val)
            elif key_u == "CONF":
                ins.conf = val
            else:
                ins.extra[key.strip()] = val
        elif key_u in ("M1X", "M1W", "M1J"):
            ins.frame = key_u
        elif key_u in ("P", "L", "C1", "C2"):
            ins.interp = key_u
        elif key_u == "MS" or key_u == "":
            continue
        elif arg.startswith("(") and arg.endswith(")"):
            parts = [p.strip() for p in arg[1:-1].split(",")]
            if len(parts) == 6 and all(_NUMBER.match(p) for p in parts):
                ins.values = tuple(float(p) for p in parts)
                ins.target_kind = "joints" if ins.frame == "M1J" else "pose"
            else:
                ins.values = tuple(parts)
                ins.target_kind = "variable"
        elif re.match(r"^P\d+$", key_u) or re.match(r"^[A-Z]\w*$", key_u):
            ins.values = (arg.strip(),)
            ins.target_kind = "variable"
        else:
            return False
    return ins.frame is not None and ins.interp is not None and ins.target_kind is not None


def read_program_text(path: str | Path) -> str:
    """A program file's text; InputError for a missing, oversized or non-ASCII file (naming the line)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size > MAX_PROGRAM_BYTES:
        raise InputError(f"{path}: larger than {MAX_PROGRAM_BYTES // 2**20} MB")
    raw = path.read_bytes()
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise InputError(f"{path}, line {line}: not ASCII (NACHI programs are plain ASCII)") from None


def parse_program(source: str | Path, name: str | None = None) -> Program:
    """Parse a NACHI program from a file path or from its text."""
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and Path(source).is_file()):
        text = read_program_text(source)
        name = name or Path(source).name
    else:
        text = str(source)
        name = name or "<text>"
    instructions = []
    step = 0
    for no, raw_line in enumerate(text.splitlines(), start=1):
        line = raw_line.strip()
        ins = Instruction(no, "other", line)
        if not line:
            ins.kind = "blank"
        elif line.startswith("'"):
            ins.kind, ins.extra["comment"] = "comment", line[1:].strip()
        elif m := _REM.match(line):
            ins.kind, ins.extra["comment"] = "comment", m.group(1)
        else:
            code, _, trailing = _strip_trailing_comment(line)
            if trailing:
                ins.extra["comment"] = trailing
            up = code.upper()
            try:
                if up.startswith("MOVEX "):
                    ins.kind = "move" if _parse_move(ins, code[6:]) else "other"
                elif m := _SETM.match(code):
                    ins.kind, ins.port, ins.value = "set_output", int(m.group(1)), int(m.group(2))
                elif m := _SET.match(code):
                    ins.kind, ins.port, ins.value = "set_output", int(m.group(2)), int(m.group(1).upper() == "SET")
                elif m := _WAIT.match(code):
                    ins.kind, ins.port, ins.value = "wait_input", int(m.group(2)), int(m.group(1).upper() == "WAITI")
                elif m := _DELAY.match(code):
                    ins.kind, ins.seconds = "delay", float(m.group(1))
                elif m := _CALL.match(code):
                    ins.kind, ins.target = "call", int(m.group(1))
                elif up == "END":
                    ins.kind = "end"
            except ValueError:
                ins.kind = "other"  # a form we do not know: kept verbatim
            if ins.kind != "move":
                ins.interp = ins.frame = ins.target_kind = ins.values = None
        if ins.kind not in ("comment", "blank"):
            step += 1
            ins.step = step
        instructions.append(ins)
    return Program(name, instructions, text)


def _strip_trailing_comment(line: str) -> tuple[str, str, str]:
    """Split 'code ' comment' outside quotes."""
    in_quote = False
    for i, ch in enumerate(line):
        if ch == '"':
            in_quote = not in_quote
        elif ch == "'" and not in_quote:
            return line[:i].rstrip(), "'", line[i + 1:].strip()
    return line, "", ""


# ---- fast move table for verification -------------------------------------------------------

_FAST_MOVE = re.compile(
    r"^[ \t]*MOVEX[ \t]+A=\d+P?,AC=\d+,SM=\d+,(?:[A-Za-z0-9]+=[^,\r\n]*,)*(M1[XWJ]),(P|L|C1|C2),"
    r"\(([^)\r\n]*)\),([SR])=([0-9.]+),H=\d+,MS(?:,[ \t]*CONF=\d+)?[ \t]*(?:'[^\r\n]*)?\r?$",
    re.M,
)
_ANY_MOVE = re.compile(r"^[ \t]*MOVEX\b[^\r\n]*", re.M | re.I)
_ANY_CALL = re.compile(r"^[ \t]*CALLP[ \t]+\[?[ \t]*(\d+)[ \t]*\]?[ \t]*\r?$", re.M | re.I)
FRAMES = ("M1X", "M1W", "M1J")
INTERPS = ("P", "L", "C1", "C2")


@dataclass
class MoveTable:
    """A program's moves as arrays, in text order: values (M,6) (NaN for variable targets),
    frame and interp codes (indices into FRAMES / INTERPS), speed (M,) with pct (M,) True for
    R= percent, variable (M,), and the program's CALLP targets with the number of moves
    before each call."""

    name: str
    text: str
    values: np.ndarray
    frame: np.ndarray
    interp: np.ndarray
    speed: np.ndarray
    pct: np.ndarray
    variable: np.ndarray
    call_before: np.ndarray
    call_target: np.ndarray

    def _offset(self, move: int) -> int:
        for k, m in enumerate(_ANY_MOVE.finditer(self.text)):
            if k == move:
                return m.start()
        return len(self.text)

    def line_step(self, move: int) -> tuple[int, int]:
        """(1-based line, program step) of move number `move` (computed on demand, for reports)."""
        end = self.text.find("\n", self._offset(move))
        prog = parse_program(self.text[: end if end >= 0 else len(self.text)], name=self.name)
        last = prog.instructions[-1] if prog.instructions else None
        return (last.line, last.step) if last else (0, 0)

    def call_line_step(self, call: int) -> tuple[int, int]:
        m = list(_ANY_CALL.finditer(self.text))[call]
        end = self.text.find("\n", m.start())
        prog = parse_program(self.text[: end if end >= 0 else len(self.text)], name=self.name)
        last = prog.instructions[-1]
        return last.line, last.step


def scan_moves(text: str, name: str = "<text>") -> MoveTable:
    """The move table of a program text: one regex pass, numbers converted in bulk.

    MOVEX lines the fast pattern does not cover go through parse_program's general move
    parser, so the table always holds every MOVEX line, in order.
    """
    fast = _FAST_MOVE.findall(text)
    total = len(_ANY_MOVE.findall(text)) if len(fast) != text.count("MOVEX") else len(fast)
    if len(fast) == total:
        cols = list(zip(*fast)) if fast else [()] * 5
        rows = cols[2]
        frame_code = {f: k for k, f in enumerate(FRAMES)}
        interp_code = {f: k for k, f in enumerate(INTERPS)}
        frames = [frame_code[f] for f in cols[0]]
        interps = [interp_code[f] for f in cols[1]]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            speeds = np.fromstring(",".join(cols[4]), sep=",") if fast else np.empty(0)
        pct = np.array(cols[3], dtype="<U1") == "R"
    else:  # some MOVEX lines in other shapes (variables without parentheses, odd spacing)
        rows, frames, interps, speeds, pct = [], [], [], [], []
        for m in _ANY_MOVE.finditer(text):
            line = m.group(0).strip()
            f = _FAST_MOVE.match(line)
            if f:
                rows.append(f.group(3))
                frames.append(FRAMES.index(f.group(1)))
                interps.append(INTERPS.index(f.group(2)))
                speeds.append(f.group(5))
                pct.append(f.group(4) == "R")
                continue
            ins = Instruction(0, "other", line)
            if not _parse_move(ins, line[6:]):
                rows.append("x,x,x,x,x,x")  # not understood: kept as an unverifiable (variable) target
                frames.append(0)
                interps.append(0)
                speeds.append("nan")
                pct.append(False)
                continue
            rows.append(",".join(str(v) for v in ins.values) if ins.target_kind != "variable" else "x,x,x,x,x,x")
            frames.append(FRAMES.index(ins.frame))
            interps.append(INTERPS.index(ins.interp))
            speeds.append(str(ins.speed if ins.speed is not None else "nan"))
            pct.append(ins.speed_unit == "%")
    m = len(rows)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # fromstring warns when text stops parsing early
        flat = np.fromstring(",".join(rows), sep=",") if m else np.empty(0)
    if flat.size == 6 * m:
        values = flat.reshape(m, 6)
        variable = np.zeros(m, dtype=bool)
    else:  # some targets are variables: convert row by row
        values = np.full((m, 6), np.nan)
        variable = np.zeros(m, dtype=bool)
        for k, r in enumerate(rows):
            parts = r.split(",")
            if len(parts) == 6 and all(_NUMBER.match(p.strip()) for p in parts):
                values[k] = [float(p) for p in parts]
            else:
                variable[k] = True
    calls = list(_ANY_CALL.finditer(text))
    frame_arr = np.asarray(frames, dtype=np.int8)
    return MoveTable(
        name=name, text=text, values=values, frame=frame_arr,
        interp=np.asarray(interps, dtype=np.int8),
        speed=np.asarray(speeds, dtype=float).reshape(m) if m else np.empty(0),
        pct=np.asarray(pct, dtype=bool),
        variable=variable | (frame_arr == 1),  # M1W: the work frame is not known here
        call_before=np.array([len(_ANY_MOVE.findall(text, 0, c.start())) for c in calls], dtype=np.int64),
        call_target=np.array([int(c.group(1)) for c in calls], dtype=np.int64),
    )
