"""job.toml: the schema, its validation and the reference page generated from it.

Every key has a type, a unit, a default and a line of documentation. Unknown keys are
errors; paths must stay inside the job folder; input files have size limits.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.settings import BINDINGS, job_default
from postproc.nachi_parse import MAX_IO
from postproc.settings import FIRMWARE
from robot.cells import builtin_cells
from robot.choices import METRICS, UNITS
from robot.evaluate import MAX_EVALUATIONS
from robot.exceptions import InputError
from robot.model import builtin_robots
from slicing.bead import zero_void_overlap
from slicing.fonts import FONT_ALIASES
from slicing.limits import MAX_LAYERS, MAX_PATH_POINTS

#: The default of a key bound to a postproc settings field (pipeline.settings.BINDINGS): that field's default.
BOUND = ...
MAX_INPUT_BYTES = 512 * 1024 * 1024
MAX_JOB_TOML_BYTES = 1024 * 1024
JOB_NAME = re.compile(r"[^\x00-\x1f\x7f]{1,64}")


@dataclass(frozen=True)
class Key:
    """One job.toml key: kind ("float", "int", "str", "bool", "floats", "path", "choice"),
    default (None: optional with no default), unit, doc; for "floats" the length (0: any),
    for "choice" the choices; positive / nonneg / range bounds for numbers."""

    kind: str
    default: Any
    unit: str
    doc: str
    length: int = 0
    choices: tuple = ()
    positive: bool = False
    nonneg: bool = False
    lo: float | None = None
    hi: float | None = None
    auto: bool = False  # the string "auto" is allowed too (resolved by the cross-checks)


SCHEMA: dict[str, dict[str, Key]] = {
    "job": {
        "name": Key("str", None, "", "job name used in program headers and the report (default: the folder name)"),
        "description": Key("str", "", "", "free text shown at the top of the report"),
    },
    "model": {
        "file": Key("path", None, "", "part model in the job folder: STEP/STP, STL, OBJ, PLY, 3MF or GLB"),
        "units": Key(
            "choice", None, "", "length unit of the model file when it does not say", choices=("mm", "m", "inch")
        ),
        "text": Key("str", None, "", "text to write instead of a model file (several lines with \\n)"),
        "font": Key(
            "str",
            "dejavu-sans",
            "",
            "font for text: an alias (dejavu-sans, noto-sans-cjk-sc, ...) or a font file in the job folder",
        ),
        "height_mm": Key("float", 20.0, "mm", "text cap height", lo=0.1, hi=5000.0),
        "depth_mm": Key("float", 1.0, "mm", "text extrusion depth", lo=0.01, hi=1000.0),
        "line_gap": Key("float", 1.5, "cap heights", "baseline-to-baseline distance of text lines", lo=0.5, hi=20.0),
        "block_mm": Key(
            "floats",
            None,
            "mm",
            "a parametric block [x, y, z] instead of a model (Papers I/II test parts)",
            length=3,
            lo=0.01,
            hi=10000.0,
        ),
        "multi_axis": Key(
            "bool",
            False,
            "",
            "split the part into support-free subparts with their own build directions "
            "and machine each (Paper IV); the part frame is then the plan's (base face on z = 0)",
        ),
    },
    "process": {
        "kind": Key(
            "choice",
            "deposit",
            "",
            "what the tool does along the path (machine: the part's volume milled away from its top, layer by layer)",
            choices=("deposit", "ink", "machine"),
        ),
        "tool": Key(
            "str",
            None,
            "",
            "the cell tool the work uses (default by kind: deposit -> extruder, ink -> ink, machine -> spindle)",
        ),
        "machine_tool": Key("str", "spindle", "", "multi-axis jobs: the cell tool that machines"),
        "max_overhang_deg": Key(
            "float",
            45.0,
            "deg",
            "downward faces steeper than this from vertical need support (planar jobs)",
            lo=0.0,
            hi=89.0,
        ),
        "allow_overhang": Key(
            "bool", False, "", "overhangs beyond max_overhang_deg are a report warning, not a failure"
        ),
        "layer_height_mm": Key("float", 1.0, "mm", "layer height", lo=0.01, hi=100.0),
        "track_width_mm": Key("float", 2.0, "mm", "track (bead) width", lo=0.05, hi=200.0),
        "overlap": Key(
            "float",
            0.3,
            "",
            'overlap between neighbouring tracks, 0..0.9, or "auto": the overlap that leaves no voids for the bead',
            lo=0.0,
            hi=0.9,
            auto=True,
        ),
        "bead_shape": Key(
            "choice",
            "round",
            "",
            "the bead's cross-section for the void estimate: round (an ellipse, Paper V eq 3) or flat (a "
            "rectangle with round sides)",
            choices=("round", "flat"),
        ),
        "angles_deg": Key("floats", [0.0, 90.0], "deg", "raster angle per layer, cycled", lo=-360.0, hi=360.0),
        "perimeters": Key("int", 0, "", "inset contour passes before the raster", lo=0, hi=100),
        "speed_mm_s": Key("float", 10.0, "mm/s", "TCP speed while working", lo=0.01, hi=2000.0),
        "travel_speed_mm_s": Key("float", 50.0, "mm/s", "TCP speed of travel moves", lo=0.01, hi=2000.0),
        "clearance_mm": Key("float", 5.0, "mm", "lift for travel moves between runs", lo=0.0, hi=1000.0),
        "travel_clearance_mm": Key(
            "float",
            5.0,
            "mm",
            "a travel between islands, layers or subparts passes at least this far above the part as built and "
            "the cell's fixtures and keep-outs (lifted over them where the straight move would not)",
            lo=0.0,
            hi=1000.0,
        ),
    },
    "robot": {
        "model": Key("str", "nachi_sc300f02", "", "built-in robot name, or a robot TOML file in the job folder"),
    },
    "cell": {
        "file": Key(
            "str", "paper_cell", "", "the cell: a built-in name (paper_cell) or a cell TOML file in the job folder"
        ),
    },
    "placement": {
        "transform": Key(
            "floats",
            None,
            "mm, deg",
            "fixed placement of the part frame in the robot frame [x, y, z, Rz, Ry, Rx]; "
            "without it the placement is searched",
            length=6,
            lo=-10000.0,
            hi=10000.0,
        ),
        "region": Key(
            "floats",
            [-500.0, 500.0, -1800.0, -1200.0, 800.0, 1400.0],
            "mm",
            "search region [xmin, xmax, ymin, ymax, zmin, zmax] of the part frame's origin",
            length=6,
            lo=-10000.0,
            hi=10000.0,
        ),
        "step_mm": Key("float", 100.0, "mm", "search grid step (then two local refinements)", lo=1.0, hi=5000.0),
        "angles_deg": Key(
            "floats",
            [0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0, 210.0, 240.0, 270.0, 300.0, 330.0],
            "deg",
            "rotations about z tried",
            lo=-360.0,
            hi=360.0,
        ),
        "weight_accuracy": Key("float", 1.0, "", "objective weight of the accuracy value (Paper I)", lo=0.0, hi=1000.0),
        "weight_stiffness": Key(
            "float", 1.0, "", "objective weight of the largest TCP deflection (Paper II)", lo=0.0, hi=1000.0
        ),
        "weight_margin": Key("float", 0.25, "", "objective weight of the joint-limit margin", lo=0.0, hi=1000.0),
        "weight_singularity": Key("float", 0.25, "", "objective weight of the singularity margin", lo=0.0, hi=1000.0),
        "load_n": Key(
            "float",
            None,
            "N",
            "downward load at the TCP for the deflection term (default: the job's tool's mass x 9.81)",
            lo=0.0,
            hi=100000.0,
        ),
        "on": Key(
            "choice",
            "table",
            "",
            "table: the part's base rests on the build plate (or the measured surface), searched over x, y "
            "and the rotation; free: anywhere in region (the report says so)",
            choices=("table", "free"),
        ),
        "x_ref": Key(
            "floats", BOUND, "", "tool x axis reference (projected off the tool axis)", length=3, lo=-1.0, hi=1.0
        ),
        "compensate_deflection": Key(
            "bool",
            BOUND,
            "",
            "program targets whose pose, bent by the tool's weight on the robot's joint stiffnesses, is the plan "
            "(identify the stiffnesses first: robohm identify-stiffness)",
        ),
    },
    "accuracy": {
        "metric": Key(
            "choice",
            "physical",
            "",
            "accuracy value of the placement search (Paper I eq 37): physical = mm-per-degree sensitivity "
            "weights over every move; paper = the sensitivity ranks as weights over the work moves inside a "
            "layer, the form that reproduces Paper I Table 7.1 (docs/fidelity.md)",
            choices=METRICS,
        ),
    },
    "measurement": {
        "probe_csv": Key(
            "path", None, "", "probe grid (x, y, z rows in [measurement] units, robot frame) of the surface to work on"
        ),
        "scan": Key(
            "path",
            None,
            "",
            "scan of the surface (.xyz/.csv/.ply/.pcd in [measurement] units, robot frame), fitted by a smoothing "
            "spline",
        ),
        "units": Key(
            "choice",
            "mm",
            "",
            "length unit of the probe grid and scan files (read as mm from then on)",
            choices=tuple(UNITS),
        ),
        "max_probe_deviation_mm": Key(
            "float",
            5.0,
            "mm",
            "a probe point further than this from the surface its 8 "
            "nearest neighbours give is refused (a mistyped or cut value)",
            lo=0.01,
            hi=1000.0,
        ),
        "probe_outliers": Key(
            "choice", "error", "", "what a probe point beyond max_probe_deviation_mm does", choices=("error", "warn")
        ),
        "max_scan_outlier_fraction": Key(
            "float",
            0.05,
            "",
            "refuse a scan when more of its points than this lie off the fitted surface",
            lo=0.0,
            hi=0.5,
        ),
        "max_marker_residual_mm": Key(
            "float",
            1.0,
            "mm",
            "stereo location fails when any marker is further than this from where the fitted part frame puts it",
            lo=0.01,
            hi=100.0,
        ),
        "surface_margin_mm": Key(
            "float", 0.0, "mm", "how far the path may run beyond the measured surface", lo=0.0, hi=1000.0
        ),
        "tilt_to_normal": Key("bool", False, "", "also turn the tool axis to the surface normal"),
        "stereo_left": Key("path", None, "", "left image of the stereo pair that locates the part"),
        "stereo_right": Key("path", None, "", "right image of the stereo pair"),
        "stereo_calibration": Key("path", None, "", "stereo calibration JSON (vision.stereo.StereoCalibration)"),
        "marker_layout": Key("path", None, "", "marker positions in the part frame: CSV rows id, x, y, z (mm)"),
        "marker_dictionary": Key("str", "DICT_4X4_50", "", "ArUco dictionary of the markers"),
    },
    "post": {
        "program_number": Key("int", BOUND, "", "NACHI program number 0..9999", lo=0, hi=9999),
        "chunk_steps": Key("int", BOUND, "steps", "steps per chunk program of long jobs", lo=10, hi=100000),
        "callp_style": Key("choice", BOUND, "", "CALLP operand form", choices=("plain", "bracket")),
        "joint_speed_pct": Key("float", BOUND, "%", "speed of joint moves, percent of maximum", lo=0.1, hi=100.0),
        "work_zone_mm": Key("float", BOUND, "mm", "blending zone inside work segments", lo=0.0, hi=100.0),
        "travel_zone_mm": Key("float", BOUND, "mm", "blending zone of travel moves", lo=0.0, hi=500.0),
        "prime_s": Key("float", BOUND, "s", "dwell after switching the tool on", lo=0.0, hi=60.0),
        "retract_s": Key("float", BOUND, "s", "dwell after switching the tool off", lo=0.0, hi=60.0),
        "extruder_ready_input": Key(
            "int", BOUND, "", "robot input waited for before each deposit segment (optional)", lo=1, hi=MAX_IO
        ),
        "screw_machining": Key("bool", False, "", "also write the G-code that machines the screw"),
        "screw_machining_mode": Key(
            "choice", BOUND, "", "rotary wrap (G1 X A Z) or helical (G2)", choices=("wrap", "helical")
        ),
        "screw_tool_number": Key("int", BOUND, "", "machining the screw: tool number", lo=0, hi=999),
        "screw_tool_diameter_mm": Key("float", BOUND, "mm", "machining the screw: cutter diameter", lo=0.5, hi=100.0),
        "screw_spindle_rpm": Key("float", BOUND, "rpm", "machining the screw: spindle speed", lo=1.0, hi=60000.0),
        "screw_feed_mm_min": Key("float", BOUND, "mm/min", "machining the screw: roughing feed", lo=1.0, hi=20000.0),
        "screw_depth_per_pass_mm": Key(
            "float", BOUND, "mm", "machining the screw: roughing depth of cut", lo=0.05, hi=50.0
        ),
        "date": Key("bool", False, "", "write the date into program headers (outputs are then not byte-identical)"),
    },
    "extruder": {
        "firmware": Key("choice", BOUND, "", "the extruder controller's G-code dialect", choices=tuple(FIRMWARE)),
        "mode": Key("choice", BOUND, "", "screw drive in the extruder G-code", choices=("spindle", "volumetric")),
        "zone_temps_c": Key("floats", BOUND, "deg C", "barrel zone temperatures (feed .. nozzle)", lo=1.0, hi=449.0),
        "head_pressure_mpa": Key(
            "float", BOUND, "MPa", "head pressure the screw works against (Paper V: 20 MPa)", lo=0.0, hi=100.0
        ),
        "enable_pin": Key(
            "int", BOUND, "", "extruder controller input wired to the robot's extruder output", lo=0, hi=255
        ),
        "retract_s": Key(
            "float", BOUND, "s", "screw reversed this long after each deposit segment (suck-back)", lo=0.0, hi=60.0
        ),
        "max_rpm": Key("float", BOUND, "rpm", "highest screw speed; a flow beyond it is refused", lo=1.0, hi=2000.0),
        "response_s": Key(
            "float", BOUND, "s", "the screw's melt-flow response time (first-order lag; provisional)", lo=0.001, hi=30.0
        ),
        "step_s": Key(
            "float", BOUND, "s", "screw steps in the G-code where the robot speeds up or slows", lo=0.005, hi=5.0
        ),
        "step_tolerance": Key(
            "float",
            BOUND,
            "",
            "a new screw step where the flow moves by this fraction of the cruise flow",
            lo=0.0,
            hi=0.5,
        ),
        "bead_edge_mm": Key(
            "float", BOUND, "mm", "length at each start and stop the bead's +-5 % check leaves out", lo=0.0, hi=1000.0
        ),
        "screw_diameter_mm": Key(
            "float", 50.8, "mm", "screw diameter (Paper V: 2 in); other proportions follow Paper V", lo=10.0, hi=500.0
        ),
    },
    "cnc": {
        "frame": Key(
            "choice",
            "part",
            "",
            "coordinates of machining.gcode: the part frame (base face centre, z up the build) or the table's",
            choices=("part", "table"),
        ),
        "spindle_rpm": Key("float", 8000.0, "rpm", "spindle speed of machining.gcode", lo=1.0, hi=60000.0),
    },
    "verify": {
        "joint_limit_margin_deg": Key(
            "float", BOUND, "deg", "every joint keeps this far inside its limits", lo=0.0, hi=30.0
        ),
        "max_tcp_speed_mm_s": Key("float", BOUND, "mm/s", "highest S= the robot may be commanded", lo=1.0, hi=10000.0),
        "min_wrist_deg": Key(
            "float", BOUND, "deg", "closest J5 may come to the wrist singularity (0/180 deg)", lo=0.0, hi=45.0
        ),
        "min_shoulder_mm": Key(
            "float",
            BOUND,
            "mm",
            "closest the wrist centre may come to the J1 axis (shoulder singularity)",
            lo=0.0,
            hi=1000.0,
        ),
        "min_elbow_deg": Key(
            "float", BOUND, "deg", "closest the elbow may come to stretched or folded", lo=0.0, hi=45.0
        ),
        "allow_singularities": Key(
            "bool", BOUND, "", "points within the singularity margins are warnings, not failures"
        ),
        "max_loaded_error_mm": Key(
            "float",
            BOUND,
            "mm",
            "with compensate_deflection: the loaded TCP (re-simulated under the tool's weight) stays this close "
            "to the plan",
            lo=0.001,
            hi=100.0,
        ),
    },
    "adapt": {
        "min_ratio": Key(
            "float", BOUND, "", "robohm adapt: thinnest commanded layer, per nominal height", lo=0.1, hi=1.0
        ),
        "max_ratio": Key(
            "float", BOUND, "", "robohm adapt: thickest commanded layer, per nominal height", lo=1.0, hi=3.0
        ),
        "converge_layers": Key(
            "int",
            BOUND,
            "layers",
            "the measured top error is taken out over this many layers",
            lo=1,
            hi=1000,
        ),
        "cell_mm": Key("float", BOUND, "mm", "height-map cell of the scanned top", lo=0.1, hi=1000.0),
        "max_deviation_mm": Key(
            "float",
            BOUND,
            "mm",
            "a scan point this close to the planned top is on the part",
            lo=0.01,
            hi=1000.0,
        ),
        "min_fitness": Key(
            "float",
            BOUND,
            "",
            "refuse a scan with fewer of its points over the part on it (another frame?)",
            lo=0.0,
            hi=1.0,
        ),
    },
    "limits": {
        "max_layers": Key("int", MAX_LAYERS, "", "refuse a part that needs more layers", lo=1, hi=1000000),
        "max_path_points": Key(
            "int", MAX_PATH_POINTS, "", "refuse a toolpath estimated to need more points", lo=1, hi=500000000
        ),
        "max_memory_gb": Key(
            "float",
            None,
            "GB",
            "stop the run (exit 2, naming the stage) once it holds more memory than this (resident); without it, "
            "once the machine has less than 3 % of its memory left",
            lo=0.1,
            hi=1e6,
        ),
        "max_placement_evaluations": Key(
            "int",
            MAX_EVALUATIONS,
            "",
            "refuse a placement search of more pose evaluations (candidates x path points)",
            lo=1,
            hi=10000000000,
        ),
    },
    "outputs": {
        "layer_previews": Key("choice", "none", "", "a picture per layer", choices=("none", "svg", "png")),
        "csv": Key("bool", False, "", "also write the toolpaths as CSV (toolpath_*.npz is always written)"),
        "json": Key("bool", False, "", "also write the toolpaths as JSON"),
        "track_width_check": Key(
            "bool",
            False,
            "",
            "block jobs: track spacing with Paper I's three joint-error groups at the placement (Fig 7.7)",
        ),
    },
}


#: Keys that moved to another section: the error names the new place.
MOVED = {
    ("post", "extruder_mode"): ("extruder", "mode"),
    ("post", "zone_temps_c"): ("extruder", "zone_temps_c"),
    ("post", "head_pressure_mpa"): ("extruder", "head_pressure_mpa"),
    ("post", "extruder_enable_pin"): ("extruder", "enable_pin"),
    ("post", "extruder_retract_s"): ("extruder", "retract_s"),
    ("post", "screw_diameter_mm"): ("extruder", "screw_diameter_mm"),
    ("post", "cnc_spindle_rpm"): ("cnc", "spindle_rpm"),
}

for _section, _key in BINDINGS:  # the bound keys' defaults are their settings fields' defaults
    SCHEMA[_section][_key] = replace(SCHEMA[_section][_key], default=job_default(_section, _key))
if any(k.default is BOUND for sec in SCHEMA.values() for k in sec.values()):
    raise RuntimeError("pipeline.job: a key marked BOUND has no binding in pipeline.settings.BINDINGS")


@dataclass(frozen=True)
class Job:
    """A validated job: its folder, the toml path and the values of every key (defaults filled)."""

    folder: Path
    toml: Path
    values: dict[str, dict[str, Any]] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()  # the --set SECTION.KEY=VALUE texts applied over job.toml

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.values[section]

    @property
    def name(self) -> str:
        return self["job"]["name"] or self.folder.resolve().name


def check_number(where: str, key: Key, v: Any) -> float:
    """v as the key's number (int or float), or InputError naming `where`, the value and the range."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where} = {v!r}: expected a number{f' ({key.unit})' if key.unit else ''}")
    if key.kind == "int" and not float(v).is_integer():
        raise InputError(f"{where} = {v!r}: expected a whole number")
    if key.positive and not v > 0:
        raise InputError(f"{where} = {v!r}: expected a positive number{f' ({key.unit})' if key.unit else ''}")
    if key.nonneg and v < 0:
        raise InputError(f"{where} = {v!r}: expected a number >= 0{f' ({key.unit})' if key.unit else ''}")
    if key.lo is not None and v < key.lo or key.hi is not None and v > key.hi:
        lo = "" if key.lo is None else f"{key.lo:g}"
        hi = "" if key.hi is None else f"{key.hi:g}"
        raise InputError(f"{where} = {v!r}: expected a value in {lo}..{hi}{f' {key.unit}' if key.unit else ''}")
    return int(v) if key.kind == "int" else float(v)


