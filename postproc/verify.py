"""Verification of NACHI programs by parsing them back and re-simulating every motion.

Moves are followed in execution order (a main program's CALLP chunks expanded). Joint
targets go through FK, Cartesian targets through IK in the posture the program implies: a
run of linear moves keeps the posture (IK branch) the robot had when the run began, as the
controller does. Checked: reachable; inside the joint limits by a margin; no branch flip
inside a run (a joint turning more than max_step_deg between neighbouring samples); linear
moves sampled every sample_mm / sample_deg stay reachable; joint speeds for the commanded
TCP speed within the model's limits; and, if given, the TCP targets match the planned path.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from postproc.nachi_parse import FRAMES, INTERPS, MoveTable, Program, read_program_text, scan_moves
from robot.exceptions import InputError
from robot.kinematics import BRANCHES, branch_of, fk, ik
from robot.model import RobotModel
from robot.poses import interpolate_poses, pose_matrix, pose_vector


@dataclass(frozen=True)
class VerifySettings:
    """Verification limits: degrees, mm, and the allowed fraction of each joint's max speed."""

    margin_deg: float = 0.5
    max_step_deg: float = 30.0
    sample_mm: float = 10.0
    sample_deg: float = 5.0
    # joint targets are printed to 0.001 deg: at this arm's 2.4 m reach that alone moves the TCP
    # by up to ~0.04 mm; Cartesian targets are printed to 0.001 mm
    path_tolerance_mm: float = 0.05
    speed_fraction: float = 1.0


@dataclass(frozen=True)
class Problem:
    """A verification failure at one program step."""

    program: str
    line: int
    step: int
    reason: str

    def __str__(self) -> str:
        return f"{self.program} step {self.step} (line {self.line}): {self.reason}"


@dataclass
class Report:
    """Verification result: ok, problems (first failures per kind), warnings and figures."""

    ok: bool
    problems: list[Problem] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    moves: int = 0
    duration_s: float = 0.0
    min_margin_deg: float = float("nan")
    max_speed_ratio: float = 0.0
    path_error_mm: float | None = None
    branches: list[str] = field(default_factory=list)

    def summary(self) -> str:
        head = "PASSED" if self.ok else f"FAILED ({len(self.problems)} problem{'s' * (len(self.problems) != 1)})"
        lines = [f"verification {head}: {self.moves} moves, about {self.duration_s / 60:.1f} min, "
                 f"smallest joint-limit margin {self.min_margin_deg:.2f} deg, "
                 f"highest joint speed {100 * self.max_speed_ratio:.0f}% of its limit"
                 + (f", TCP within {self.path_error_mm:.4f} mm of the plan" if self.path_error_mm is not None else "")]
        lines += [f"  problem: {p}" for p in self.problems[:20]]
        if len(self.problems) > 20:
            lines.append(f"  ... and {len(self.problems) - 20} more")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


_NUMBER_IN_NAME = re.compile(r"-A\.(\d{3,4})$")


def _table(p) -> MoveTable:
    if isinstance(p, MoveTable):
        return p
    if isinstance(p, Program):
        return scan_moves(p.text, p.name)
    return scan_moves(read_program_text(p), Path(p).name)


def _number(name: str) -> int | None:
    m = _NUMBER_IN_NAME.search(name)
    return int(m.group(1)) if m else None


def _sequence(tables: list[MoveTable], problems: list[Problem]) -> list[tuple[int, np.ndarray]]:
    """(table index, move indices) runs in execution order: from each program nobody calls,
    its CALLP targets expanded in place (depth-limited)."""
    by_number = {_number(t.name): k for k, t in enumerate(tables) if _number(t.name) is not None}
    called = {int(c) for t in tables for c in t.call_target}
    roots = [k for k, t in enumerate(tables) if _number(t.name) not in called]
    out: list[tuple[int, np.ndarray]] = []

    def walk(k: int, depth: int) -> None:
        t = tables[k]
        if depth > 8:
            problems.append(Problem(t.name, 0, 0, "CALLP nesting deeper than 8: a call cycle?"))
            return
        start = 0
        for c, (cut, target) in enumerate(zip(t.call_before.tolist(), t.call_target.tolist())):
            out.append((k, np.arange(start, cut)))
            start = cut
            if target in by_number:
                walk(by_number[target], depth + 1)
            else:
                line, step = t.call_line_step(c)
                problems.append(Problem(t.name, line, step, f"calls program {target}, which was not given"))
        out.append((k, np.arange(start, len(t.values))))

    for k in roots:
        walk(k, 0)
    return out


