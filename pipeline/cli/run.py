"""`robohm run`: the job folders given, each from its cache. A job whose out/ is up to date answers
from its manifest alone (pipeline.uptodate: no library beyond the standard one loads); any other goes
on to pipeline.cli.runjobs, which loads the whole pipeline."""

from __future__ import annotations

import argparse
import sys

from rich.console import Console

from pipeline.cli.dispatch import Continue
from pipeline.uptodate import up_to_date


def run(args: argparse.Namespace, console: Console) -> int | Continue:
    """Exit 0 when every job is up to date (saying so), else go on with the full run."""
    if args.no_cache or args.verbose:
        return Continue("pipeline.cli.runjobs:run")
    names = [up_to_date(job, tuple(args.overrides)) for job in args.jobs]
    if not all(names):
        return Continue("pipeline.cli.runjobs:run")
    for name in names:
        sys.stdout.write(f"{name}: up to date (nothing changed since the last run)\n")
    return 0
