"""What native libraries (libpng through OpenCV, Open3D) print straight to the process's stderr,
caught while a call runs, so that robohm can fold it into its own one-line message instead of
letting it print before that line.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def native_messages() -> Iterator[list[str]]:
    """Redirect file descriptor 2 into a temporary file while the body runs; the list it yields holds
    the lines written there once the body has ended (stripped, empty lines left out)."""
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read(64 * 1024).decode("utf-8", "replace")
            lines += [ln.strip() for ln in text.splitlines() if ln.strip()]
