"""Typed fields of a cell TOML: keys, numbers in range, names, poses and mesh files inside the cell's folder.

Each reader takes the parsed table, the key and `where` (the file and the table, for the message)
and raises InputError naming the field and what was expected. Lengths in mm, angles in degrees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from robot.exceptions import InputError
from robot.poses import pose_matrix

MAX_MESH_BYTES = 64 * 1024 * 1024


def table_keys(table, allowed: set[str], where: str) -> dict:
    """The table itself, after checking it is one and holds only `allowed` keys."""
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"{where}: unknown key '{unknown[0]}' (expected one of: {', '.join(sorted(allowed))})")
    return table


def number(table: dict, key: str, where: str, default=None, lo: float = -1e6, hi: float = 1e6) -> float:
    """table[key] as a finite number in lo..hi (default when missing; required when default is None)."""
    if key not in table:
        if default is None:
            raise InputError(f"{where}: missing key '{key}'")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not lo <= v <= hi:
        raise InputError(f"{where}: {key} = {v!r}: expected a number in {lo:g}..{hi:g}")
    return float(v)


def numbers(table: dict, key: str, n: int, where: str, default=None, lo: float = -1e6, hi: float = 1e6):
    """table[key] as a tuple of n finite numbers in lo..hi (default when missing)."""
    if key not in table:
        if default is None:
            raise InputError(f"{where}: missing key '{key}'")
        return tuple(default)
    v = table[key]
    ok = isinstance(v, list) and len(v) == n
    ok = ok and all(not isinstance(x, bool) and isinstance(x, (int, float)) and np.isfinite(x) for x in v)
    if not ok or not all(lo <= x <= hi for x in v):
        raise InputError(f"{where}: {key} = {v!r}: expected {n} numbers in {lo:g}..{hi:g}")
    return tuple(float(x) for x in v)


def whole(table: dict, key: str, where: str, lo: int, hi: int, default: int | None = None, optional: bool = False):
    """table[key] as a whole number in lo..hi (default, or None when optional, if missing)."""
    if key not in table:
        if optional or default is not None:
            return default
        raise InputError(f"{where}: missing key '{key}'")
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise InputError(f"{where}: {key} = {v!r}: expected a whole number in {lo}..{hi}")
    return v


def flag(table: dict, key: str, where: str, default: bool = False) -> bool:
    """table[key] as true or false."""
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise InputError(f"{where}: {key} = {v!r}: expected true or false")
    return v


def name_of(table: dict, where: str) -> str:
    """table["name"]: a non-empty string of at most 64 characters."""
    v = table.get("name")
    if not isinstance(v, str) or not v.strip() or len(v) > 64:
        raise InputError(f"{where}: name must be a non-empty string of at most 64 characters, got {v!r}")
    return v


def pose(table: dict, where: str) -> np.ndarray:
    """The 4x4 transform of table["xyz"] (mm) and table["rzyx"] (deg, R = Rz Ry Rx); identity parts when missing."""
    xyz = numbers(table, "xyz", 3, where, default=(0.0, 0.0, 0.0), lo=-20000, hi=20000)
    rzyx = numbers(table, "rzyx", 3, where, default=(0.0, 0.0, 0.0), lo=-360, hi=360)
    return pose_matrix(np.array(xyz + rzyx))[0]


def mesh_file(table: dict, where: str, folder: Path) -> trimesh.Trimesh:
    """The closed mesh named by table["file"], a file inside `folder` of at most MAX_MESH_BYTES."""
    rel = table.get("file")
    if not isinstance(rel, str) or not rel:
        raise InputError(f'{where}: a mesh solid needs file = "<mesh file next to the cell file>"')
    path = (folder / rel).resolve()
    if not path.is_relative_to(folder.resolve()):
        raise InputError(f"{where}: file {rel!r} is outside the cell file's folder")
    if not path.is_file():
        raise InputError(f"{where}: file {rel!r}: no such file")
    if path.stat().st_size > MAX_MESH_BYTES:
        raise InputError(f"{where}: file {rel!r} is larger than {MAX_MESH_BYTES // 2**20} MB")
    try:
        mesh = trimesh.load_mesh(path, process=True)
    except Exception as exc:  # trimesh raises many kinds for damaged files
        raise InputError(f"{where}: file {rel!r}: cannot read the mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or not mesh.is_watertight:
        raise InputError(f"{where}: file {rel!r} is not a closed mesh (collision bodies must be closed)")
    return mesh
