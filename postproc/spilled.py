"""Program texts kept on disk while a long job is verified and shipped: a mapping of file name to
ASCII text whose texts live in one unlinked temporary file, read back one at a time.

A large job's programs run to hundreds of megabytes of text; held in memory they would sit beside
everything the verifier builds. Here each text is written once as it is made and read back (by
position: a forked child reading it does not move the parent's file offset) when it is asked for.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Hashable, Iterator, MutableMapping
from pathlib import Path

from robot.exceptions import InputError


class SpilledTexts(MutableMapping):
    """File name (or any key: a writer's block number) -> ASCII text, the texts in an unlinked temporary
    file in `folder` (None: the system's temporary folder); in the order they were first set, as a dict
    keeps them."""

    def __init__(self, folder: str | Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else Path(tempfile.gettempdir())
        try:
            self._file = tempfile.TemporaryFile(dir=self.folder)  # unlinked: nothing is left behind, even on a crash
        except OSError as exc:
            raise InputError(f"{self.folder}: cannot keep the programs' texts there ({exc.strerror})") from None
        self._at: dict[Hashable, tuple[int, int]] = {}  # key -> (offset, bytes)
        self._end = 0

    def __setitem__(self, name: Hashable, text: str) -> None:
        data = memoryview(text.encode("ascii"))
        start = at = self._end
        while data:  # a write may take less than it is given (over 2 GB at once, on Linux)
            try:
                n = os.pwrite(self._file.fileno(), data, at)
            except OSError as exc:  # a full disk, above all
                raise InputError(f"{self.folder}: cannot keep the programs' texts there ({exc.strerror})") from None
            data, at = data[n:], at + n
        self._at[name] = (start, at - start)
        self._end = at

    def __getitem__(self, name: Hashable) -> str:
        offset, size = self._at[name]
        parts, got = [], 0
        while got < size:
            part = os.pread(self._file.fileno(), size - got, offset + got)
            if not part:
                raise OSError(f"the spilled text of {name} was cut short ({got} of {size} bytes)")
            parts.append(part)
            got += len(part)
        return b"".join(parts).decode("ascii")

    def __delitem__(self, name: Hashable) -> None:
        del self._at[name]

    def __iter__(self) -> Iterator[Hashable]:
        return iter(self._at)

    def __len__(self) -> int:
        return len(self._at)

    def size(self, name: Hashable) -> int:
        """The bytes of one text (without reading it)."""
        return self._at[name][1]

    def close(self) -> None:
        """Let go of the file (the texts are gone)."""
        self._file.close()
        self._at.clear()
