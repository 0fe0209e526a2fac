"""Program files verified as they are on disk: `robohm verify`'s files, and what `robohm run` and
`robohm post` ship, read back before they count."""

from __future__ import annotations

from pathlib import Path

from postproc.motion_csv import read_motion_csv
from postproc.nachi import raise_unless_passed
from postproc.settings import VerifySettings
from postproc.verify import VerifyReport, verify
from robot.exceptions import InputError
from robot.model import RobotModel
from slicing.toolpath import load_toolpath


def verify_shipped(files: list, model: RobotModel, planned, settings: VerifySettings, what: str) -> VerifyReport:
    """Verify program files as they are on disk (the bytes that will ship: paths of NACHI programs,
    or MoveTables read from the files); the VerifyReport, or
    VerificationError / NotVerifiedError unless it PASSED."""
    report = verify(list(files), model, planned=planned, settings=settings)
    raise_unless_passed(report, what)
    return report


def verify_files(
    model: RobotModel, files: list[str], planned: str | None = None, settings: VerifySettings | None = None
) -> VerifyReport:
    """Verify program files: NACHI programs, or motion lists (.csv), optionally against a planned toolpath file."""
    for f in files:
        if not Path(f).is_file():
            raise InputError(f"{f}: no such file")
    plan = load_toolpath(planned) if planned else None
    programs = [read_motion_csv(Path(f)) if Path(f).suffix.lower() == ".csv" else Path(f) for f in files]
    return verify(programs, model, planned=plan, settings=settings)