def verify(programs, model: RobotModel, planned=None, settings: VerifySettings | None = None) -> Report:
    """Re-simulate NACHI programs (paths, parsed Programs or MoveTables) on `model`; see the module doc."""
    s = settings or VerifySettings()
    tables = [_table(p) for p in programs]
    if not tables:
        raise InputError("verify: no programs given")
    problems: list[Problem] = []
    warnings: list[str] = []
    # ---- moves in execution order ----------------------------------------------------------
    runs = [(k, idx) for k, idx in _sequence(tables, problems) if len(idx)]
    owner = np.concatenate([np.full(len(idx), k) for k, idx in runs]) if runs else np.empty(0, int)
    where_move = np.concatenate([idx for _, idx in runs]) if runs else np.empty(0, int)

    def gather(attr: str) -> np.ndarray:
        return np.concatenate([getattr(tables[k], attr)[idx] for k, idx in runs])

    report = Report(ok=False, moves=int(len(owner)))
    if not runs:
        report.problems = problems
        report.warnings = ["no moves in the program"]
        report.ok = not problems
        return report
    values = gather("values")
    is_joint = gather("frame") == FRAMES.index("M1J")
    is_var = gather("variable")
    interp = np.asarray(INTERPS, dtype=object)[gather("interp")]
    speed = gather("speed")
    pct = gather("pct")
    n = len(values)
    if is_var.any():
        warnings.append(f"{int(is_var.sum())} moves target variables or a work frame: not simulated")

    def problem(i: int, reason: str) -> None:
        t = tables[int(owner[i])]
        line, step = t.line_step(int(where_move[i]))
        problems.append(Problem(t.name, line, step, reason))

    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    q = np.full((n, 6), np.nan)
    tcp = np.empty((n, 4, 4))
    tcp[is_var] = np.nan
    jidx = np.flatnonzero(is_joint & ~is_var)
    if jidx.size:
        q[jidx] = values[jidx]
        tcp[jidx] = fk(model, values[jidx])
    cidx = np.flatnonzero(~is_joint & ~is_var)
    if cidx.size:
        targets = pose_matrix(values[cidx])
        tcp[cidx] = targets if np.array_equal(model.base, np.eye(4)) else model.base @ targets

    # ---- runs: consecutive Cartesian moves share the posture they started in --------------
    cart = ~is_joint & ~is_var
    starts = np.flatnonzero(cart & ~np.concatenate([[False], cart[:-1]]))
    ends = np.flatnonzero(cart & ~np.concatenate([cart[1:], [False]])) + 1
    branches_used = set()
    for a, b in zip(starts, ends):
        prev = q[a - 1] if a > 0 and np.isfinite(q[a - 1]).all() else None
        qrun, fail = _solve_run(model, tcp[a - 1] if prev is not None else None, prev, tcp[a:b], interp[a:b], s)
        if fail is not None:
            i, reason = fail
            problem(a + i, reason)
            continue
        q[a:b] = qrun[0]
        branches_used.add(qrun[1])
    report.branches = sorted(branches_used)

    # ---- limits with margin ------------------------------------------------------------------
    ok_q = np.isfinite(q).all(axis=1)
    margin = np.minimum(q - lo, hi - q)
    if ok_q.any():
        report.min_margin_deg = float(np.nanmin(margin[ok_q]))
    bad = np.flatnonzero(ok_q & (margin < s.margin_deg).any(axis=1))
    for i in bad[:5]:
        j = int(np.argmin(margin[i]))
        problem(int(i), f"J{j + 1} = {q[i, j]:.3f} deg is within {s.margin_deg:g} deg of (or beyond) its limits "
                        f"{lo[j]:g}..{hi[j]:g}")
    # ---- joint speed for the commanded TCP speed, and the cycle time ------------------------------
    if n > 1:
        dq = np.abs(np.diff(q, axis=0))
        dist = np.linalg.norm(np.diff(tcp[:, :3, 3], axis=0), axis=1)
        lin = (~pct[1:]) & np.isfinite(speed[1:]) & (speed[1:] > 0)
        t_lin = np.where(lin, dist / np.where(lin, speed[1:], 1.0), 0.0)
        frac = np.where(pct[1:], speed[1:] / 100.0, 1.0)
        t_joint = np.where(~lin, np.nanmax(dq / (frac[:, None] * model.joint_max_speed), axis=1, initial=0.0), 0.0)
        report.duration_s = float(np.nansum(t_lin) + np.nansum(t_joint))
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = dq / t_lin[:, None]
        ratio = np.where(lin[:, None] & (t_lin[:, None] > 1e-9) & np.isfinite(rate), rate / model.joint_max_speed, 0.0)
        report.max_speed_ratio = float(np.nanmax(ratio)) if ratio.size else 0.0
        fast = np.flatnonzero((ratio > s.speed_fraction).any(axis=1))
        for i in fast[:5]:
            j = int(np.argmax(ratio[i]))
            problem(int(i) + 1, f"J{j + 1} would turn at {ratio[i, j] * model.joint_max_speed[j]:.0f} deg/s at "
                                f"S={speed[i + 1]:g} mm/s (limit {model.joint_max_speed[j]:g} deg/s)")
    # ---- the planned path ----------------------------------------------------------------------
    if planned is not None:
        pts = tcp[:, :3, 3][np.isfinite(tcp[:, 0, 3])]
        plan = np.asarray(planned.points if hasattr(planned, "points") else planned, dtype=float)
        if len(pts) == len(plan):
            err = np.linalg.norm(pts - plan, axis=1)
        else:
            err = np.concatenate([cKDTree(plan).query(pts)[0], cKDTree(pts).query(plan)[0]])
        report.path_error_mm = float(err.max()) if err.size else 0.0
        if report.path_error_mm > s.path_tolerance_mm:
            i = int(np.argmax(err[: len(pts)])) if len(pts) == len(plan) else 0
            problem(i, f"TCP target is {report.path_error_mm:.4f} mm from the planned path (tolerance {s.path_tolerance_mm:g} mm)")
    report.problems = problems
    report.warnings = warnings
    report.ok = not problems
    return report


