"""The cell around the robot: work table, fixtures, keep-out zones and tools, from TOML (robot base frame).

Lengths in mm, angles in degrees (R = Rz·Ry·Rx), masses in kg. The table is a box whose top face
is the build plate. Each tool has the controller's tool number `h` (the programs' H=), its TCP
(flange -> TCP), mass, enable output and a body (a cylinder or box along the tool's z from the
flange) for collision checks. Values the source does not give are listed in `provisional`,
and a run's report repeats every provisional value it used. See robot/cells/paper_cell.toml.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import trimesh

from robot.exceptions import InputError
from robot.poses import pose_matrix

CELLS_DIR = Path(__file__).parent / "cells"
TOOL_KINDS = ("extruder", "laser", "ink", "spindle", "probe", "scanner")
SHAPES = ("box", "cylinder", "mesh")
MAX_CELL_BYTES = 1024 * 1024
MAX_MESH_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class Solid:
    """A fixed body of the cell: shape "box" (size (3,) mm), "cylinder" (radius, height mm, along
    its z) or "mesh" (a closed mesh file), placed by T (4x4) in the robot base frame (centred)."""

    name: str
    shape: str
    T: np.ndarray
    size: tuple[float, ...] = ()
    mesh: trimesh.Trimesh | None = None

    def geometry(self) -> trimesh.Trimesh:
        """The solid as a mesh in the robot base frame."""
        if self.shape == "box":
            return trimesh.creation.box(self.size, self.T)
        if self.shape == "cylinder":
            return trimesh.creation.cylinder(radius=self.size[0], height=self.size[1], transform=self.T, sections=48)
        out = self.mesh.copy()
        out.apply_transform(self.T)
        return out


@dataclass(frozen=True)
class Tool:
    """A tool of the cell: name, kind (TOOL_KINDS), controller tool number h, TCP (4x4 flange ->
    TCP), mass (kg), enable output (None: none), body radius and length (mm along the tool z from
    the flange; a cylinder), or body box size (x, y, length), and the centre of mass com_mm (3,)
    in the flange frame (default: the body's middle, half its length along the flange z)."""

    name: str
    kind: str
    h: int
    tcp: np.ndarray
    mass_kg: float
    output: int | None
    body: dict
    com_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ToolChange:
    """How the programs change tools: "pause" (a joint move to home_deg, then wait for the operator's
    confirm input) or "callp" (a joint move to home_deg, then CALLP the cell's tool-change program,
    which must return to home_deg)."""

    mode: str = "pause"
    confirm_input: int = 20
    program: int | None = None
    home_deg: tuple[float, ...] = (0.0, 90.0, 0.0, 0.0, -90.0, 0.0)


@dataclass(frozen=True)
class Cell:
    """The cell: table (its top is the build plate), fixtures, keep-out zones, tools by name."""

    name: str
    source: str
    table: Solid
    fixtures: tuple[Solid, ...]
    keepouts: tuple[Solid, ...]
    tools: dict[str, Tool]
    tool_change: ToolChange
    provisional: tuple[str, ...] = ()
    min_clearance_mm: float = 20.0
    plate_tolerance_mm: float = 5.0
    files: tuple[Path, ...] = ()  # the cell file and the mesh files it names
    obstacles: tuple[Solid, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", (self.table, *self.fixtures, *self.keepouts))

    @property
    def table_top_z(self) -> float:
        """Height (mm) of the build plate: the table box's top face."""
        return float(self.table.T[2, 3] + self.table.size[2] / 2.0)

    @property
    def table_xy(self) -> tuple[float, float, float, float]:
        """The plate's extent (xmin, xmax, ymin, ymax) mm (the table box is axis-aligned)."""
        x, y = self.table.T[0, 3], self.table.T[1, 3]
        sx, sy = self.table.size[0] / 2.0, self.table.size[1] / 2.0
        return float(x - sx), float(x + sx), float(y - sy), float(y + sy)

    def tool(self, name: str) -> Tool:
        """The tool called `name`; InputError naming the cell's tools otherwise."""
        if name not in self.tools:
            raise InputError(f"{self.source}: no tool named {name!r} (the cell's tools: {', '.join(self.tools)})")
        return self.tools[name]

    def tool_tcps(self) -> dict[int, np.ndarray]:
        """Flange -> TCP (4x4) by controller tool number."""
        return {t.h: t.tcp for t in self.tools.values()}

    def tool_loads(self) -> dict[int, tuple[float, tuple[float, float, float]]]:
        """(mass kg, centre of mass mm in the flange frame) by controller tool number."""
        return {t.h: (t.mass_kg, t.com_mm) for t in self.tools.values()}


def builtin_cells() -> list[str]:
    """Names of the cells shipped in robot/cells."""
    return sorted(p.stem for p in CELLS_DIR.glob("*.toml"))


def load_cell(name_or_path: str | Path) -> Cell:
    """A built-in cell by name (robot/cells/<name>.toml) or a cell TOML file."""
    text = str(name_or_path)
    path = CELLS_DIR / f"{text}.toml" if text in builtin_cells() else Path(text)
    if not path.is_file():
        raise InputError(f"cell {text!r}: no such file (built-in cells: {', '.join(builtin_cells())})")
    if path.stat().st_size > MAX_CELL_BYTES:
        raise InputError(f"{path}: larger than {MAX_CELL_BYTES // 1024} KB; not a cell file")
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: invalid TOML: {exc}") from None
    cell = cell_from_mapping(data, str(path), path.parent)
    meshes = [
        (path.parent / str(e.get("file"))).resolve()
        for kind in ("fixture", "keepout")
        for e in data.get(kind, [])
        if isinstance(e, dict) and e.get("shape") == "mesh"
    ]
    return replace(cell, files=(path, *meshes))


_TOP = {
    "name",
    "provisional",
    "min_clearance_mm",
    "plate_tolerance_mm",
    "table",
    "fixture",
    "keepout",
    "tool",
    "tool_change",
}
_SOLID = {"name", "shape", "xyz", "rzyx", "size", "radius", "height", "file"}
_TOOL = {"name", "kind", "h", "xyz", "rzyx", "mass_kg", "com_mm", "output", "body"}
_BODY = {"shape", "radius", "length", "size"}
_CHANGE = {"mode", "confirm_input", "program", "home_deg"}


def _keys(table, allowed: set[str], where: str) -> dict:
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"{where}: unknown key '{unknown[0]}' (expected one of: {', '.join(sorted(allowed))})")
    return table


def _number(table: dict, key: str, where: str, default=None, lo: float = -1e6, hi: float = 1e6) -> float:
    if key not in table:
        if default is None:
            raise InputError(f"{where}: missing key '{key}'")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or not lo <= v <= hi:
        raise InputError(f"{where}: {key} = {v!r}: expected a number in {lo:g}..{hi:g}")
    return float(v)


def _numbers(table: dict, key: str, n: int, where: str, default=None, lo: float = -1e6, hi: float = 1e6):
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


def _int(table: dict, key: str, where: str, lo: int, hi: int, default: int | None = None, optional: bool = False):
    if key not in table:
        if optional or default is not None:
            return default
        raise InputError(f"{where}: missing key '{key}'")
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise InputError(f"{where}: {key} = {v!r}: expected a whole number in {lo}..{hi}")
    return v


def _name(table: dict, where: str) -> str:
    v = table.get("name")
    if not isinstance(v, str) or not v.strip() or len(v) > 64:
        raise InputError(f"{where}: name must be a non-empty string of at most 64 characters, got {v!r}")
    return v


def _pose(table: dict, where: str) -> np.ndarray:
    xyz = _numbers(table, "xyz", 3, where, default=(0.0, 0.0, 0.0), lo=-20000, hi=20000)
    rzyx = _numbers(table, "rzyx", 3, where, default=(0.0, 0.0, 0.0), lo=-360, hi=360)
    return pose_matrix(np.array(xyz + rzyx))[0]


def _solid(table, where: str, folder: Path, default_name: str | None = None) -> Solid:
    t = _keys(table, _SOLID, where)
    name = _name(t, where) if "name" in t or default_name is None else default_name
    shape = t.get("shape", "box")
    if shape not in SHAPES:
        raise InputError(f"{where}: shape = {shape!r}: expected one of {', '.join(SHAPES)}")
    T = _pose(t, where)
    if shape == "box":
        return Solid(name, shape, T, _numbers(t, "size", 3, where, lo=0.1, hi=20000))
    if shape == "cylinder":
        return Solid(
            name,
            shape,
            T,
            (_number(t, "radius", where, lo=0.1, hi=10000), _number(t, "height", where, lo=0.1, hi=20000)),
        )
    return Solid(name, shape, T, (), _mesh_file(t, where, folder))


def _mesh_file(t: dict, where: str, folder: Path) -> trimesh.Trimesh:
    rel = t.get("file")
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


def _tool(table, where: str) -> Tool:
    t = _keys(table, _TOOL, where)
    name = _name(t, where)
    kind = t.get("kind")
    if kind not in TOOL_KINDS:
        raise InputError(f"{where}: kind = {kind!r}: expected one of {', '.join(TOOL_KINDS)}")
    h = _int(t, "h", where, 1, 999)
    body = _keys(t.get("body", {}), _BODY, f"{where}.body")
    shape = body.get("shape", "cylinder")
    if shape not in ("cylinder", "box"):
        raise InputError(f"{where}.body: shape = {shape!r}: expected cylinder or box")
    spec = {"shape": shape, "length": _number(body, "length", f"{where}.body", lo=1.0, hi=5000)}
    if shape == "cylinder":
        spec["radius"] = _number(body, "radius", f"{where}.body", lo=1.0, hi=2000)
    else:
        spec["size"] = _numbers(body, "size", 2, f"{where}.body", lo=1.0, hi=5000)
    com = (
        tuple(_numbers(t, "com_mm", 3, where, lo=-5000.0, hi=5000.0))
        if "com_mm" in t
        else (0.0, 0.0, spec["length"] / 2.0)
    )
    return Tool(
        name,
        kind,
        h,
        _pose(t, where),
        _number(t, "mass_kg", where, lo=0.0, hi=2000),
        _int(t, "output", where, 1, 2048, optional=True),
        spec,
        tuple(float(v) for v in com),
    )


def cell_from_mapping(data: dict, where: str = "<memory>", folder: Path = Path(".")) -> Cell:
    """Build and validate a Cell from a parsed cell TOML mapping (see robot/cells/paper_cell.toml)."""
    _keys(data, _TOP, where)
    name = _name(data, where)
    if "table" not in data:
        raise InputError(f"{where}: missing [table] (the build plate)")
    table = _solid(data["table"], f"{where}: [table]", folder, default_name="table")
    if table.shape != "box" or not np.allclose(table.T[:3, :3], np.eye(3)):
        raise InputError(f"{where}: [table] must be an axis-aligned box (its top face is the build plate)")
    solids = {}
    for kind in ("fixture", "keepout"):
        entries = data.get(kind, [])
        if not isinstance(entries, list):
            raise InputError(f"{where}: [[{kind}]] must be an array of tables")
        solids[kind] = tuple(_solid(e, f"{where}: [[{kind}]] {k + 1}", folder) for k, e in enumerate(entries))
    entries = data.get("tool", [])
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{where}: the cell needs at least one [[tool]]")
    tools: dict[str, Tool] = {}
    for k, e in enumerate(entries):
        tool = _tool(e, f"{where}: [[tool]] {k + 1}")
        if tool.name in tools:
            raise InputError(f"{where}: two tools are called {tool.name!r}")
        same = [t.name for t in tools.values() if t.h == tool.h]
        if same:
            raise InputError(
                f"{where}: tools {same[0]!r} and {tool.name!r} both have h = {tool.h} (tool numbers "
                "must differ: the controller tells tools apart by H=)"
            )
        tools[tool.name] = tool
    change = _keys(data.get("tool_change", {}), _CHANGE, f"{where}: [tool_change]")
    mode = change.get("mode", "pause")
    if mode not in ("pause", "callp"):
        raise InputError(f"{where}: [tool_change] mode = {mode!r}: expected pause or callp")
    tc = ToolChange(
        mode,
        _int(change, "confirm_input", f"{where}: [tool_change]", 1, 2048, default=20),
        _int(change, "program", f"{where}: [tool_change]", 0, 9999, optional=True),
        _numbers(change, "home_deg", 6, f"{where}: [tool_change]", default=ToolChange.home_deg, lo=-360, hi=360),
    )
    if mode == "callp" and tc.program is None:
        raise InputError(f'{where}: [tool_change] mode = "callp" needs program = <the tool-change program number>')
    prov = data.get("provisional", [])
    if not isinstance(prov, list) or not all(isinstance(p, str) for p in prov):
        raise InputError(f"{where}: provisional must be a list of strings (the values the source does not give)")
    return Cell(
        name,
        where,
        table,
        solids["fixture"],
        solids["keepout"],
        tools,
        tc,
        tuple(prov),
        _number(data, "min_clearance_mm", where, default=20.0, lo=0.0, hi=1000),
        _number(data, "plate_tolerance_mm", where, default=5.0, lo=0.0, hi=100),
    )
