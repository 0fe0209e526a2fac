"""`robohm init` (a new job folder) and `robohm job-reference` (every job.toml key): the job schema only."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console

from pipeline.cli.options import wrote
from pipeline.job import SCHEMA, reference_markdown
from pipeline.jobfile import init_job
from robot.exceptions import InputError


def init(args: argparse.Namespace, console: Console) -> int:
    """A job folder with a commented job.toml, every key at its default (a model file copied in)."""
    if args.model is not None:
        _check_model(args.model)
    toml = init_job(args.folder, model=args.model, text=args.text, force=args.force)
    console.print(f"wrote {toml}: every key at its default; run it with: robohm run {args.folder}")
    return 0


def _check_model(path: str) -> None:
    """The model loads as a closed solid and holds two layers and two tracks at the default process
    (slicing.parts), before anything is copied."""
    # trimesh is loaded only when a model is given: robohm init --text stays quick
    from slicing.parts import check_part_size, load_model  # noqa: PLC0415

    process = SCHEMA["process"]
    check_part_size(load_model(path), process["layer_height_mm"].default, process["track_width_mm"].default)


def job_reference(args: argparse.Namespace, console: Console) -> int:
    """Every job.toml key with its unit and default, to stdout or a file."""
    if args.output is None:
        sys.stdout.write(reference_markdown() + "\n")
        return 0
    out = Path(args.output)
    tmp = out.with_name(f".{out.name}.robohm-tmp")
    try:
        tmp.write_text(reference_markdown() + "\n", encoding="utf-8")
        tmp.replace(out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"{out}: cannot write it ({exc.strerror})") from None
    wrote(console, [out])
    return 0