def _solve_run(model: RobotModel, T_prev, q_prev, T: np.ndarray, interp: np.ndarray, s: VerifySettings):
    """Joint angles of a run of Cartesian moves in one posture, with interpolated samples.

    Returns ((q (m,6), branch label), None) or (None, (index in run, reason)).
    """
    # poses in execution order: the run's start pose (if known), then samples + each target
    seq = T if T_prev is None else np.concatenate([T_prev[None], T])
    # linear[k]: the move into seq[k] is interpolated in Cartesian space
    linear = np.concatenate([[False], (interp if T_prev is not None else interp[1:]) != "P"])
    owner, poses = interpolate_poses(seq, s.sample_mm, s.sample_deg, linear)
    linear_pose = linear[owner]
    if T_prev is not None:
        owner = owner - 1  # -1: the start pose
    if q_prev is not None:
        b = int(branch_of(model, q_prev[None])[0])
        if b < 0:
            return None, (0, "the configuration before this move matches no IK branch")
    else:
        Q0, ex0 = ik(model, poses[:1], limits=False)
        if not ex0.any():
            return None, (0, f"the pose {tuple(np.round(pose_vector(poses[0])[0], 3))} is out of reach")
        lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
        b = int(np.argmax(np.where(ex0[0], np.minimum(Q0[0] - lo, hi - Q0[0]).min(axis=1), -np.inf)))
    # the run keeps its posture: only that branch is solved along it
    Qb, exb = ik(model, poses, limits=False, branches=[b])
    qb, ex = Qb[:, 0], exb[:, 0]
    if not ex.all():
        k = int(np.flatnonzero(~ex)[0])
        i = max(int(owner[k]), 0)
        if not ik(model, poses[k:k + 1], limits=False)[1].any():
            what = "the pose" if _is_target(owner, k) else "the straight line to the pose"
            return None, (i, f"{what} {tuple(np.round(pose_vector(poses[k])[0], 3))} is out of reach")
        return None, (i, f"branch flip: the posture {BRANCHES[b]} the run started in cannot reach "
                         "this pose (another branch would be needed inside a continuous segment)")
    ref = q_prev if q_prev is not None else qb[0]
    if len(qb) > 1:
        # the controller turns each joint the short way between neighbouring points
        d = np.diff(qb, axis=0)
        d -= 360.0 * np.round(d / 360.0)
        step = np.abs(d).max(axis=1)
        jump = np.flatnonzero((step > s.max_step_deg) & linear_pose[1:])
        if jump.size:
            k = int(jump[0]) + 1
            j = int(np.argmax(np.abs(d[k - 1])))
            kind = "wrist" if j >= 3 else "arm"
            return None, (max(int(owner[k]), 0), f"branch flip ({kind}): J{j + 1} turns {abs(d[k - 1, j]):.1f} deg "
                          f"between neighbouring points of a linear segment")
        np.cumsum(d, axis=0, out=d)
        qb[1:] = qb[0] + d
    qb += 360.0 * np.round((ref - qb[0]) / 360.0)
    targets = np.flatnonzero(_target_mask(owner))
    q_targets = qb[targets]
    if T_prev is not None:
        q_targets = q_targets[1:]
    return (q_targets, BRANCHES[b]), None


def _target_mask(owner: np.ndarray) -> np.ndarray:
    return np.concatenate([owner[1:] != owner[:-1], [True]])


def _is_target(owner: np.ndarray, k: int) -> bool:
    return k == len(owner) - 1 or owner[k + 1] != owner[k]
