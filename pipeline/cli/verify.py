"""`robohm verify`: program files parsed back and re-simulated in the cell (no plotting libraries)."""

from __future__ import annotations

import argparse

from rich.console import Console

from pipeline.celltools import cell_checks
from pipeline.cli.options import status
from pipeline.verifyjob import verify_files
from postproc.settings import VerifySettings
from robot.cell import load_cell
from robot.model import load_robot


def verify(args: argparse.Namespace, console: Console) -> int:
    """Programs parsed back and re-simulated in the cell: exit 0 PASSED, 4 FAILED, 5 NOT VERIFIED."""
    model = load_robot(args.robot)
    checks = cell_checks(load_cell(args.cell), model)
    settings = VerifySettings(allow_singularities=args.allow_singularities, **checks)
    with status(args, console, f"verifying {len(args.programs)} program file(s)"):
        report = verify_files(model, args.programs, args.toolpath, settings)
    console.print(report.summary())
    return report.exit_code
