"""The post-processor's and verifier's settings from job.toml, in one place, with one set of defaults.

Each job.toml key that sets a field of a postproc dataclass is bound to it here (with the
scale between the job's unit and the field's). The job schema takes its defaults from these
fields, so a default lives in exactly one place: the dataclass.
"""

from __future__ import annotations

from dataclasses import MISSING, fields
from typing import Any, Mapping

from postproc.settings import (
    CellSignals,
    ExtruderSettings,
    MachiningSettings,
    MotionSettings,
    NachiSettings,
    VerifySettings,
)
from vision.adapt_settings import AdaptSettings

#: (job.toml section, key) -> (settings class, field, field value per job value).
BINDINGS: dict[tuple[str, str], tuple[type, str, float]] = {
    ("post", "program_number"): (NachiSettings, "number", 1.0),
    ("post", "chunk_steps"): (NachiSettings, "chunk_steps", 1.0),
    ("post", "callp_style"): (NachiSettings, "callp_style", 1.0),
    ("post", "joint_speed_pct"): (NachiSettings, "joint_speed_pct", 1.0),
    ("post", "work_zone_mm"): (MotionSettings, "work_zone_mm", 1.0),
    ("post", "travel_zone_mm"): (MotionSettings, "travel_zone_mm", 1.0),
    ("post", "prime_s"): (MotionSettings, "prime_s", 1.0),
    ("post", "retract_s"): (MotionSettings, "retract_s", 1.0),
    ("placement", "x_ref"): (MotionSettings, "x_ref", 1.0),
    ("placement", "compensate_deflection"): (MotionSettings, "compensate_deflection", 1.0),
    ("post", "extruder_ready_input"): (CellSignals, "extruder_ready", 1.0),
    ("extruder", "firmware"): (ExtruderSettings, "firmware", 1.0),
    ("extruder", "zone_temps_c"): (ExtruderSettings, "zone_temps", 1.0),
    ("extruder", "mode"): (ExtruderSettings, "mode", 1.0),
    ("extruder", "head_pressure_mpa"): (ExtruderSettings, "head_pressure", 1e6),  # MPa -> Pa
    ("extruder", "enable_pin"): (ExtruderSettings, "enable_pin", 1.0),
    ("extruder", "retract_s"): (ExtruderSettings, "retract_s", 1.0),
    ("extruder", "max_rpm"): (ExtruderSettings, "max_rpm", 1.0),
    ("extruder", "response_s"): (ExtruderSettings, "response_s", 1.0),
    ("extruder", "step_s"): (ExtruderSettings, "step_s", 1.0),
    ("extruder", "step_tolerance"): (ExtruderSettings, "step_tolerance", 1.0),
    ("extruder", "bead_edge_mm"): (ExtruderSettings, "bead_edge_mm", 1.0),
    ("post", "screw_machining_mode"): (MachiningSettings, "mode", 1.0),
    ("post", "screw_tool_number"): (MachiningSettings, "tool", 1.0),
    ("post", "screw_tool_diameter_mm"): (MachiningSettings, "tool_diameter", 1.0),
    ("post", "screw_spindle_rpm"): (MachiningSettings, "spindle_rpm", 1.0),
    ("post", "screw_feed_mm_min"): (MachiningSettings, "feed", 1.0),
    ("post", "screw_depth_per_pass_mm"): (MachiningSettings, "depth_per_pass", 1.0),
    ("verify", "joint_limit_margin_deg"): (VerifySettings, "margin_deg", 1.0),
    ("verify", "max_tcp_speed_mm_s"): (VerifySettings, "max_tcp_speed_mm_s", 1.0),
    ("verify", "min_wrist_deg"): (VerifySettings, "min_wrist_deg", 1.0),
    ("verify", "min_shoulder_mm"): (VerifySettings, "min_shoulder_mm", 1.0),
    ("verify", "min_elbow_deg"): (VerifySettings, "min_elbow_deg", 1.0),
    ("verify", "allow_singularities"): (VerifySettings, "allow_singularities", 1.0),
    ("verify", "max_loaded_error_mm"): (VerifySettings, "max_loaded_error_mm", 1.0),
    ("adapt", "min_ratio"): (AdaptSettings, "min_ratio", 1.0),
    ("adapt", "max_ratio"): (AdaptSettings, "max_ratio", 1.0),
    ("adapt", "converge_layers"): (AdaptSettings, "converge_layers", 1.0),
    ("adapt", "cell_mm"): (AdaptSettings, "cell_mm", 1.0),
    ("adapt", "max_deviation_mm"): (AdaptSettings, "max_deviation_mm", 1.0),
    ("adapt", "min_fitness"): (AdaptSettings, "min_fitness", 1.0),
}


def _field_default(cls: type, name: str) -> Any:
    f = next(f for f in fields(cls) if f.name == name)
    return f.default_factory() if f.default is MISSING else f.default


def job_default(section: str, key: str) -> Any:
    """The job.toml default of a bound key: its field's default in the job's unit (tuples as lists)."""
    cls, name, scale = BINDINGS[(section, key)]
    v = _field_default(cls, name)
    if isinstance(v, tuple):
        return [x / scale if scale != 1.0 else x for x in v]
    if isinstance(v, float) and scale != 1.0:
        return v / scale
    return v


def build(cls: type, values: Mapping[str, Mapping[str, Any]], **extra: Any) -> Any:
    """An instance of cls from a job's values (section -> key -> value): every bound key of cls, plus extra fields."""
    kwargs = {}
    for (section, key), (c, name, scale) in BINDINGS.items():
        if c is cls:
            v = values[section][key]
            if isinstance(v, list):
                v = tuple(x * scale if scale != 1.0 else x for x in v)
            elif isinstance(v, float) and scale != 1.0:
                v = v * scale
            kwargs[name] = v
    return cls(**kwargs, **extra)


def verify_settings(values: Mapping[str, Mapping[str, Any]], **cell: Any) -> VerifySettings:
    """The verifier's limits from a job's [verify] section, with the cell's tools, TCPs and collision queries."""
    return build(VerifySettings, values, **cell)
