"""`robohm run` beyond the up-to-date check: the job folders run, in order or in parallel."""

from __future__ import annotations

import argparse
import sys

from rich.console import Console

from pipeline.batch import run_jobs


def run(args: argparse.Namespace, console: Console) -> int:
    """Run the job folders; each result in a line (problems on stderr); the worst exit code."""
    results = run_jobs(
        args.jobs,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        use_cache=not args.no_cache,
        console=None if args.quiet else console,
        overrides=tuple(args.overrides),
    )
    for r in results:
        stream = sys.stdout if r.code == 0 else sys.stderr
        stream.write(("" if r.code == 0 else "robohm run: ") + r.message + "\n")
        if args.verbose and r.code == 0 and not r.up_to_date:
            stream.write(
                f"  reused: {', '.join(r.reused) or 'nothing'}; computed: {', '.join(r.computed) or 'nothing'}\n"
            )
    return max(r.code for r in results)
