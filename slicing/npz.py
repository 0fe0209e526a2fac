"""Compressed .npz files, written the same byte for byte for the same arrays, and read with a bound on
what they expand to (a small file cannot unpack into more memory than its limit)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

#: zlib level of the members: level 1 packs a dense toolpath about 14x in 0.16 s per 40 MB (level 6:
#: 17x in 0.41 s), and reads back at numpy's speed.
LEVEL = 1


def npz_bytes(**arrays) -> bytes:
    """The .npz of named arrays (np.load reads it), each member deflated; no pickles, and the zip
    members carry zipfile's fixed 1980 date, so the same arrays give the same bytes. A value may be a
    callable giving the array, called as its member is written (one such array held at a time)."""
    buf = io.BytesIO()
    _write_members(buf, arrays)
    return buf.getvalue()


def write_npz(path: str | Path, **arrays) -> None:
    """Write npz_bytes(**arrays) to path, member by member (the file is never held in memory whole)."""
    with open(path, "wb") as f:
        _write_members(f, arrays)


def _write_members(f, arrays: dict) -> None:
    with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=LEVEL) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                array = value() if callable(value) else value
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)


def unpacked_bytes(path: str | Path) -> int:
    """What an .npz's members expand to (bytes), from its zip directory (nothing is inflated)."""
    with zipfile.ZipFile(path) as zf:
        return sum(info.file_size for info in zf.infolist())
