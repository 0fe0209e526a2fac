"""`robohm post`, `robohm verify` and `robohm screw`: file handling around postproc/."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from pipeline.outputs import atomic_dir
from pipeline.report.previews import plt, save_figure
from pipeline.stages import cell_checks, path_tools
from postproc.gcode import extruder_gcode, screw_machining_gcode
from postproc.motion_csv import motion_csv_texts, read_motion_csv
from postproc.nachi import program_texts, raise_unless_passed
from postproc.post import write_texts
from postproc.screw import Melt, Screw
from postproc.settings import ExtruderSettings, MachiningSettings, NachiSettings, VerifySettings
from postproc.verify import VerifyReport, verify
from robot.cell import Cell
from robot.exceptions import InputError
from robot.model import RobotModel
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT, Toolpath, load_toolpath

#: Controller formats `robohm post` writes.
CONTROLLERS = ("nachi", "csv")


def post_toolpath(
    model: RobotModel,
    path: Toolpath,
    out_dir: str | Path,
    settings: NachiSettings,
    at: list[float] | None = None,
    extruder: ExtruderSettings | None = None,
    screw: Screw | None = None,
    controller: str = "nachi",
    cell: Cell | None = None,
    tool: str | None = None,
) -> tuple[list[Path], VerifyReport]:
    """Place (if `at` is given), write and verify the robot program (NACHI, or a motion list with
    controller "csv"); extruder G-code for deposits. With a cell: each kind of work on its cell tool
    (`tool` names the one for a path of one kind), tool changes, collisions with the cell."""
    if controller not in CONTROLLERS:
        raise InputError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {controller!r}")
    if path.frame == "part":
        if at is None:
            raise InputError(
                "the toolpath is in the part frame: give --at X Y Z RZ RY RX (mm, deg) to place it in the robot's frame"
            )
        path = path.transformed(pose_matrix(np.asarray(at, dtype=float))[0], frame="base")
    elif at is not None:
        raise InputError("the toolpath is already in the robot's frame: drop --at")
    out_dir = Path(out_dir)
    tools = path_tools(cell, path, tool) if cell is not None else None
    change = cell.tool_change if cell is not None else None
    vs = VerifySettings(**cell_checks(cell, model)) if cell is not None else VerifySettings(tools=(settings.tool,))
    with atomic_dir(out_dir) as tmp:
        if controller == "nachi":
            texts, _, _ = program_texts(model, path, settings, verify_settings=vs, tools=tools, change=change)
        else:
            texts, report, _ = motion_csv_texts(
                model,
                path,
                verify_settings=vs,
                tool=settings.tool,
                joint_speed_pct=settings.joint_speed_pct,
                name=settings.job or "toolpath",
                tools=tools,
                change=change,
            )
            raise_unless_passed(report, "the motion list")
        files = write_texts(texts, tmp)
        # what ships is what was verified: the files as written, read back from disk
        shipped = files if controller == "nachi" else [read_motion_csv(f) for f in files]
        report = verify_shipped(shipped, model, path, vs, "the written programs")
        names = [f.name for f in files]
        extruding = tools is None or DEPOSIT not in tools or cell.tool(tools[DEPOSIT].name).kind == "extruder"
        if (path.kind == DEPOSIT).any() and extruding:  # a laser or ink tool deposits without the screw
            w = float(path.meta.get("track_width_mm", 0.0))
            h = float(path.meta.get("layer_height_mm", 0.0))
            if not (w > 0 and h > 0):
                raise InputError(
                    "the toolpath does not say its track width and layer height (meta "
                    "track_width_mm / layer_height_mm): cannot size the extruder's flow"
                )
            (tmp / "extruder.gcode").write_text(
                extruder_gcode(path, w, h, screw or Screw(), extruder or ExtruderSettings(), job=settings.job),
                encoding="ascii",
            )
            names.append("extruder.gcode")
        (tmp / "verification.txt").write_text(report.summary() + "\n", encoding="utf-8")
        names.append("verification.txt")
    return [out_dir / n for n in names], report


def verify_shipped(files: list, model: RobotModel, planned, settings: VerifySettings, what: str) -> VerifyReport:
    """Verify program files as they are on disk (the bytes that will ship: paths of NACHI programs,
    or MoveTables read from the files); the VerifyReport, or
    VerificationError / NotVerifiedError unless it PASSED."""
    report = verify(list(files), model, planned=planned, settings=settings)
    raise_unless_passed(report, what)
    return report


def verify_files(
    model: RobotModel, files: list[str], planned: str | None = None, settings: VerifySettings | None = None
) -> VerifyReport:
    """Verify program files: NACHI programs, or motion lists (.csv), optionally against a planned toolpath file."""
    for f in files:
        if not Path(f).is_file():
            raise InputError(f"{f}: no such file")
    plan = load_toolpath(planned) if planned else None
    programs = [read_motion_csv(Path(f)) if Path(f).suffix.lower() == ".csv" else Path(f) for f in files]
    return verify(programs, model, planned=plan, settings=settings)


def screw_outputs(
    out_dir: str | Path, screw: Screw, machining: MachiningSettings, extruder: ExtruderSettings
) -> list[Path]:
    """Machining G-code of the screw, an example extruder program, the flow table and curve."""
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as tmp:
        (tmp / "screw_machining.gcode").write_text(screw_machining_gcode(screw, machining), encoding="ascii")
        # Paper II's test path: 100 x 100 x 30 mm, 10 mm layers, 20 mm track, 0.3 overlap, at 20 mm/s
        path = block_toolpath((100, 100, 30), 10.0, 20.0, 0.3, deposit_speed=20.0)
        (tmp / "example_extruder.gcode").write_text(
            extruder_gcode(path, 20.0, 10.0, screw, extruder, job="example: 100x100x30 mm block, 20 mm track"),
            encoding="ascii",
        )
        rpm = np.arange(10.0, 301.0, 10.0)
        pressures = (0.0, 10e6, extruder.head_pressure)
        table = {f"{p / 1e6:g} MPa": np.round(screw.flow(rpm, p), 3).tolist() for p in pressures}
        bare = {f"{p / 1e6:g} MPa": np.round(screw.flow(rpm, p, shaped=False), 3).tolist() for p in pressures}
        f_d, f_p = screw.shape_factors()
        doc = {
            "screw": asdict(screw),
            "melt": asdict(Melt()),
            "rpm": rpm.tolist(),
            "flow_mm3_s": table,
            "flow_without_shape_factors_mm3_s": bare,
            "assumptions": {
                "shape_factors": {"F_d": f_d, "F_p": f_p, "source": "Tadmor & Gogos eqs 6.3-19/20"},
                "channel_width_mm": screw.channel_width(),
                "flight_width_mm": screw.flight_width,
                "mu_inf_pa_s": Melt().mu_inf,
                "head_pressure_mpa": extruder.head_pressure / 1e6,
                "model": "isothermal metering section, one shear rate V_b/H, no flight leakage, full channel",
            },
        }
        (tmp / "screw.json").write_text(json.dumps(doc, indent=1, sort_keys=True), encoding="utf-8")
        _flow_plot(tmp / "screw_flow.png", screw, rpm, pressures)
        names = sorted(p.name for p in tmp.iterdir())
    return [out_dir / n for n in names]


def _flow_plot(out: Path, screw: Screw, rpm: np.ndarray, pressures) -> None:
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    f_d, f_p = screw.shape_factors()
    for i, p in enumerate(pressures):
        colour = f"C{i}"
        ax.plot(rpm, screw.flow(rpm, p) / 1000.0, color=colour, label=f"{p / 1e6:g} MPa, with shape factors")
        ax.plot(rpm, screw.flow(rpm, p, shaped=False) / 1000.0, "--", color=colour, label=f"{p / 1e6:g} MPa, bare")
    ax.set_xlabel("screw speed [rpm]")
    ax.set_ylabel("melt output [cm³/s]")
    ax.set_title(
        f"metering-section output, D {screw.diameter:.1f} mm, LDPE (Carreau); F_d {f_d:.3f}, F_p {f_p:.3f}, "
        f"flight {screw.flight_width:.1f} mm",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out)
