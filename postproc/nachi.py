"""NACHI AX/FD program writer: MOVEX motion, SETM/WAITI/DELAY signals, chunked programs.

Files are ``<program_prefix>-A.<NNN>``: plain ASCII, CRLF line endings, last line ``END``.
Cartesian targets are (x, y, z, Rz, Ry, Rx) in the robot base frame (mm, degrees,
R = Rz*Ry*Rx); joint targets are controller degrees. Long programs are split into numbered
chunks called in order by a short main program. Every program is parsed back and
re-simulated (postproc.verify) before anything is written: one that fails is never saved.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterator, Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from postproc.decimal_text import decimal_pieces, text_block
from postproc.motion import ToolUse, default_tools, emit_toolpath, plan_motion, precompensate_motion
from postproc.post import Post, comment_text, target_values, write_texts
from postproc.settings import CellSignals, MotionSettings, NachiSettings, VerifySettings
from postproc.spilled import SpilledTexts
from postproc.verify import verify
from robot.exceptions import InputError, NotVerifiedError, VerificationError
from robot.heap import release_free_memory
from robot.model import RobotModel
from robot.poses import invert
from robot.toolchange import ToolChange
from robot.trajectory import MotionLimits

CRLF = "\r\n"


class _Body:
    """A program's lines as blocks of CRLF-joined lines (a batch of moves is one block), so a long
    program is never held as one string per line: counted, appended to, and cut at any line. With
    spill (a folder), the blocks are kept on disk as they come (postproc.spilled), not in memory."""

    def __init__(self, spill: str | Path | None = None) -> None:
        self._blocks: list[str] | SpilledTexts = [] if spill is None else SpilledTexts(spill)
        self._ends: list[int] = []  # the line count after each block

    def __len__(self) -> int:
        return self._ends[-1] if self._ends else 0

    def append(self, line: str) -> None:
        """One line."""
        self.add(line, 1)

    def add(self, block: str, n: int) -> None:
        """n lines joined by CRLF (no CRLF at the end)."""
        if n > 0:
            if isinstance(self._blocks, list):
                self._blocks.append(block)
            else:
                self._blocks[len(self._ends)] = block  # (block k under key k)
            self._ends.append(len(self) + n)

    def text(self, a: int, b: int) -> str:
        """Lines a..b-1 joined by CRLF ("" when there are none)."""
        if b <= a:
            return ""
        first, last = bisect_right(self._ends, a), bisect_right(self._ends, b - 1)
        parts = [self._blocks[k] for k in range(first, last + 1)]
        start = self._ends[first - 1] if first > 0 else 0
        # a cut inside a block: only the blocks at the ends are split
        if first == last:
            if a > start or b < self._ends[last]:
                parts = [CRLF.join(parts[0].split(CRLF)[a - start : b - start])]
        else:
            if a > start:
                parts[0] = CRLF.join(parts[0].split(CRLF)[a - start :])
            if b < self._ends[last]:
                parts[-1] = CRLF.join(parts[-1].split(CRLF)[: b - self._ends[last - 1]])
        return CRLF.join(parts)

    def block(self, a: int, b: int) -> list[str]:
        """[lines a..b-1 joined by CRLF], or [] when there are none (to join with other lines)."""
        return [self.text(a, b)] if b > a else []

    def lines(self) -> list[str]:
        """Every line (for tests and small programs)."""
        return self.text(0, len(self)).split(CRLF) if len(self) else []


def program_name(prefix: str, number: int) -> str:
    """File name of program `number`: <prefix>-A.<NNN> (three digits, four from 1000)."""
    return f"{prefix}-A.{number:03d}"


class NachiPost(Post):
    """NACHI writer implementing the Post interface, with batch moves for long paths."""

    def __init__(
        self,
        model: RobotModel,
        settings: NachiSettings | None = None,
        verify_settings=None,
        spill: str | Path | None = None,
    ):
        """spill: a folder to keep the program's lines in on disk as they are written (a long job's)."""
        self.settings = settings or NachiSettings()
        super().__init__(self.settings.tool)
        self.joint_speed_pct = self.settings.joint_speed_pct
        self.accel_level = self.settings.accel
        self.model = model
        self._limits = MotionLimits.of(model)
        self.verify_settings = verify_settings
        self.name = "robohm"
        self._header: list[str] = []
        self._body = _Body(spill)
        self._base_inv = invert(model.base)
        self._finished = False

    # -- state ------------------------------------------------------------------------------
    def prog_start(self, name: str) -> None:
        self.name = name
        s = self.settings
        self._header = [f"' robohm program {comment_text(name)}", f"' robot {comment_text(self.model.name)}"]
        if s.job:
            self._header.append(f"' job {comment_text(s.job)}")
        self._header += [f"' {comment_text(line)}" for line in s.header]
        if s.date:
            self._header.append(f"' written {comment_text(s.date)}")

    def prog_finish(self) -> None:
        self._finished = True

    def tool_name(self, n: int) -> str:
        return f"tool H={n}"

    def set_do(self, n: int, value: int) -> None:
        self._body.append(f"SETM O{int(n)},{1 if value else 0}")

    def wait_di(self, n: int, value: int) -> None:
        self._body.append(f"{'WAITI' if value else 'WAITJ'} I{int(n)}")

    def pause(self, s: float) -> None:
        self._body.append(f"DELAY {float(s):.2f}")

    def comment(self, text: str) -> None:
        self._body.append(f"' {comment_text(text)}")

    def call_program(self, number: int) -> None:
        self._body.append(self._callp(int(number)))

    def instruction_count(self) -> int:
        return len(self._body)

    def _callp(self, number: int) -> str:
        return f"CALLP {number}" if self.settings.callp_style == "plain" else f"CALLP [{number:03d}]"

    # -- motion -----------------------------------------------------------------------------
    def _level(self, zone: np.ndarray) -> np.ndarray:
        """Accuracy level 1..8 per zone (mm); 0 marks an exact stop."""
        return self._limits.level(zone)

    def blend_zone(self, zone: np.ndarray) -> np.ndarray:
        """The zone (mm) of the accuracy level each requested zone is written as (0 for A=1P)."""
        return self._limits.blend_zone(zone)

    def _prefix(self, level: int, frame: str, interp: str) -> str:
        a = "1P" if level == 0 else str(level)
        sm = 0 if level == 0 else (level - 1) // 2
        return f"MOVEX A={a},AC={self.settings.accel},SM={sm},{frame},{interp},("

    def moves_j(self, joints: np.ndarray, zone: np.ndarray | None = None) -> None:
        """Batch of joint moves (N,6) deg at the joint speed percentage R=."""
        q = np.round(np.asarray(joints, dtype=float).reshape(-1, 6), 3) + 0.0
        lv = self._level(np.full(len(q), self.zone) if zone is None else zone)
        tail = f"),R={self.settings.joint_speed_pct:.1f},H={self.tool},MS"
        pre = {int(v): self._prefix(int(v), "M1J", "P") for v in np.unique(lv)}
        self._body.add(
            CRLF.join(
                pre[v] + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f" % tuple(r) + tail for v, r in zip(lv.tolist(), q.tolist())
            ),
            len(q),
        )

    def moves_l(self, poses: np.ndarray, speed: np.ndarray, zone: np.ndarray, branch: str | None = None) -> None:
        """Batch of linear moves: poses (N,4,4) world frame, speed (N,) mm/s, zone (N,) mm; the branch's
        CONF= code when settings.conf_codes has one."""
        v = target_values(self._base_inv, poses)
        lv = self._level(np.asarray(zone, dtype=float))
        conf = self.settings.conf_codes.get(branch) if branch else None
        suffix = f", CONF={conf}" if conf else ""
        sp = np.round(np.asarray(speed, dtype=float), 1)
        tail = f",H={self.tool},MS{suffix}"
        pieces = [decimal_pieces(v[:, k], 3, "," if k < 5 else "),S=") for k in range(6)]
        pieces.append(decimal_pieces(sp, 1, tail))
        if all(p is not None for p in pieces):  # the text of every value by table look-up (exact)
            levels = np.unique(lv)
            prefix = np.array([self._prefix(int(a), "M1X", "L") for a in levels], dtype=object)
            heads = prefix[np.searchsorted(levels, lv)]
            self._body.add(text_block([heads, *(x for p in pieces for x in p)], len(lv), CRLF), len(lv))
            return
        rows = np.column_stack([v, sp])
        # runs of one accuracy level are formatted by one %-operation over the whole run
        cuts = np.flatnonzero(np.diff(lv)) + 1
        for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(lv)]])):
            line = self._prefix(int(lv[a]), "M1X", "L") + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f),S=%.1f" + tail
            self._body.add(CRLF.join([line] * (b - a)) % tuple(rows[a:b].ravel().tolist()), int(b - a))

    def move_c(self, pose1, joints1, pose2, joints2) -> None:
        v = target_values(self._base_inv, np.stack([np.asarray(pose1), np.asarray(pose2)]))
        lv = int(self._level(np.array([self.zone]))[0])
        for interp, row in (("C1", v[0]), ("C2", v[1])):
            self._body.append(
                self._prefix(lv, "M1X", interp)
                + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f" % tuple(row)
                + f"),S={self.speed:.1f},H={self.tool},MS"
            )

    def add_header(self, line: str) -> None:
        """One more header line for every file (the main program and its chunks): the cycle time, once
        the program is emitted."""
        self.settings = replace(self.settings, header=(*self.settings.header, line))
        self._header.append(f"' {comment_text(line)}")

    # -- files ------------------------------------------------------------------------------
    def texts(self) -> dict[str, str]:
        """Program file name -> text (CRLF, ending in END): one file, or a main plus chunks.

        A long program is cut only at restart points (every output off, after a work segment), at
        most chunk_steps instructions apart where the points allow; each chunk after the first
        starts with an exact joint move to where the robot is, so any chunk can be restarted alone.
        The main program calls the chunks in order and lists the layers each one works."""
        return dict(self._texts())

    def spilled(self, folder: str | Path | None = None) -> SpilledTexts:
        """The texts() written to disk one at a time as they are made (postproc.spilled), in `folder`."""
        out = SpilledTexts(folder)
        for name, text in self._texts():
            out[name] = text
        return out

    def _texts(self) -> Iterator[tuple[str, str]]:
        """(file name, text) of the main program, then of each chunk in order (see texts)."""
        s = self.settings
        prefix = self.model.program_prefix
        body = self._body
        cuts = self._cuts()
        if not cuts:
            yield program_name(prefix, s.number), CRLF.join([*self._header, *body.block(0, len(body)), "END"]) + CRLF
            return
        bounds = [0, *[c[0] for c in cuts], len(body)]
        n_chunks = len(bounds) - 1
        if s.number + n_chunks > 9999:
            raise InputError(
                f"program {s.number} needs {n_chunks} chunk programs, beyond number 9999: "
                "lower the program number or raise chunk_steps"
            )
        calls, notes = [], []
        at = [p[0] for p in self.restart_points]  # in instruction order: each chunk's points by bisection
        for k in range(n_chunks):
            number = s.number + k + 1
            calls.append(self._callp(number))
            mine = self.restart_points[bisect_right(at, bounds[k]) : bisect_right(at, bounds[k + 1])]
            layers = [p[2] for p in mine]
            span = f"layers {min(layers)}..{max(layers)}" if layers else "no work segment"
            notes.append(f"' chunk {k + 1} (program {number}): {span}")
        main = self._header + [f"' main program: calls {n_chunks} chunks in order"] + notes + calls + ["END"]
        yield program_name(prefix, s.number), CRLF.join(main) + CRLF
        for k in range(n_chunks):
            number = s.number + k + 1
            head = [f"' robohm program {comment_text(self.name)}: chunk {k + 1} of {n_chunks}"]
            head += [f"' {comment_text(line)}" for line in s.header]
            if k > 0:  # restartable: first an exact joint move to the place the previous chunk ended
                _, joints, _, tool = cuts[k - 1]
                q = np.round(joints, 3) + 0.0
                head += [
                    "' start: where the previous chunk ended, every output off",
                    self._prefix(0, "M1J", "P")
                    + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f" % tuple(q.tolist())
                    + f"),R={s.joint_speed_pct:.1f},H={tool},MS",
                ]
            yield program_name(prefix, number), CRLF.join([*head, *body.block(bounds[k], bounds[k + 1]), "END"]) + CRLF

    def _cuts(self) -> list[tuple[int, np.ndarray, int, int]]:
        """The restart points the program is cut at (none when it fits in one chunk)."""
        steps, body = self.settings.chunk_steps, self._body
        points = [p for p in self.restart_points if 0 < p[0] < len(body)]
        at = [p[0] for p in points]  # in instruction order (non-decreasing): found by bisection
        cuts, start = [], 0
        while len(body) - start > steps:
            later = bisect_right(at, start)  # the first point after start
            if later == len(at):
                break  # no place to cut safely: the rest stays one (longer) chunk
            within = bisect_right(at, start + steps)  # one past the last point within chunk_steps of start
            cut = points[within - 1] if within > later else points[later]
            cuts.append(cut)
            start = cut[0]
        return cuts

    def save(self, folder: str | Path, planned=None) -> list[Path]:
        """Verify, then write the program files into folder; VerificationError if verification fails."""
        texts = self.texts()
        vs = self.verify_settings or VerifySettings(tools=tuple(sorted(self.tools)))
        self.report = verified(texts, self.model, self.name, planned, vs)
        return write_texts(texts, folder)


def program_texts(
    model: RobotModel,
    path,
    settings: NachiSettings | None = None,
    motion: MotionSettings | None = None,
    signals: CellSignals | None = None,
    verify_settings: VerifySettings | None = None,
    tools: dict[int, ToolUse] | None = None,
    change: ToolChange | None = None,
    spill: str | Path | None = None,
):
    """The verified NACHI program files of a Toolpath (frame "base": world coordinates).

    tools: the tool of each kind of work (default: the robot's own TCP as tool settings.tool, switched
    by the signals' outputs); change: how to change between them; spill: a folder to keep the texts
    in on disk while they are verified (postproc.spilled: a long job's), else they are held in memory.
    The motion is planned (postproc.motion.plan_motion), emitted (emit_toolpath) and the texts parsed
    back and re-simulated (verified). Returns ({file name: text} (a SpilledTexts with spill),
    VerifyReport, JointPath); raises VerificationError when the parsed-back program fails re-simulation.
    """
    settings = settings or NachiSettings()
    vs = verify_settings or VerifySettings(tools=(settings.tool,))
    tools = tools or default_tools(model, settings.tool, signals)
    motion = motion or MotionSettings()
    plan = plan_motion(model, path, motion, vs, tools, change)
    if motion.compensate_deflection:
        plan = precompensate_motion(model, plan)
        vs = replace(vs, compensated_deflection=True)
    release_free_memory(len(path))  # (a long path's: what planning freed, given back)
    post = NachiPost(model, settings, verify_settings, spill)
    cycle = emit_toolpath(post, path, plan, settings.job or "toolpath", motion, signals)
    for line in cycle.header_lines():
        post.add_header(line)
    texts, name, joints = post.texts() if spill is None else post.spilled(spill), post.name, plan.joints
    del post, plan, cycle  # the writer's body and the poses: not held while the texts are verified
    release_free_memory(len(path))
    return texts, verified(texts, model, name, path, vs), joints


def verified(texts: Mapping[str, str], model: RobotModel, name: str, planned=None, verify_settings=None):
    """Parse program texts back (as they will be written) and re-simulate them; the VerifyReport,
    or VerificationError naming the first failing step."""

    # each text read as verify comes to it, and its table let go once gathered
    report = verify(texts.items(), model, planned=planned, settings=verify_settings)
    raise_unless_passed(report, f"program {name}")
    return report


def raise_unless_passed(report, what: str) -> None:
    """VerificationError (a problem) or NotVerifiedError (lines not simulated) unless the report PASSED."""
    if report.problems:
        more = f" (and {len(report.problems) - 1} more)" if len(report.problems) > 1 else ""
        raise VerificationError(
            f"{what} failed verification, nothing written: {report.problems[0]}{more}", report.problems
        )
    if not report.ok:
        first = report.unverified[0] if report.unverified else "nothing was checked"
        more = f" (and {len(report.unverified) - 1} more)" if len(report.unverified) > 1 else ""
        raise NotVerifiedError(f"{what} could not be verified, nothing written: {first}{more}")


def write_program(
    model: RobotModel,
    path,
    folder: str | Path,
    number: int = 1,
    settings: NachiSettings | None = None,
    motion: MotionSettings | None = None,
    signals: CellSignals | None = None,
    verify_settings=None,
) -> list[Path]:
    """Write a Toolpath (frame "base") as verified NACHI program files into folder (see program_texts)."""
    settings = settings or NachiSettings(number=number)
    if settings.number != number:
        settings = replace(settings, number=number)
    texts, _, _ = program_texts(model, path, settings, motion, signals, verify_settings)
    return write_texts(texts, folder)
