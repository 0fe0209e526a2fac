"""The cell around the robot: work table, fixtures, keep-out zones and tools, from TOML (robot base frame).

Lengths in mm, angles in degrees (R = Rz·Ry·Rx), masses in kg. The table is a box whose top face
is the build plate. Each tool has the controller's tool number `h` (the programs' H=), its TCP
(flange -> TCP), mass, enable output and a body: solids from the flange to the TCP, its working
end among them (robot.toolbody). The file is checked whole when it loads (tool numbers and enable
outputs unique, inputs in range, bodies reaching their TCPs; the home pose against a robot's
limits by check_cell_for_robot). Values the source does not give are listed in `provisional`,
and a run's report repeats every provisional value it used. See robot/cells/paper_cell.toml.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import trimesh

from robot.cell_measured import Measured, check_measured, parse_measured
from robot.cellfields import mesh_file, name_of, number, numbers, pose, table_keys, whole
from robot.cells import CELLS_DIR, builtin_cells
from robot.exceptions import InputError
from robot.model import RobotModel
from robot.poses import pose_vector
from robot.toolbody import BodySolid, body_from_toml, body_volume
from robot.toolchange import ToolChange

TOOL_KINDS = ("extruder", "laser", "ink", "spindle", "probe", "scanner")
SHAPES = ("box", "cylinder", "mesh")
MAX_CELL_BYTES = 1024 * 1024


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
    TCP), mass (kg), enable output (None: none), body (solids in the flange frame from the flange
    to the TCP, the working end among them: robot.toolbody) and the centre of mass com_mm (3,) in
    the flange frame (default: the body's centroid)."""

    name: str
    kind: str
    h: int
    tcp: np.ndarray
    mass_kg: float
    output: int | None
    body: tuple[BodySolid, ...]
    com_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def working_end(self) -> tuple[BodySolid, ...]:
        """The solids that may touch what the tool works on (nozzle, pen tip, cutter flutes)."""
        return tuple(s for s in self.body if s.working)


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
    measured: tuple[Measured, ...] = ()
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

    def measurable(self) -> dict[str, tuple[float, ...]]:
        """The values robohm calibrate can measure, by key (robot.cell_measured): table.height (mm),
        table.extent (xmin, xmax, ymin, ymax mm), tools.<name>.tcp (flange -> TCP mm), tools.<name>.axis
        (the TCP's z in the flange frame) and fixtures.<name>.frame (a box's pose: x, y, z mm, Rz, Ry, Rx deg)."""
        out: dict[str, tuple[float, ...]] = {"table.height": (self.table_top_z,), "table.extent": self.table_xy}
        for t in self.tools.values():
            out[f"tools.{t.name}.tcp"] = tuple(float(v) for v in t.tcp[:3, 3])
            out[f"tools.{t.name}.axis"] = tuple(float(v) for v in t.tcp[:3, 2])
        for f in self.fixtures:
            if f.shape == "box":
                out[f"fixtures.{f.name}.frame"] = tuple(float(v) for v in pose_vector(f.T)[0])
        return out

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


def read_cell_data(name_or_path: str | Path) -> tuple[dict, Path]:
    """The parsed TOML of a built-in cell by name or a cell file, and its path; InputError when it
    is missing, too large or not TOML."""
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
    return data, path


def load_cell(name_or_path: str | Path) -> Cell:
    """A built-in cell by name (robot/cells/<name>.toml) or a cell TOML file."""
    data, path = read_cell_data(name_or_path)
    cell = cell_from_mapping(data, str(path), path.parent)
    entries = [e for kind in ("fixture", "keepout") for e in data.get(kind, [])]
    for tool in data.get("tool", []):
        body = tool.get("body", [])
        entries += [body] if isinstance(body, dict) else body
    meshes = [
        (path.parent / str(e.get("file"))).resolve()
        for e in entries
        if isinstance(e, dict) and e.get("shape") == "mesh"
    ]
    return replace(cell, files=(path, *meshes))


def check_cell_for_robot(cell: Cell, robot: RobotModel) -> None:
    """InputError naming the cell file and key where the cell does not fit the robot: the tool
    change's home pose must lie inside the joint limits (checked whether or not a program changes tools)."""
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    home = np.asarray(cell.tool_change.home_deg, dtype=float)
    for j in np.flatnonzero((home < lo) | (home > hi)):
        raise InputError(
            f"{cell.source}: [tool_change] home_deg J{j + 1} = {home[j]:g} deg lies outside {robot.name}'s "
            f"limits {lo[j]:g}..{hi[j]:g} deg: the tool change would drive the arm past its limit"
        )


