"""Parser for NACHI AX/FD program files (ours, and programs saved by real controllers).

Every line becomes one Instruction with its 1-based line number: understood kinds are
"move", "set_output", "wait_input", "delay", "call", "comment", "end"; anything else is
kept as kind "other" with its text, so nothing is dropped.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path

import numpy as np

from postproc.fd_instructions import unsimulated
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
            return line[:i].rstrip(), "'", line[i + 1 :].strip()
    return line, "", ""


# ---- the verifier's reading: every line understood and checked, or reported -----------------
#
# Controller facts the checks use (UNCERTAIN where nachi-format.md says so; kept as constants in
# one place): general-purpose I/O numbers 1..MAX_IO, DELAY up to MAX_DELAY_S, program numbers
# 0..9999, accuracy A=1..8, acceleration AC=0..3, smoothing SM=0..3.

MAX_IO = 2048
#: The accuracy level of an A= text: 1..8, 0 for an exact stop (A=1P .. A=8P).
_LEVELS = {**{str(k): k for k in range(1, 9)}, **{f"{k}P": 0 for k in range(1, 9)}}
#: How far from its end a program is read for its last line (its END) by the fast reading.
_TAIL_CHARS = 4096
MAX_DELAY_S = 600.0
#: Kinds of the signal and call events a MoveTable lists (MoveTable.events).
EVENT_OUTPUT, EVENT_WAIT, EVENT_CALL, EVENT_DELAY = 0, 1, 2, 3
FRAMES = ("M1X", "M1W", "M1J")
INTERPS = ("P", "L", "C1", "C2")

_NUM = r"-?(?:\d+(?:\.\d*)?|\.\d+)"  # plain decimals only: no exponent, nan or inf
_TAIL = r"(?:[ \t]+'[^\r\n]*)?[ \t]*\r?$"  # a trailing comment needs a blank before its quote
# the strict MOVEX form: its head (A=, AC=, SM=, frame, interpolation), then the values as one group
# (fast; each is then converted and checked: plain decimals only), S= or R=, H= and the tail
_HEAD_FORM = "A={},AC={},SM=[0-3],{},{}"
_HEAD_FIELDS = ("[1-8]P?", "[0-3]", "M1[XJ]", "(?:P|L|C1|C2)")
_STRICT_HEAD = _HEAD_FORM.format(*(f"({f})" for f in _HEAD_FIELDS))  # A=, AC=, frame, interpolation
_MOVE_REST = r",\((-?[0-9.]+(?:,-?[0-9.]+){5})\),([SR])=(-?[0-9.]+),H=(\d{1,4}),MS(?:,[ \t]*CONF=\d{4})?" + _TAIL
#: groups: A=, AC=, frame, interpolation, values, S|R, speed, H=
_STRICT_MOVE = re.compile(r"^[ \t]*MOVEX[ \t]+" + _STRICT_HEAD + _MOVE_REST, re.M)
#: the same lines, the head as one group: head, values, S|R, speed, H= (fewer strings for the whole-text pass)
_STRICT_MOVES = re.compile(r"^[ \t]*MOVEX[ \t]+(" + _HEAD_FORM.format(*_HEAD_FIELDS) + ")" + _MOVE_REST, re.M)
_HEAD_PARTS = re.compile(_STRICT_HEAD)
# signal lines in the one form real controller files show (one space, no blank around the comma):
# another spacing may be valid FD, but an output robohm cannot be sure of is not verified as one
_SETM_LINE = re.compile(r"^[ \t]*SETM O(\d{1,6}),(\d{1,6})" + _TAIL, re.M)
_SET_LINE = re.compile(r"^[ \t]*(SET|RESET) O(\d{1,6})" + _TAIL, re.M)
_WAIT_LINE = re.compile(r"^[ \t]*(WAITI|WAITJ) I(\d{1,6})" + _TAIL, re.M)
_DELAY_LINE = re.compile(rf"^[ \t]*DELAY ({_NUM})" + _TAIL, re.M)
#: The forms robohm checks of its signal and timing instructions, for the message of another spacing.
SIGNAL_FORMS = {
    "SETM": "SETM O<port>,<0|1>",
    "SET": "SET O<port>",
    "RESET": "RESET O<port>",
    "WAITI": "WAITI I<port>",
    "WAITJ": "WAITJ I<port>",
    "DELAY": "DELAY <seconds>",
}
_CALL_LINE = re.compile(r"^[ \t]*CALLP[ \t]+(?:(\d{1,5})|\[[ \t]*(\d{1,5})[ \t]*\])" + _TAIL, re.M)
_END_LINE = re.compile(r"^[ \t]*END" + _TAIL, re.M)
_NOT_A_MOVE = re.compile(r"\n(?!MOVEX)")  # a line break before a line that does not start with MOVEX
_NOTE_LINE = re.compile(r"^[ \t]*(?:'[^\r\n]*|REM(?:[ \t][^\r\n]*)?)?\r?$", re.M)  # blank, ' comment, REM
_ANY_MOVEX = re.compile(r"^[ \t]*MOVEX\b", re.I)
#: Controller syntax that is valid NACHI but that robohm does not model: such a line makes the
#: verdict "not verified" (program flow, variables, shifts, conveyor and force functions).
_ASSIGN = re.compile(r"^[ \t]*[A-Z]\w*[!%$]?[ \t]*=")
_LABEL = re.compile(r"^[ \t]*\*\w+")


@dataclass
class MoveTable:
    """A program's moves as arrays, in text order, and what its other lines say.

    values (M,6) (NaN where a target is not simulated), frame and interp codes (indices into
    FRAMES / INTERPS), speed (M,) with pct (M,) True for R= percent, tool (M,) the H= numbers,
    variable (M,) True for targets that are not simulated; the CALLP targets with the number
    of moves before each call; problems and unverified: (line, step, reason) of lines that are
    wrong, and of lines that are valid controller syntax robohm does not simulate.
    """

    name: str
    text: str  # "" where every line is found without it (the strict reading: other_lines, call_lines)
    values: np.ndarray
    frame: np.ndarray
    interp: np.ndarray
    speed: np.ndarray
    pct: np.ndarray
    tool: np.ndarray
    variable: np.ndarray
    call_before: np.ndarray
    call_target: np.ndarray
    problems: list[tuple[int, int, str]] = field(default_factory=list)
    unverified: list[tuple[int, int, str]] = field(default_factory=list)
    #: 1-based line of each move, for programs of other formats (NACHI programs: found on demand)
    move_lines: np.ndarray | None = None
    call_lines: np.ndarray | None = None
    #: the signals, calls and dwells in text order: moves before each (E,), kind (EVENT_OUTPUT, EVENT_WAIT,
    #: EVENT_CALL, EVENT_DELAY), output / input / program number (E,: 0 for a dwell) and value (E,: 1 on,
    #: 0 off; a dwell's milliseconds); None: calls only
    event_before: np.ndarray | None = None
    event_kind: np.ndarray | None = None
    event_port: np.ndarray | None = None
    event_value: np.ndarray | None = None
    #: how each move blends into the next (robot.trajectory): the accuracy level A= (M,) 1..8, 0 for
    #: an exact stop (A=kP), with AC= (M,) 0..3 (NACHI); or the zone in mm (M,), negative for an exact
    #: stop (the motion list); None: every move an exact stop
    accuracy: np.ndarray | None = None
    accel_level: np.ndarray | None = None
    zone_mm: np.ndarray | None = None
    #: of a program read by the strict reading: the 0-based line of every line that is not a move (K,)
    #: and which of them are blank or comments (K,), to find a move's line without reading the text again
    other_lines: np.ndarray | None = None
    other_notes: np.ndarray | None = None

    def release(self) -> None:
        """Let go of the moves' columns once a reader has copied them (postproc.verify gathers them), and
        of the text where a move's line is found without it: a long program's arrays, not held twice."""
        self.values = self.frame = self.interp = self.speed = self.pct = self.tool = self.variable = None
        self.accuracy = self.accel_level = self.zone_mm = None
        if self.other_lines is not None or self.move_lines is not None:
            self.text = ""

    def events(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(before, kind, port, value) of the program's signals and calls in text order (see the fields)."""
        if self.event_before is not None:
            return self.event_before, self.event_kind, self.event_port, self.event_value
        n = len(self.call_before)
        return self.call_before, np.full(n, EVENT_CALL, np.int8), self.call_target, np.ones(n, np.int64)

    def _line_of_offset(self, offset: int) -> tuple[int, int]:
        """(1-based line, program step) of the line holding character `offset`."""
        end = self.text.find("\n", offset)
        head = self.text[: end if end >= 0 else len(self.text)]
        lines = head.split("\n")
        steps = sum(1 for ln in lines if not _NOTE_LINE.match(ln))
        return len(lines), steps

    def line_step(self, move: int) -> tuple[int, int]:
        """(1-based line, program step) of move number `move` (computed on demand, for reports)."""
        if self.move_lines is not None:
            line = int(self.move_lines[move])
            return line, line
        if self.other_lines is not None:  # the lines before it: `move` moves and the others before it
            before = self.other_lines - np.arange(len(self.other_lines))  # moves before each other line
            j = int(np.searchsorted(before, move, side="right"))
            line = move + j + 1
            return line, line - int(np.count_nonzero(self.other_notes[:j]))
        for k, m in enumerate(re.finditer(r"^[ \t]*MOVEX\b", self.text, re.M | re.I)):
            if k == move:
                return self._line_of_offset(m.start())
        return 0, 0

    def call_line_step(self, call: int) -> tuple[int, int]:
        """(1-based line, program step) of CALLP number `call` (computed on demand, for reports)."""
        if self.call_lines is not None:
            line = int(self.call_lines[call])
            if self.other_lines is None:
                return line, line
            j = int(np.searchsorted(self.other_lines, line - 1))  # the call's place among the lines that are not moves
            return line, line - int(np.count_nonzero(self.other_notes[:j]))
        m = list(_CALL_LINE.finditer(self.text))[call]
        return self._line_of_offset(m.start())


