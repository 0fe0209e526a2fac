"""`robohm adapt`: the layers after K re-planned from a scan of the part as built."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.console import Console

from pipeline.adaptjob import adapt_outputs
from pipeline.cli.options import said, status
from pipeline.job import load_job
from pipeline.outputs import folder_lock


def adapt(args: argparse.Namespace, console: Console) -> int:
    """The re-planned layers, their programs and verification in the job's out/adapt-K/."""
    job = load_job(Path(args.job))
    # out/adapt-K/ sits in the job's out/: one writer of a job folder at a time
    with folder_lock(job.folder), status(args, console, f"re-planning the layers after layer {args.after_layer}"):
        files, lines = adapt_outputs(job, args.scan, args.after_layer)
    return said(console, lines, files)
