"""The `robohm` console script: a Ctrl-C during start-up waits until the imports are done.

Two things go wrong when SIGINT lands in the middle of an import: some libraries import their
optional parts inside `except BaseException` (trimesh does), which swallows the KeyboardInterrupt
so that the command runs on as if nothing happened; and interrupting the initialisation of a
native extension can crash the interpreter. So while robohm and the libraries of the command
load, SIGINT is only recorded; the command then ends with "interrupted" and exit code 130.
From then on pipeline.cli turns Ctrl-C into the same. A caller that ignores SIGINT is respected.
"""

from __future__ import annotations

import importlib
import signal
import sys

# as early as the entry module loads: only the interpreter's own start-up (~40 ms) comes before this
_PENDING: list[int] = []
_DEFERRING = signal.getsignal(signal.SIGINT) is signal.default_int_handler
if _DEFERRING:
    signal.signal(signal.SIGINT, lambda signum, frame: _PENDING.append(signum))

from robot.exceptions import INTERRUPTED  # noqa: E402

#: Arguments that name no command: nothing to load. A command loads its module up front
#: (pipeline.cli.command_module: none for the kinematics, most from pipeline.commands, which brings
#: in trimesh, shapely, manifold3d, OpenCV, Open3D and matplotlib).
NO_COMMAND = {"-h", "--help", "--version"}


def main() -> int:
    """Entry point of the console script; returns the exit code."""
    try:
        from pipeline import cli  # noqa: PLC0415 (after SIGINT is deferred, and before it is restored)

        if len(sys.argv) > 1 and sys.argv[1] not in NO_COMMAND and (module := cli.command_module(sys.argv[1])):
            importlib.import_module(module)
    finally:
        if _DEFERRING:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if _PENDING:
        sys.stderr.write("robohm: interrupted\n")
        return INTERRUPTED
    return cli.main()


if __name__ == "__main__":
    raise SystemExit(main())
