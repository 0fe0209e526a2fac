"""The cells robohm ships (TOML files in this folder), by name: only their names and paths."""

from __future__ import annotations

from pathlib import Path

CELLS_DIR = Path(__file__).parent


def builtin_cells() -> list[str]:
    """Names of the cells shipped in robot/cells."""
    return sorted(p.stem for p in CELLS_DIR.glob("*.toml"))