_TOP = {
    "name",
    "provisional",
    "measured",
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
_CHANGE = {"mode", "confirm_input", "program", "home_deg", "seconds"}


def _solid(table, where: str, folder: Path, default_name: str | None = None) -> Solid:
    t = table_keys(table, _SOLID, where)
    name = name_of(t, where) if "name" in t or default_name is None else default_name
    shape = t.get("shape", "box")
    if shape not in SHAPES:
        raise InputError(f"{where}: shape = {shape!r}: expected one of {', '.join(SHAPES)}")
    T = pose(t, where)
    if shape == "box":
        return Solid(name, shape, T, numbers(t, "size", 3, where, lo=0.1, hi=20000))
    if shape == "cylinder":
        return Solid(
            name,
            shape,
            T,
            (number(t, "radius", where, lo=0.1, hi=10000), number(t, "height", where, lo=0.1, hi=20000)),
        )
    return Solid(name, shape, T, (), mesh_file(t, where, folder))


def _tool(table, where: str, folder: Path) -> Tool:
    t = table_keys(table, _TOOL, where)
    name = name_of(t, where)
    kind = t.get("kind")
    if kind not in TOOL_KINDS:
        raise InputError(f"{where}: kind = {kind!r}: expected one of {', '.join(TOOL_KINDS)}")
    h = whole(t, "h", where, 1, 999)
    tcp = pose(t, where)
    body = body_from_toml(t.get("body"), name, tcp, where, folder)
    com = numbers(t, "com_mm", 3, where, lo=-5000.0, hi=5000.0) if "com_mm" in t else tuple(body_volume(body)[1])
    return Tool(
        name,
        kind,
        h,
        tcp,
        number(t, "mass_kg", where, lo=0.0, hi=2000),
        whole(t, "output", where, 1, 2048, optional=True),
        body,
        tuple(float(v) for v in com),
    )


def cell_from_mapping(data: dict, where: str = "<memory>", folder: Path = Path(".")) -> Cell:
    """Build and validate a Cell from a parsed cell TOML mapping (see robot/cells/paper_cell.toml)."""
    table_keys(data, _TOP, where)
    name = name_of(data, where)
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
        tool = _tool(e, f"{where}: [[tool]] {k + 1}", folder)
        if tool.name in tools:
            raise InputError(f"{where}: two tools are called {tool.name!r}")
        same = [t.name for t in tools.values() if t.h == tool.h]
        if same:
            raise InputError(
                f"{where}: tools {same[0]!r} and {tool.name!r} both have h = {tool.h} (tool numbers "
                "must differ: the controller tells tools apart by H=)"
            )
        wired = [t.name for t in tools.values() if tool.output is not None and t.output == tool.output]
        if wired:
            raise InputError(
                f"{where}: tools {wired[0]!r} and {tool.name!r} both switch on output {tool.output} (each tool "
                "needs its own enable output: switching one on would switch the other on too)"
            )
        tools[tool.name] = tool
    change = table_keys(data.get("tool_change", {}), _CHANGE, f"{where}: [tool_change]")
    mode = change.get("mode", "pause")
    if mode not in ("pause", "callp"):
        raise InputError(f"{where}: [tool_change] mode = {mode!r}: expected pause or callp")
    tc = ToolChange(
        mode,
        whole(change, "confirm_input", f"{where}: [tool_change]", 1, 2048, default=20),
        whole(change, "program", f"{where}: [tool_change]", 0, 9999, optional=True),
        numbers(change, "home_deg", 6, f"{where}: [tool_change]", default=ToolChange.home_deg, lo=-360, hi=360),
        number(change, "seconds", f"{where}: [tool_change]", default=ToolChange.seconds, lo=0.0, hi=86400.0),
    )
    if mode == "callp" and tc.program is None:
        raise InputError(f'{where}: [tool_change] mode = "callp" needs program = <the tool-change program number>')
    prov = data.get("provisional", [])
    if not isinstance(prov, list) or not all(isinstance(p, str) for p in prov):
        raise InputError(f"{where}: provisional must be a list of strings (the values the source does not give)")
    cell = Cell(
        name,
        where,
        table,
        solids["fixture"],
        solids["keepout"],
        tools,
        tc,
        tuple(prov),
        parse_measured(data.get("measured", []), where),
        number(data, "min_clearance_mm", where, default=20.0, lo=0.0, hi=1000),
        number(data, "plate_tolerance_mm", where, default=5.0, lo=0.0, hi=100),
    )
    check_measured(cell.measured, cell.provisional, cell.measurable(), where)
    return cell