def resolve_inside(folder: Path, rel: str, where: str) -> Path:
    """A path from job.toml, relative to and inside the job folder, that exists and is not too large."""
    p = Path(rel)
    if p.is_absolute():
        raise InputError(f"{where} = {rel!r}: expected a path relative to the job folder, not an absolute path")
    full = (folder / p).resolve()
    if not full.is_relative_to(folder.resolve()):
        raise InputError(f"{where} = {rel!r}: the path leaves the job folder")
    if not full.is_file():
        raise InputError(f"{where} = {rel!r}: no such file in {folder}")
    if full.stat().st_size > MAX_INPUT_BYTES:
        raise InputError(f"{where} = {rel!r}: larger than {MAX_INPUT_BYTES // 2**20} MB")
    return full


def _value(folder: Path, where: str, key: Key, v: Any) -> Any:
    if key.auto and v == "auto":
        return v
    if key.kind in ("float", "int"):
        return check_number(where, key, v)
    if key.kind == "bool":
        if not isinstance(v, bool):
            raise InputError(f"{where} = {v!r}: expected true or false")
        return v
    if key.kind == "str":
        if not isinstance(v, str):
            raise InputError(f"{where} = {v!r}: expected a string")
        return v
    if key.kind == "choice":
        if v not in key.choices:
            raise InputError(f"{where} = {v!r}: expected one of {', '.join(map(repr, key.choices))}")
        return v
    if key.kind == "floats":
        if not isinstance(v, list) or (key.length and len(v) != key.length) or not v:
            n = f"{key.length} numbers" if key.length else "a non-empty list of numbers"
            raise InputError(f"{where} = {v!r}: expected {n}{f' ({key.unit})' if key.unit else ''}")
        item = Key("float", None, key.unit, "", positive=key.positive, lo=key.lo, hi=key.hi)
        return [check_number(f"{where}[{i}]", item, x) for i, x in enumerate(v)]
    if key.kind == "path":
        if not isinstance(v, str) or not v:
            raise InputError(f"{where} = {v!r}: expected a file name in the job folder")
        return resolve_inside(folder, v, where)
    raise AssertionError(key.kind)


