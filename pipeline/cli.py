"""The `robohm` command line: one argparse parser, one subcommand per capability.

Every RobohmError becomes one line on stderr and its exit code (2 bad input, 3 planning
failure, 4 verification failure); anything else escaping is a bug.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Callable, Sequence

import numpy as np
from rich.console import Console
from rich.table import Table

from pipeline import __version__
from robot.exceptions import RobohmError

_COMMANDS: dict[str, Callable[[argparse.Namespace, Console], int]] = {}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return value


def _robot_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        default="nachi_sc300f02",
        metavar="NAME_OR_TOML",
        help="built-in robot name or a robot TOML file (default: nachi_sc300f02)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The full robohm argument parser."""
    parser = _Parser(prog="robohm", description="Robotic hybrid manufacturing: part -> NACHI programs + extruder G-code.")
    parser.add_argument("--version", action="version", version=f"robohm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("ik", help="inverse kinematics: every valid joint solution of a TCP pose")
    _robot_arg(p)
    p.add_argument("--pose", nargs=6, type=_number, required=True, metavar=("X", "Y", "Z", "RZ", "RY", "RX"),
                   help="TCP pose in the world frame: mm and degrees, R = Rz*Ry*Rx (NACHI convention)")
    p.add_argument("--all", action="store_true", help="also list branches outside the joint limits")

    p = sub.add_parser("fk", help="forward kinematics: the TCP pose of a joint configuration")
    _robot_arg(p)
    p.add_argument("--joints", nargs=6, type=_number, required=True, metavar=("J1", "J2", "J3", "J4", "J5", "J6"),
                   help="controller joint angles in degrees")
    return parser


def command(name: str):
    """Register a subcommand handler."""

    def deco(fn):
        _COMMANDS[name] = fn
        return fn

    return deco


@command("ik")
def _cmd_ik(args: argparse.Namespace, console: Console) -> int:
    from robot.kinematics import BRANCHES, ik, singularity_flags
    from robot.jointpath import FLAG_NAMES
    from robot.model import load_robot
    from robot.poses import pose_matrix

    model = load_robot(args.robot)
    T = pose_matrix(np.array(args.pose))
    q, exists = ik(model, T, limits=False)
    _, valid = ik(model, T, limits=True)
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


@command("fk")
def _cmd_fk(args: argparse.Namespace, console: Console) -> int:
    from robot.kinematics import fk
    from robot.model import load_robot
    from robot.poses import pose_vector

    model = load_robot(args.robot)
    q = np.array(args.joints)
    lo, hi = model.joint_limits.T
    outside = [f"J{j + 1}={q[j]:g} (limits {lo[j]:g}..{hi[j]:g})" for j in range(6) if not lo[j] <= q[j] <= hi[j]]
    v = pose_vector(fk(model, q))[0]
    console.print(f"{model.name}: TCP (x, y, z, Rz, Ry, Rx) = ({', '.join(f'{x:.3f}' for x in v)})  [mm, deg]")
    if outside:
        console.print(f"[yellow]warning:[/] outside the joint limits: {', '.join(outside)}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `robohm` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    console = Console(highlight=False, width=None if sys.stdout.isatty() else 160)
    try:
        return _COMMANDS[args.command](args, console)
    except RobohmError as exc:
        sys.stderr.write(f"robohm {args.command}: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"robohm {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
