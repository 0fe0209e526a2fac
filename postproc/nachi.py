"""NACHI AX/FD program writer: MOVEX motion, SETM/WAITI/DELAY signals, chunked programs.

Files are ``<program_prefix>-A.<NNN>``: plain ASCII, CRLF line endings, last line ``END``.
Cartesian targets are (x, y, z, Rz, Ry, Rx) in the robot base frame (mm, degrees,
R = Rz*Ry*Rx); joint targets are controller degrees. Long programs are split into numbered
chunks called in order by a short main program. Every program is parsed back and
re-simulated (postproc.verify) before anything is written: one that fails is never saved.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from postproc.nachi_parse import scan_moves
from postproc.post import Post, comment_text
from postproc.verify import VerifySettings, verify
from robot.exceptions import InputError, NotVerifiedError, VerificationError
from robot.kinematics import BRANCHES, branch_of, solve_path
from robot.model import RobotModel
from robot.poses import invert, pose_vector, tool_frames
from slicing.toolpath import DEPOSIT, INK, MACHINE, TRAVEL

CRLF = "\r\n"


@dataclass(frozen=True)
class CellSignals:
    """Which controller I/O means what in this cell (per-cell settings, not hard-coded)."""

    extruder_enable: int = 11  # output: screw extruder runs while ON
    ink_enable: int = 12  # output: ink valve
    laser_enable: int = 13  # output: laser / spindle of the deposition head
    spindle_enable: int = 14  # output: machining spindle
    extruder_ready: int | None = None  # input the robot waits for before a deposit segment (None: no wait)


@dataclass(frozen=True)
class NachiSettings:
    """Writer settings. Zones map to accuracy levels A=1..8 by `accuracy_mm` (the largest
    zone each level allows); smoothing SM follows the level (SM = (A-1)//2)."""

    number: int = 1
    chunk_steps: int = 2000
    callp_style: str = "plain"  # "plain": CALLP 2, "bracket": CALLP [002]
    joint_speed_pct: float = 10.0  # R= of joint moves, percent of the maximum
    accel: int = 0  # AC=
    tool: int = 1  # H=
    accuracy_mm: tuple[float, ...] = (0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 25.0, 50.0)
    conf_codes: dict = field(default_factory=dict)  # branch label -> CONF=dddd (UNCERTAIN digits)
    job: str = ""
    date: str | None = None  # only when the user asks: outputs are byte-identical by default

    def __post_init__(self) -> None:
        if not 0 <= self.number <= 9999:
            raise InputError(f"program number must be 0..9999, got {self.number}")
        if self.chunk_steps < 10:
            raise InputError(f"chunk_steps must be at least 10, got {self.chunk_steps}")
        if self.callp_style not in ("plain", "bracket"):
            raise InputError(f"callp_style must be 'plain' or 'bracket', got {self.callp_style!r}")
        if not 0 < self.joint_speed_pct <= 100:
            raise InputError(f"joint_speed_pct must be in (0, 100], got {self.joint_speed_pct}")
        if len(self.accuracy_mm) != 8 or list(self.accuracy_mm) != sorted(self.accuracy_mm):
            raise InputError("accuracy_mm must be 8 increasing zone sizes in mm (levels A=1..8)")


def program_name(prefix: str, number: int) -> str:
    """File name of program `number`: <prefix>-A.<NNN> (three digits, four from 1000)."""
    return f"{prefix}-A.{number:03d}"


class NachiPost(Post):
    """NACHI writer implementing the Post interface, with batch moves for long paths."""

    def __init__(self, model: RobotModel, settings: NachiSettings | None = None, verify_settings=None):
        self.model = model
        self.settings = settings or NachiSettings()
        self.verify_settings = verify_settings
        self.name = "robohm"
        self._header: list[str] = []
        self._body: list[str] = []
        self._speed = 50.0
        self._zone = 1.0
        self._tool = self.settings.tool
        self._tools = {self.settings.tool}  # every H= the program uses (the cell's tools, until a cell model says)
        self._base_inv = invert(model.base)
        self._finished = False

    # -- state ------------------------------------------------------------------------------
    def prog_start(self, name: str) -> None:
        self.name = name
        s = self.settings
        self._header = [f"' robohm program {comment_text(name)}", f"' robot {comment_text(self.model.name)}"]
        if s.job:
            self._header.append(f"' job {comment_text(s.job)}")
        if s.date:
            self._header.append(f"' written {comment_text(s.date)}")

    def prog_finish(self) -> None:
        self._finished = True

    def set_speed(self, mm_s: float) -> None:
        if not (np.isfinite(mm_s) and mm_s > 0):
            raise InputError(f"speed must be a positive number of mm/s, got {mm_s!r}")
        self._speed = float(mm_s)

    def set_zone(self, mm: float) -> None:
        self._zone = float(mm)

    def set_tool(self, n: int) -> None:
        self._tool = int(n)
        self._tools.add(self._tool)

    def set_do(self, n: int, value: int) -> None:
        self._body.append(f"SETM O{int(n)},{1 if value else 0}")

    def wait_di(self, n: int, value: int) -> None:
        self._body.append(f"{'WAITI' if value else 'WAITJ'} I{int(n)}")

    def pause(self, s: float) -> None:
        self._body.append(f"DELAY {float(s):.2f}")

    def comment(self, text: str) -> None:
        self._body.append(f"' {comment_text(text)}")

    # -- motion -----------------------------------------------------------------------------
    def _level(self, zone: np.ndarray) -> np.ndarray:
        """Accuracy level 1..8 per zone (mm); 0 marks an exact stop."""
        lv = np.searchsorted(np.asarray(self.settings.accuracy_mm), zone, side="left") + 1
        return np.where(np.asarray(zone) < 0, 0, np.minimum(lv, 8))

    def _prefix(self, level: int, frame: str, interp: str) -> str:
        a = "1P" if level == 0 else str(level)
        sm = 0 if level == 0 else (level - 1) // 2
        return f"MOVEX A={a},AC={self.settings.accel},SM={sm},{frame},{interp},("

    def _pose_values(self, poses: np.ndarray) -> np.ndarray:
        base_poses = self._base_inv @ np.asarray(poses, dtype=float).reshape(-1, 4, 4)
        return np.round(pose_vector(base_poses), 3) + 0.0  # + 0.0 turns -0.0 into 0.0

    def move_j(self, pose: np.ndarray, joints: np.ndarray) -> None:
        self.moves_j(np.asarray(joints, dtype=float).reshape(1, 6), zone=np.array([self._zone]))

    def moves_j(self, joints: np.ndarray, zone: np.ndarray | None = None) -> None:
        """Batch of joint moves (N,6) deg at the joint speed percentage."""
        q = np.round(np.asarray(joints, dtype=float).reshape(-1, 6), 3) + 0.0
        lv = self._level(np.full(len(q), self._zone) if zone is None else zone)
        tail = f"),R={self.settings.joint_speed_pct:.1f},H={self._tool},MS"
        pre = {int(v): self._prefix(int(v), "M1J", "P") for v in np.unique(lv)}
        self._body.extend(pre[v] + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f" % tuple(r) + tail for v, r in zip(lv.tolist(), q.tolist()))

    def move_l(self, pose: np.ndarray, joints: np.ndarray) -> None:
        self.moves_l(np.asarray(pose).reshape(1, 4, 4), np.array([self._speed]), np.array([self._zone]),
                     branch=self._branch(joints))

    def moves_l(self, poses: np.ndarray, speed: np.ndarray, zone: np.ndarray, branch: str | None = None) -> None:
        """Batch of linear moves: poses (N,4,4) world frame, speed (N,) mm/s, zone (N,) mm."""
        v = self._pose_values(poses)
        lv = self._level(np.asarray(zone, dtype=float))
        conf = self.settings.conf_codes.get(branch) if branch else None
        suffix = f", CONF={conf}" if conf else ""
        sp = np.round(np.asarray(speed, dtype=float), 1)
        rows = np.column_stack([v, sp])
        # runs of one accuracy level are formatted by one %-operation over the whole run
        cuts = np.flatnonzero(np.diff(lv)) + 1
        for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(lv)]])):
            line = self._prefix(int(lv[a]), "M1X", "L") + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f),S=%.1f" + f",H={self._tool},MS{suffix}"
            self._body.extend(("\n".join([line] * (b - a)) % tuple(rows[a:b].ravel().tolist())).split("\n"))

    def move_c(self, pose1, joints1, pose2, joints2) -> None:
        v = self._pose_values(np.stack([np.asarray(pose1), np.asarray(pose2)]))
        lv = int(self._level(np.array([self._zone]))[0])
        for interp, row in (("C1", v[0]), ("C2", v[1])):
            self._body.append(self._prefix(lv, "M1X", interp) + "%.3f,%.3f,%.3f,%.3f,%.3f,%.3f" % tuple(row)
                              + f"),S={self._speed:.1f},H={self._tool},MS")

    def _branch(self, joints) -> str | None:
        if not self.settings.conf_codes:
            return None

        b = int(branch_of(self.model, np.asarray(joints, dtype=float).reshape(1, 6))[0])
        return BRANCHES[b] if b >= 0 else None

    # -- files ------------------------------------------------------------------------------
    def texts(self) -> dict[str, str]:
        """Program file name -> text (CRLF, ending in END): one file, or a main plus chunks."""
        s = self.settings
        prefix = self.model.program_prefix
        body = self._body
        # keep a C1/C2 pair in one chunk
        chunks, start = [], 0
        while start < len(body):
            stop = min(start + s.chunk_steps, len(body))
            if stop < len(body) and ",C1," in body[stop - 1]:
                stop += 1
            chunks.append(body[start:stop])
            start = stop
        if len(chunks) <= 1:
            return {program_name(prefix, s.number): CRLF.join(self._header + body + ["END"]) + CRLF}
        last = s.number + len(chunks)
        if last > 9999:
            raise InputError(f"program {s.number} needs {len(chunks)} chunk programs, beyond number 9999: "
                             "lower the program number or raise chunk_steps")
        out = {}
        calls = []
        for k, chunk in enumerate(chunks, start=1):
            number = s.number + k
            calls.append(f"CALLP {number}" if s.callp_style == "plain" else f"CALLP [{number:03d}]")
            head = [f"' robohm program {comment_text(self.name)}: chunk {k} of {len(chunks)}"]
            out[program_name(prefix, number)] = CRLF.join(head + chunk + ["END"]) + CRLF
        main = self._header + [f"' main program: calls {len(chunks)} chunks in order"] + calls + ["END"]
        return {program_name(prefix, s.number): CRLF.join(main) + CRLF, **out}

    def save(self, folder: str | Path, planned=None) -> list[Path]:
        """Verify, then write the program files into folder; VerificationError if verification fails."""
        texts = self.texts()
        vs = self.verify_settings or VerifySettings(tools=tuple(sorted(self._tools)))
        self.report = verified(texts, self.model, self.name, planned, vs)
        return write_texts(texts, folder)


