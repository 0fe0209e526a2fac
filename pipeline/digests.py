"""Content digests: of a file's bytes, and of robohm's own code (every .py and .toml file of its packages),
with nothing but the standard library (the up-to-date check of a run uses them before anything loads)."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

PACKAGES = ("robot", "slicing", "vision", "postproc", "pipeline")


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of robohm's own source files (so a code change invalidates cached results)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
        for f in sorted((root / pkg).rglob("*.toml")):
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def text_digest(text: str) -> str:
    """SHA-256 of a program text as written (ASCII bytes): equal to file_digest of the file that holds it."""
    return hashlib.sha256(text.encode("ascii")).hexdigest()