def _line_count(text: str) -> int:
    return text.count("\n") + (1 if text and not text.endswith("\n") else 0)


def scan_moves(text: str, name: str = "<text>") -> MoveTable:
    """The verifier's reading of a program text: every line is a checked instruction, a
    comment, or an entry in `problems` / `unverified` (see MoveTable).

    A clean program of the shapes robohm writes is read by whole-text regex passes with the
    values converted and range-checked in bulk; anything else goes through the line-by-line
    reading (_scan_lines), which names each line. Both give the same table.
    """
    fast = _scan_fast(text, name)
    return fast if fast is not None else _scan_lines(text, name)


def _scan_fast(text: str, name: str) -> MoveTable | None:
    """The table of a program whose every line has a strict known shape and in-range values;
    None when any line needs the line-by-line reading.

    One regex pass over the text for the strict MOVEX lines (values captured); every other line
    (signals, dwells, calls, comments: few) is then checked on its own.
    """
    if text.count("\r") != text.count("\r\n"):
        return None
    moves = _STRICT_MOVES.findall(text)
    # every line that is not a MOVEX (and, from the count, no MOVEX of another shape or indented)
    others, n_lines = _other_lines(text)
    if len(moves) + len(others) != n_lines:
        return None  # a MOVEX line of another shape
    ends = 0
    # (moves before, kind, port, value): an event on line k, the j-th line that is not a move, follows k - j moves
    events, call_lines = [], []
    notes = np.zeros(len(others), dtype=bool)
    for j, (k, line) in enumerate(others):
        if _NOTE_LINE.match(line):
            notes[j] = True
            continue
        if m := _SETM_LINE.match(line):
            if not (1 <= int(m.group(1)) <= MAX_IO and m.group(2) in ("0", "1")):
                return None
            events.append((k - j, EVENT_OUTPUT, int(m.group(1)), int(m.group(2))))
        elif m := _SET_LINE.match(line):
            if not 1 <= int(m.group(2)) <= MAX_IO:
                return None
            events.append((k - j, EVENT_OUTPUT, int(m.group(2)), int(m.group(1).upper() == "SET")))
        elif m := _WAIT_LINE.match(line):
            if not 1 <= int(m.group(2)) <= MAX_IO:
                return None
            events.append((k - j, EVENT_WAIT, int(m.group(2)), int(m.group(1).upper() == "WAITI")))
        elif m := _DELAY_LINE.match(line):
            if not 0.0 <= float(m.group(1)) <= MAX_DELAY_S:
                return None
            events.append((k - j, EVENT_DELAY, 0, round(float(m.group(1)) * 1000.0)))
        elif m := _CALL_LINE.match(line):
            target = int(m.group(1) or m.group(2))
            if target > 9999:
                return None
            events.append((k - j, EVENT_CALL, target, 1))
            call_lines.append(k + 1)
        elif _END_LINE.match(line):
            ends += 1
        else:
            return None
    tail = text[-_TAIL_CHARS:].rstrip()  # the last line, without copying a long program's text
    if ends != 1 or ("\n" not in tail and len(text) > _TAIL_CHARS) or tail.rsplit("\n", 1)[-1].strip() != "END":
        return None
    m = len(moves)
    # one column at a time: zip(*moves) would unpack a million tuples as arguments (seconds per 1M moves)
    # the groups: the head (A=, AC=, frame, interpolation), values, S|R, speed, H=
    heads, vals, unit, sp, tool = ([list(map(itemgetter(k), moves)) for k in range(5)]) if m else [[]] * 5
    # a program has a few kinds of head: each is read once, and every move takes its kind's fields
    kinds = {h: k for k, h in enumerate(dict.fromkeys(heads))}  # in order of first appearance
    kind = np.fromiter(map(kinds.__getitem__, heads), dtype=np.int64, count=m)
    acc, ac, frame, interp = (np.array(c, dtype=np.int8).reshape(-1)[kind] for c in _head_fields(list(kinds)))
    try:  # "1.2.3" or "." match the pattern but are not numbers: such a program takes the line-by-line reading
        with warnings.catch_warnings():  # numpy < 2.3 warns (and stops short) where later ones raise
            warnings.simplefilter("error", DeprecationWarning)
            values = np.fromstring(",".join(vals), sep=",") if m else np.empty(0)
        speed = np.array(sp, dtype=float)
    except (ValueError, DeprecationWarning):
        return None
    if values.size != 6 * m:
        return None
    values = values.reshape(m, 6)
    pct = np.array(unit, dtype="<U1") == "R"
    if np.any(speed <= 0) or np.any(pct & (speed > 100.0)):
        return None
    ev = np.array(events, dtype=np.int64).reshape(-1, 4)
    before = ev[:, 0]
    ev = ev[:, 1:]
    calls = ev[:, 0] == EVENT_CALL
    # every line is found from other_lines and call_lines: the table does not hold the program's text
    return MoveTable(
        name=name,
        text="",
        values=values,
        frame=frame,
        interp=interp,
        speed=speed,
        pct=pct,
        tool=np.array(tool, dtype=np.int64),
        variable=np.zeros(m, dtype=bool),
        call_before=before[calls],
        call_target=ev[calls, 1],
        event_before=before,
        event_kind=ev[:, 0].astype(np.int8),
        event_port=ev[:, 1],
        event_value=ev[:, 2],
        accuracy=acc,
        accel_level=ac,
        call_lines=np.array(call_lines, dtype=np.int64),
        other_lines=np.array([k for k, _ in others], dtype=np.int64),
        other_notes=notes,
    )