@dataclass(frozen=True)
class MotionSettings:
    """How a Toolpath becomes motion: zones (mm), dwell times (s) and the tool's spin reference."""

    work_zone_mm: float = 1.0  # blending inside work segments
    travel_zone_mm: float = 10.0  # blending of travel moves
    prime_s: float = 0.5  # dwell after switching the tool on, before the first work move
    retract_s: float = 0.3  # dwell after switching it off
    x_ref: tuple[float, float, float] = (1.0, 0.0, 0.0)  # tool x is this, projected off the tool axis
    reorient_deg: float = 10.0  # travel moves turning the tool axis more than this are joint moves
    q_start: tuple[float, ...] | None = None  # joints (deg) the robot starts from: picks the IK branch


def program_texts(
    model: RobotModel,
    path,
    settings: NachiSettings | None = None,
    motion: MotionSettings | None = None,
    signals: CellSignals | None = None,
    verify_settings=None,
    tool_output: int | None = None,
    tool_kind: int | None = None,
):
    """The verified NACHI program files of a Toolpath (frame "base": world coordinates).

    Returns ({file name: text}, verification Report, JointPath). The first point is reached
    by a joint move, every other point by a linear move in one IK branch
    (robot.kinematics.solve_path). Each work segment is bracketed by its tool signal
    (by kind: deposit -> extruder_enable, ink -> ink_enable, machine -> spindle_enable; or
    `tool_output` for the segments of `tool_kind`, e.g. a laser for deposition) with prime/retract dwells, and ends in an exact stop. Raises
    VerificationError when the parsed-back program fails re-simulation against the path.
    """

    settings = settings or NachiSettings()
    motion = motion or MotionSettings()
    signals = signals or CellSignals()
    if getattr(path, "frame", None) != "base":
        raise InputError("the toolpath must be in the robot's world frame (frame 'base'); "
                         "place the part first (a Placement's T_base_part)")
    poses = tool_frames(path.points, path.axis, motion.x_ref)
    # travel moves that turn the tool axis are joint moves (a straight move could sweep the wrist
    # through a singularity); everything else moves straight
    turn = np.zeros(len(path), dtype=bool)
    if len(path) > 1:
        cosang = np.clip(np.einsum("ij,ij->i", path.axis[1:], path.axis[:-1]), -1.0, 1.0)
        turn[1:] = (np.degrees(np.arccos(cosang)) > motion.reorient_deg) & (path.kind[1:] == TRAVEL)
    # solve the branch on the lines the robot will really follow (long moves sampled like the verifier samples them)
    vs = verify_settings or VerifySettings(tools=(settings.tool,))
    jp = solve_path(model, poses, q_start=None if motion.q_start is None else np.asarray(motion.q_start),
                    max_step_deg=vs.max_step_deg, sample_mm=vs.sample_mm, sample_deg=vs.sample_deg, joint_moves=turn,
                    min_margin_deg=vs.margin_deg)
    post = NachiPost(model, settings, verify_settings)
    post.prog_start(settings.job or "toolpath")
    post.comment(f"{len(path)} points, IK branch {jp.label}, tool H={settings.tool}")
    post.set_tool(settings.tool)
    post.set_zone(motion.travel_zone_mm)
    post.moves_j(jp.q[:1], zone=np.array([-1.0]))
    output = {DEPOSIT: signals.extruder_enable, INK: signals.ink_enable, MACHINE: signals.spindle_enable}
    for kind, a, b in path.segments():
        a = max(a, 1)  # point 0 was the joint move
        if a >= b:
            continue
        if kind == TRAVEL:
            zone = np.full(b - a, motion.travel_zone_mm)
            zone[-1] = -1.0  # arrive exactly where the next segment starts
            # runs of straight and of joint (re-orienting) moves, in order
            t = turn[a:b]
            cuts = np.flatnonzero(np.diff(t.astype(int))) + 1
            for u, w in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [b - a]])):
                if t[u]:
                    post.moves_j(jp.q[a + u:a + w], zone=zone[u:w])
                else:
                    post.moves_l(poses[a + u:a + w], path.speed[a + u:a + w], zone[u:w], branch=jp.label)
            continue
        port = tool_output if tool_output is not None and kind == (tool_kind if tool_kind is not None else kind) else output[kind]
        if kind == DEPOSIT and signals.extruder_ready is not None:
            post.wait_di(signals.extruder_ready, 1)
        post.comment(f"work segment, points {a}..{b - 1}")
        post.set_do(port, 1)
        if motion.prime_s > 0:
            post.pause(motion.prime_s)
        zone = np.full(b - a, motion.work_zone_mm)
        zone[-1] = -1.0
        post.moves_l(poses[a:b], path.speed[a:b], zone, branch=jp.label)
        post.set_do(port, 0)
        if motion.retract_s > 0:
            post.pause(motion.retract_s)
    post.prog_finish()
    texts = post.texts()
    return texts, verified(texts, model, post.name, path, vs), jp


def verified(texts: dict[str, str], model: RobotModel, name: str, planned=None, verify_settings=None):
    """Parse program texts back (as they will be written) and re-simulate them; the Report,
    or VerificationError naming the first failing step."""

    report = verify([scan_moves(t, n) for n, t in texts.items()], model, planned=planned, settings=verify_settings)
    raise_unless_passed(report, f"program {name}")
    return report


def raise_unless_passed(report, what: str) -> None:
    """VerificationError (a problem) or NotVerifiedError (lines not simulated) unless the report PASSED."""
    if report.problems:
        more = f" (and {len(report.problems) - 1} more)" if len(report.problems) > 1 else ""
        raise VerificationError(f"{what} failed verification, nothing written: {report.problems[0]}{more}")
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


def write_texts(texts: dict[str, str], folder: str | Path) -> list[Path]:
    """Write program texts (ASCII, as given: CRLF) into folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for n, t in texts.items():
        p = folder / n
        p.write_bytes(t.encode("ascii"))
        paths.append(p)
    return paths