def did_you_mean(word: str, choices) -> str:
    """' (did you mean 'x'?)' for the closest of `choices` (difflib), else ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    if not close:  # a key written without its unit suffix, e.g. "track_width" for track_width_mm
        close = [c for c in choices if c.startswith(word) or word.startswith(c)][:1]
    return f" (did you mean {close[0]!r}?)" if close else ""


def job_toml(path: str | Path) -> tuple[Path, Path]:
    """(folder, job.toml) of a job given as its folder or as its job.toml file."""
    path = Path(path)
    if path.is_file() and path.name == "job.toml":
        return path.parent, path
    if path.is_file():
        raise InputError(f"{path}: expected a job folder or its job.toml, not another file")
    return path, path / "job.toml"


def parse_override(text: str) -> tuple[str, str, Any]:
    """(section, key, value) of a --set SECTION.KEY=VALUE; the value read as TOML (a bare word as a string)."""
    name, eq, raw = text.partition("=")
    section, dot, key = name.strip().partition(".")
    if not eq or not dot or not section or not key:
        raise InputError(f"--set {text!r}: expected SECTION.KEY=VALUE (e.g. process.layer_height_mm=0.5)")
    raw = raw.strip()
    where = f"--set {name.strip()}"
    control = next((c for c in raw if ord(c) < 32 or ord(c) == 127), None)
    if control is not None:
        raise InputError(
            f"{where}: the value holds a control character ({control!r}); a line break in a text is written "
            'as \\n inside quotes (e.g. model.text="AB\\nCD")'
        )
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError as exc:
        if raw[:1] in "\"'[{":  # meant as a TOML string, array or table: a typo, not a bare word
            raise InputError(f"{where}: {raw[:60]!r} is not a TOML value ({exc})") from None
        value = raw  # a bare word: a font alias, a file name, a choice
    except RecursionError:
        raise InputError(f"{where}: the value is nested too deeply to read") from None
    return section, key.strip(), value


def load_job(folder: str | Path, overrides: tuple[str, ...] | list[str] = ()) -> Job:
    """Read and validate JOB_DIR/job.toml (the folder or its job.toml given), with --set overrides
    SECTION.KEY=VALUE applied over it; InputError names the file (or --set), key, value and expectation."""
    folder, toml = job_toml(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a job folder (no such directory)")
    if not toml.is_file():
        raise InputError(f"{toml}: missing (a job folder holds a job.toml)")
    if toml.stat().st_size > MAX_JOB_TOML_BYTES:
        raise InputError(f"{toml}: larger than 1 MB")
    try:
        data = tomllib.loads(toml.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{toml}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{toml}: invalid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{toml}: nested too deeply to be a job file") from None
    set_by: dict[tuple[str, str], str] = {}  # (section, key) -> where an override came from
    for text in overrides:
        section, key, value = parse_override(text)
        if not isinstance(data.get(section, {}), dict):
            raise InputError(f"{toml}: '{section}' must be a table [{section}]")
        data.setdefault(section, {})[key] = value
        set_by[(section, key)] = "--set"
    values: dict[str, dict[str, Any]] = {}
    for section in data:
        if section not in SCHEMA:
            where = "--set" if any(s == section for s, _ in set_by) else str(toml)
            raise InputError(
                f"{where}: unknown section [{section}]{did_you_mean(section, SCHEMA)} "
                f"(expected one of: {', '.join(SCHEMA)})"
            )
        if not isinstance(data[section], dict):
            raise InputError(f"{toml}: '{section}' must be a table [{section}]")
    for section, keys in SCHEMA.items():
        given = data.get(section, {})
        for k in given:
            origin = set_by.get((section, k), str(toml))
            if (section, k) in MOVED:
                new_section, new_key = MOVED[(section, k)]
                raise InputError(f"{origin}: [{section}] {k} has moved: write it as [{new_section}] {new_key}")
            if k not in keys:
                raise InputError(f"{origin}: unknown key [{section}] {k}{did_you_mean(k, keys)}")
        values[section] = {}
        for k, key in keys.items():
            where = f"{set_by.get((section, k), str(toml))}: [{section}] {k}"
            values[section][k] = _value(folder, where, key, given[k]) if k in given else key.default
    _cross_checks(toml, folder, values)
    return Job(folder, toml, values, tuple(overrides))


def _cross_checks(toml: Path, folder: Path, v: dict[str, dict[str, Any]]) -> None:
    m = v["model"]
    sources = [k for k in ("file", "text", "block_mm") if m[k] is not None]
    if len(sources) != 1:
        raise InputError(
            f"{toml}: [model] needs exactly one of file, text or block_mm (got {', '.join(sources) or 'none'})"
        )
    if m["text"] is not None and not m["text"].strip():
        raise InputError(f"{toml}: [model] text is empty")
    meas = v["measurement"]
    if meas["probe_csv"] is not None and meas["scan"] is not None:
        raise InputError(f"{toml}: [measurement] give probe_csv or scan, not both")
    stereo = [meas[k] is not None for k in ("stereo_left", "stereo_right", "stereo_calibration", "marker_layout")]
    if any(stereo) and not all(stereo):
        raise InputError(
            f"{toml}: [measurement] stereo location needs stereo_left, stereo_right, stereo_calibration "
            "and marker_layout together"
        )
    r = v["placement"]["region"]
    if not (r[0] <= r[1] and r[2] <= r[3] and r[4] <= r[5]):
        raise InputError(
            f"{toml}: [placement] region = {r}: expected [xmin, xmax, ymin, ymax, zmin, zmax] with min <= max"
        )
    x_ref = v["placement"]["x_ref"]
    if not sum(c * c for c in x_ref) > 1e-12:
        raise InputError(
            f"{toml}: [placement] x_ref = {list(x_ref)}: the tool's x reference must be a direction, not zero "
            "(e.g. [1, 0, 0])"
        )
    p = v["process"]
    if p["overlap"] == "auto":  # the overlap whose beads leave no voids (Paper V eq 3)
        p["overlap"] = round(zero_void_overlap(p["track_width_mm"], p["layer_height_mm"], p["bead_shape"]), 6)
        p["overlap_auto"] = True
    name = v["job"]["name"]
    if name is not None and not JOB_NAME.fullmatch(name):
        raise InputError(
            f"{toml}: [job] name = {name!r}: expected 1 to 64 printable characters (no newline or control character)"
        )
    # every path resolves inside the job folder, whatever its suffix; only built-in names are not paths
    robot = v["robot"]["model"]
    if robot not in builtin_robots():
        v["robot"]["model"] = str(
            resolve_inside(
                folder, robot, f"{toml}: [robot] model (a built-in name: {', '.join(builtin_robots())}, or a file)"
            )
        )
    cell = v["cell"]["file"]
    if cell not in builtin_cells():
        v["cell"]["file"] = str(
            resolve_inside(
                folder, cell, f"{toml}: [cell] file (a built-in name: {', '.join(builtin_cells())}, or a file)"
            )
        )
    font = m["font"]
    if font not in FONT_ALIASES:
        file, _, idx = font.partition("#")
        if idx and not idx.isdigit():
            raise InputError(f"{toml}: [model] font = {font!r}: expected FILE or FILE#N with N a face number")
        m["font"] = str(
            resolve_inside(folder, file, f"{toml}: [model] font (an alias: {', '.join(FONT_ALIASES)}, or a font file)")
        ) + (f"#{idx}" if idx else "")


def toml_value(v: Any) -> str:
    """One TOML value: a bool, number, string (JSON escapes are TOML's too) or list of them."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if v != int(v) or abs(v) >= 1e16 else f"{v:.1f}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return json.dumps(str(v), ensure_ascii=False)


def reference_markdown() -> str:
    """The job.toml reference page, generated from SCHEMA."""
    out = [
        "# job.toml reference",
        "",
        "Generated from `pipeline/job.py` (`robohm job-reference`). Unknown sections and keys are errors;",
        "paths are relative to the job folder and must stay inside it.",
        "",
    ]
    for section, keys in SCHEMA.items():
        out += [f"## [{section}]", "", "| key | type | unit | default | meaning |", "| --- | --- | --- | --- | --- |"]
        for k, key in keys.items():
            kind = key.kind if key.kind != "choice" else " / ".join(key.choices)
            if key.kind == "floats":
                kind = f"{key.length} numbers" if key.length else "list of numbers"
            default = "—" if key.default is None else f"`{toml_value(key.default)}`"
            out.append(f"| `{k}` | {kind} | {key.unit or ''} | {default} | {key.doc} |")
        out.append("")
    return "\n".join(out)
