"""`robohm screw`'s files: the progressive screw's machining G-code (Paper V), an example extruder
program, and the screw's flow table and curve (mm³/s against rpm and head pressure)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from pipeline.outputs import atomic_dir
from pipeline.report.plotting import plt, save_figure
from postproc.gcode import extruder_gcode, screw_machining_gcode
from postproc.screw import Melt, Screw
from postproc.settings import ExtruderSettings, MachiningSettings
from slicing.parametric import block_toolpath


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