def _other_lines(text: str) -> tuple[list[tuple[int, str]], int]:
    """(0-based line, its text) of every line of text that does not start with MOVEX, and the number of
    lines (nothing after a last newline is a line), found without splitting the text into its lines."""
    starts = [0] if text[:5] != "MOVEX" else []
    starts += [m.end() for m in _NOT_A_MOVE.finditer(text)]
    if starts and starts[-1] == len(text) and text.endswith("\n"):
        starts.pop()  # nothing after the last newline: not a line
    out, line, seen = [], 0, 0
    for a in starts:
        line += text.count("\n", seen, a)
        seen = a
        end = text.find("\n", a)
        out.append((line, text[a : end if end >= 0 else len(text)]))
    return out, text.count("\n") + (0 if text.endswith("\n") else 1)


def _head_fields(heads: list[str]) -> tuple[list[int], list[int], list[int], list[int]]:
    """Of strict MOVEX heads ("A=3,AC=0,SM=1,M1X,L"): the accuracy level (0 for an exact stop), AC=, the
    frame (its index in FRAMES) and the interpolation (its index in INTERPS)."""
    fields = [_HEAD_PARTS.fullmatch(h).groups() for h in heads]
    return (
        [_LEVELS[a] for a, _, _, _ in fields],
        [int(c) for _, c, _, _ in fields],
        [FRAMES.index(f) for _, _, f, _ in fields],
        [INTERPS.index(i) for _, _, _, i in fields],
    )


