"""What the command handlers share: options given on the command line against job.toml's defaults,
the toolpath formats asked for, a spinner while work runs, and the list of files written."""

from __future__ import annotations

import argparse
from contextlib import nullcontext

from rich.console import Console

from pipeline.job import SCHEMA


def given_options(args: argparse.Namespace, **names: str) -> dict:
    """{field: args.<name>} for the options given on the command line (the others keep job.toml's default)."""
    return {f: getattr(args, a) for f, a in names.items() if getattr(args, a) is not None}


def toolpath_formats(args: argparse.Namespace) -> tuple[str, ...]:
    """The toolpath file formats asked for: npz, and csv / json with --csv / --json."""
    return ("npz",) + (("csv",) if args.csv else ()) + (("json",) if args.json else ())


def default(args: argparse.Namespace, name: str, section: str, key: str):
    """An option's value, or job.toml's default of the key it stands for."""
    v = getattr(args, name)
    return SCHEMA[section][key].default if v is None else v


def status(args: argparse.Namespace, console: Console, text: str):
    """A spinner with the text while the work runs (nothing with --quiet)."""
    return nullcontext() if args.quiet else console.status(text)


def wrote(console: Console, files) -> None:
    """List the files a command wrote."""
    for f in files:
        console.print(f"  wrote {f}")


def said(console: Console, lines: list[str], files) -> int:
    """Print a command's summary lines and the files it wrote; its exit code (0)."""
    for line in lines:
        console.print(line)
    wrote(console, files)
    return 0
