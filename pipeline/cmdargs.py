"""Command-line options shared by the command handlers."""

from __future__ import annotations

import argparse


def given_options(args: argparse.Namespace, **names: str) -> dict:
    """{field: args.<name>} for the options given on the command line (the others keep job.toml's default)."""
    return {f: getattr(args, a) for f, a in names.items() if getattr(args, a) is not None}


def toolpath_formats(args: argparse.Namespace) -> tuple[str, ...]:
    """The toolpath file formats asked for: npz, and csv / json with --csv / --json."""
    return ("npz",) + (("csv",) if args.csv else ()) + (("json",) if args.json else ())
