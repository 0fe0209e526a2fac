"""The `robohm` console script: a Ctrl-C during start-up waits until the imports are done.

Interrupting the import of a native extension half-way can leave it broken (or crash the
interpreter), so SIGINT is only recorded while pipeline.cli and its libraries load; the command
then ends with "interrupted" and exit code 130. From then on pipeline.cli handles Ctrl-C.
"""

from __future__ import annotations

import signal
import sys

from robot.exceptions import INTERRUPTED


def main() -> int:
    """Entry point of the console script; returns the exit code."""
    pending: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        from pipeline import cli
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        sys.stderr.write("robohm: interrupted\n")
        return INTERRUPTED
    return cli.main()


if __name__ == "__main__":
    raise SystemExit(main())
