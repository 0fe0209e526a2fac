"""What native libraries (libpng through OpenCV) print straight to the process's stdout and
stderr, caught while a call runs, so that robohm can fold it into its own one-line message instead
of letting it print before that line.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from contextlib import contextmanager
from typing import Iterator

#: Terminal colour codes some libraries put around their messages.
ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def message_lines(raw: bytes) -> list[str]:
    """The lines a native library printed (bytes of its stdout / stderr): colour codes and the
    decoration around them stripped, empty lines left out."""
    text = ANSI.sub("", raw.decode("utf-8", "replace"))
    return [ln.strip(" *\t") for ln in text.splitlines() if ln.strip(" *\t")]


@contextmanager
def native_messages(fds: tuple[int, ...] = (2,)) -> Iterator[list[str]]:
    """Redirect the file descriptors fds (default stderr) into a temporary file while the body runs;
    the list it yields holds the lines written there once the body has ended (colour codes and
    decoration stripped, empty lines left out)."""
    lines: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    with tempfile.TemporaryFile(mode="w+b") as sink:
        for fd in fds:
            os.dup2(sink.fileno(), fd)
        try:
            yield lines
        finally:
            for fd, keep in zip(fds, saved):
                os.dup2(keep, fd)
                os.close(keep)
            sink.seek(0)
            lines += message_lines(sink.read(64 * 1024))
