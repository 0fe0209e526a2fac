"""`robohm fk` and `robohm ik`: one pose through the robot's kinematics (numpy only)."""

from __future__ import annotations

import argparse
import sys

import numpy as np
from rich.console import Console
from rich.table import Table

from robot.jointpath import FLAG_NAMES
from robot.kinematics import BRANCHES, singularity_flags
from robot.kinematics import fk as fk_pose
from robot.kinematics import ik as ik_solve
from robot.model import load_robot
from robot.poses import pose_matrix, pose_vector


def ik(args: argparse.Namespace, console: Console) -> int:
    """Every valid joint solution of a TCP pose, one row a branch."""
    model = load_robot(args.robot)
    T = pose_matrix(np.array(args.pose))
    q, exists = ik_solve(model, T, limits=False)
    _, valid = ik_solve(model, T, limits=True)
    table = Table(title=f"{model.name}: IK of ({', '.join(f'{v:g}' for v in args.pose)})")
    table.add_column("#", justify="right")
    table.add_column("branch")
    for j in range(6):
        table.add_column(f"J{j + 1} (deg)", justify="right")
    table.add_column("notes")
    shown = 0
    for b in range(8):
        if not exists[0, b] or (not valid[0, b] and not args.all):
            continue
        flags = int(singularity_flags(model, q[0, b])[0])
        notes = [f"near {name} singularity" for bit, name in FLAG_NAMES.items() if flags & bit]
        if not valid[0, b]:
            notes.append("outside joint limits")
        table.add_row(str(b), BRANCHES[b], *(f"{v:.3f}" for v in q[0, b]), ", ".join(notes))
        shown += 1
    if shown == 0:
        reason = "out of reach" if not exists.any() else "reachable only outside the joint limits (try --all)"
        sys.stderr.write(f"robohm ik: pose ({', '.join(f'{v:g}' for v in args.pose)}) is {reason} for {model.name}\n")
        return 3
    console.print(table)
    return 0


def fk(args: argparse.Namespace, console: Console) -> int:
    """The TCP pose of a joint configuration, and any joint outside its limits."""
    model = load_robot(args.robot)
    q = np.array(args.joints)
    lo, hi = model.joint_limits.T
    outside = [f"J{j + 1}={q[j]:g} (limits {lo[j]:g}..{hi[j]:g})" for j in range(6) if not lo[j] <= q[j] <= hi[j]]
    v = pose_vector(fk_pose(model, q))[0]
    console.print(f"{model.name}: TCP (x, y, z, Rz, Ry, Rx) = ({', '.join(f'{x:.3f}' for x in v)})  [mm, deg]")
    if outside:
        console.print(f"[yellow]warning:[/] outside the joint limits: {', '.join(outside)}")
    return 0