def _first_word(code: str) -> str:
    m = re.match(r"[ \t]*([A-Za-z]+)", code)
    return m.group(1) if m else ""


def _diagnose_move(code: str) -> tuple[str, str]:
    """Why a MOVEX line is not of the strict form: ("problem" | "unverified", reason)."""
    if not code.lstrip().startswith("MOVEX"):
        return "problem", f"'{_first_word(code)}' is not upper case (NACHI keywords are: MOVEX)"
    ins = Instruction(0, "other", code)
    try:
        understood = _parse_move(ins, code.lstrip()[6:])
    except ValueError:
        understood = False
    if ins.frame == "M1W":
        return "unverified", "target in a work frame (M1W): the frame's data lives in the controller"
    target = re.search(r",\(([^()]*)\)", code)
    if target:
        parts = [p.strip() for p in target.group(1).split(",")]
        if all(re.fullmatch(r"[A-Z]+\d+[!%]?", p) for p in parts):
            return "unverified", f"target is a variable ({', '.join(parts)}): its value lives in the controller"
        if len(parts) != 6:
            return "problem", f"the target has {len(parts)} values; a pose or joint target has 6"
        if not all(re.fullmatch(_NUM, p) for p in parts):
            return "problem", f"target ({target.group(1)[:60]}) must be six plain decimal numbers"
    elif ins.target_kind == "variable" and ins.values and re.fullmatch(r"P\d+", str(ins.values[0])):
        return "unverified", f"target is a pose variable ({ins.values[0]}): its value lives in the controller"
    if not understood:
        return "problem", "not a MOVEX of the form MOVEX A=..,AC=..,SM=..,M1X|M1J,P|L|C1|C2,(6 values),S=|R=..,H=..,MS"
    if ins.accuracy is None or not 1 <= ins.accuracy <= 8:
        return "problem", f"accuracy A={ins.accuracy} outside 1..8"
    if ins.accel is None or not 0 <= ins.accel <= 3:
        return "problem", f"acceleration AC={ins.accel} outside 0..3"
    if ins.smoothing is None or not 0 <= ins.smoothing <= 3:
        return "problem", f"smoothing SM={ins.smoothing} outside 0..3"
    if ins.speed is None:
        return "problem", "no speed (S= mm/s or R= %)"
    if not math.isfinite(ins.speed) or ins.speed <= 0:
        return "problem", f"speed {'S' if ins.speed_unit == 'mm/s' else 'R'}={ins.speed:g} must be above 0"
    if ins.tool is None or ins.tool < 0:
        return "problem", f"tool number H={ins.tool} is not a tool"
    if ins.extra:
        return (
            "unverified",
            f"MOVEX options robohm does not model: {', '.join(f'{k}={v}' for k, v in ins.extra.items())}",
        )
    return (
        "problem",
        "not a MOVEX of the form robohm checks (A, AC, SM, frame, interpolation, target, S=/R=, H=, MS in order)",
    )


