"""The `robohm` console script: a Ctrl-C during start-up waits until the imports are done.

Some libraries import their optional parts inside `except BaseException` (trimesh does), which
swallows a KeyboardInterrupt so that the command runs on as if nothing happened, and interrupting
the initialisation of a native extension can crash the interpreter. So while robohm and the
libraries of the command load, SIGINT is only recorded; the command then ends with
"interrupted" and exit code 130. From then on pipeline.cli.dispatch turns Ctrl-C into the same.
A caller that ignores SIGINT is respected.

The console script (console()) leaves at once when the command is done: its output flushed, the
interpreter's teardown (its garbage collector's passes over what a large job built: most of a second)
skipped. robohm keeps no file open and registers no exit handler by then: every file it writes is
closed, every temporary folder removed, as each command ends.
"""

from __future__ import annotations

import os
import signal
import sys

# as early as the entry module loads: only the interpreter's own start-up (~40 ms) comes before this
_PENDING: list[int] = []
_DEFERRING = signal.getsignal(signal.SIGINT) is signal.default_int_handler
if _DEFERRING:
    signal.signal(signal.SIGINT, lambda signum, frame: _PENDING.append(signum))

# robohm converts STEP files with OpenCASCADE (cascadio) in a child process (slicing.parts); trimesh would
# load it into every command for a STEP loader of its own, which robohm does not call (120 MB resident,
# 0.8 s): trimesh finds it missing instead
sys.modules.setdefault("cascadio", None)

from robot.exceptions import INTERRUPTED  # noqa: E402


def main() -> int:
    """Entry point of the console script; returns the exit code."""
    try:
        from pipeline.cli import dispatch  # noqa: PLC0415 (after SIGINT is deferred, and before it is restored)

        dispatch.preload(sys.argv[1:])  # the command's handler module, and what it imports
    finally:
        if _DEFERRING:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if _PENDING:
        sys.stderr.write("robohm: interrupted\n")
        return INTERRUPTED
    return dispatch.main()


def console() -> None:
    """The console script: main(), then exit with its code without the interpreter's teardown."""
    try:
        code = main()
    except SystemExit as exc:  # argparse's --help and usage errors, as Python itself would leave
        code = exc.code
        if code is not None and not isinstance(code, int):
            sys.stderr.write(f"{code}\n")
            code = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader that went away (robohm ... | head), a closed stream
            pass
    os._exit(0 if code is None else code & 0xFF)


if __name__ == "__main__":
    console()