def _scan_lines(text: str, name: str) -> MoveTable:
    """The line-by-line reading behind scan_moves: each line checked, each problem named."""
    problems: list[tuple[int, int, str]] = []
    unverified: list[tuple[int, int, str]] = []
    rows, frames, interps, speeds, pct, tools, variable = [], [], [], [], [], [], []
    levels, accels = [], []  # A= (0: exact stop) and AC= of each move
    call_before, call_target = [], []
    events = []  # (moves before, kind, port, value)
    step = 0
    ended = False
    lines = text.split("\n")
    if text.endswith("\n"):
        lines = lines[:-1]
    for no, raw in enumerate(lines, start=1):
        line = raw[:-1] if raw.endswith("\r") else raw
        if _NOTE_LINE.match(line):
            continue
        step += 1
        if "\r" in line:
            problems.append((no, step, "a bare CR inside the line (NACHI files end lines with CRLF)"))
            continue
        if ended:
            problems.append((no, step, "instruction after END"))
            continue
        if (m := _STRICT_MOVE.match(line)) and all(re.fullmatch(_NUM, v) for v in (*m.group(5).split(","), m.group(7))):
            g = m.groups()  # A=, AC=, frame, interpolation, values, S|R, speed, H=
            sp = float(g[6])
            rows.append([float(v) for v in g[4].split(",")])
            frames.append(FRAMES.index(g[2]))
            interps.append(INTERPS.index(g[3]))
            speeds.append(sp)
            pct.append(g[5] == "R")
            tools.append(int(g[7]))
            variable.append(False)
            levels.append(_LEVELS[g[0]])
            accels.append(int(g[1]))
            if sp <= 0 or (g[5] == "R" and sp > 100.0):
                problems.append(
                    (no, step, f"speed {g[5]}={g[6]} must be {'in 0..100 %' if g[5] == 'R' else 'above 0 mm/s'}")
                )
            continue
        if _ANY_MOVEX.match(line):
            kind, reason = _diagnose_move(line)
            (problems if kind == "problem" else unverified).append((no, step, reason))
            rows.append([np.nan] * 6)
            frames.append(0)
            interps.append(0)
            speeds.append(np.nan)
            pct.append(False)
            tools.append(-1)
            variable.append(True)
            levels.append(0)
            accels.append(0)
            continue
        if m := _SETM_LINE.match(line):
            port, value = int(m.group(1)), int(m.group(2))
            if not 1 <= port <= MAX_IO:
                problems.append((no, step, f"output O{port} outside the controller's O1..O{MAX_IO}"))
            if value not in (0, 1):
                problems.append((no, step, f"SETM O{port},{value}: the value of a digital output is 0 or 1"))
            events.append((len(rows), EVENT_OUTPUT, port, int(value != 0)))
            continue
        if m := _SET_LINE.match(line) or _WAIT_LINE.match(line):
            port = int(m.group(2))
            output = m.group(1).upper().endswith("SET")
            if not 1 <= port <= MAX_IO:
                kind = "output O" if output else "input I"
                problems.append((no, step, f"{kind}{port} outside the controller's 1..{MAX_IO}"))
            on = m.group(1).upper() in ("SET", "WAITI")
            events.append((len(rows), EVENT_OUTPUT if output else EVENT_WAIT, port, int(on)))
            continue
        if m := _DELAY_LINE.match(line):
            if not 0.0 <= float(m.group(1)) <= MAX_DELAY_S:
                problems.append((no, step, f"DELAY {m.group(1)} s outside 0..{MAX_DELAY_S:g} s"))
            else:
                events.append((len(rows), EVENT_DELAY, 0, round(float(m.group(1)) * 1000.0)))
            continue
        if m := _CALL_LINE.match(line):
            target = int(m.group(1) or m.group(2))
            if target > 9999:
                problems.append((no, step, f"CALLP {target}: program numbers are 0..9999"))
            call_before.append(len(rows))
            call_target.append(target)
            events.append((len(rows), EVENT_CALL, target, 1))
            continue
        if _END_LINE.match(line):
            ended = True
            continue
        word = _first_word(line)
        if word in SIGNAL_FORMS:
            problems.append(
                (
                    no,
                    step,
                    f"'{line.strip()[:60]}' is not of the form {SIGNAL_FORMS[word]} (one space, no blank "
                    "around a comma): robohm cannot be sure which output or input it drives",
                )
            )
            continue
        what = unsimulated(word)
        if what is None and (_ASSIGN.match(line) or _LABEL.match(line)):
            what = "a variable set" if _ASSIGN.match(line) else "a label (program flow)"
        if what is not None:
            unverified.append((no, step, f"'{line.strip()[:60]}' ({what}) is not simulated by robohm"))
            continue
        problems.append((no, step, f"'{line.strip()[:60]}' is not a NACHI instruction robohm knows"))
    if not ended:
        problems.append((len(lines), step, "no END line (a NACHI program ends with END)"))
    m = len(rows)
    ev = np.array(events, dtype=np.int64).reshape(-1, 4)
    return MoveTable(
        name=name,
        text=text,
        values=np.array(rows, dtype=float).reshape(m, 6),
        frame=np.array(frames, dtype=np.int8),
        interp=np.array(interps, dtype=np.int8),
        speed=np.array(speeds, dtype=float),
        pct=np.array(pct, dtype=bool),
        tool=np.array(tools, dtype=np.int64),
        variable=np.array(variable, dtype=bool),
        call_before=np.array(call_before, dtype=np.int64),
        call_target=np.array(call_target, dtype=np.int64),
        problems=problems,
        unverified=unverified,
        event_before=ev[:, 0],
        event_kind=ev[:, 1].astype(np.int8),
        event_port=ev[:, 2],
        event_value=ev[:, 3],
        accuracy=np.array(levels, dtype=np.int8),
        accel_level=np.array(accels, dtype=np.int8),
    )
