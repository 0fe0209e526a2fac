"""Screw model, extruder G-code in step with the robot, screw machining, CNC G-code.

G-code is read back with gcodeparser (an independent parser from PyPI)."""

import numpy as np
import pytest
from gcodeparser import parse_gcode_lines

from postproc.gcode import (
    ExtruderSettings,
    MachiningSettings,
    cnc_gcode,
    deposit_segments,
    extruder_gcode,
    screw_machining_gcode,
)
from postproc.nachi import write_program
from postproc.nachi_parse import parse_program
from postproc.screw import INCH, Melt, Screw
from robot.exceptions import InputError, PlanningError
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT, MACHINE


def gcode(text):
    return list(parse_gcode_lines(text))


def test_paper_v_geometry():
    s = Screw()
    assert abs(s.length - 20 * INCH) < 1e-9  # L/D 10 with D = 2 in
    assert np.allclose(s.section_lengths / s.section_lengths[2], [2, 3, 1])
    assert np.allclose(s.pitch_at([1.0, s.section_starts[1] + 1, s.length - 1]), np.array([1.5, 1.0, 0.6]) * INCH)
    assert abs(s.feed_depth - 0.4 * INCH) < 1e-12 and abs(s.metering_depth - 0.2 * INCH) < 1e-12
    mid = 0.5 * (s.section_starts[1] + s.section_starts[2])
    assert abs(s.depth_at(mid) - 0.3 * INCH) < 1e-9  # the root rises linearly through the transition


def test_scaled_screw_keeps_paper_v_proportions():
    # at D = 2 in the scaled screw is Paper V's screw; at any D the ratios to D are unchanged
    assert Screw.scaled(2 * INCH) == Screw()
    s, d = Screw.scaled(30.0), 30.0
    assert np.allclose([s.feed_depth, s.metering_depth, s.flight_width], [0.2 * d, 0.1 * d, 0.1 * d])
    assert np.allclose(s.pitch, np.array([1.5, 1.0, 0.6]) * INCH * d / (2 * INCH))


def test_carreau_limits():
    m = Melt()
    assert abs(m.viscosity(0.0) - m.mu0) < 1e-12
    g = np.array([1e5, 1e6])
    slope = np.diff(np.log(m.viscosity(g))) / np.diff(np.log(g))
    assert abs(slope[0] - (m.n - 1)) < 1e-3  # power-law region


def test_flow_model():
    s = Screw()
    rpm = np.array([30.0, 60.0, 120.0])
    # without back pressure the output is pure drag flow: proportional to rpm, 1/2 W H Vb cos(phi)
    phi = np.arctan(s.pitch[2] / (np.pi * s.diameter))
    W = (s.pitch[2] - s.flight_width) * np.cos(phi)
    drag = 0.5 * W * s.metering_depth * np.pi * s.diameter * rpm / 60 * np.cos(phi)
    assert np.allclose(s.flow(rpm, 0.0), drag)
    assert np.all(s.flow(rpm, 10e6) < drag)
    assert np.allclose(s.displacement(rpm, 5e6) * rpm / 60, s.flow(rpm, 5e6))
    for q in (500.0, 4000.0):
        assert abs(s.flow(s.rpm_for_flow(q, 10e6), 10e6) - q) < 1e-6


def test_unreachable_flow_is_a_clear_error():
    with pytest.raises(PlanningError, match="cannot deliver"):
        Screw().rpm_for_flow(1e7)


@pytest.fixture
def fpm_path():
    """Paper II's large-scale path, scaled down: 100 x 100 x 30 mm, 10 mm layers, 20 mm track."""
    return block_toolpath((100, 100, 30), 10.0, 20.0, 0.3, deposit_speed=25.0)


def test_extruder_rpm_times_displacement_is_the_bead_volume(fpm_path):
    s, settings = Screw(), ExtruderSettings()
    text = extruder_gcode(fpm_path, 20.0, 10.0, s, settings)
    rpm = [ln.params["S"] for ln in gcode(text) if ln.command == ("M", 3)]
    # independent bead volumes: width x height x the length of each deposit run of the path
    d = np.linalg.norm(np.diff(fpm_path.points, axis=0), axis=1)
    runs = [(a, b) for k, a, b in fpm_path.segments() if k == DEPOSIT]
    volumes = [20.0 * 10.0 * d[a - 1 : b - 1].sum() for a, b in runs]
    durations = [d[a - 1 : b - 1].sum() / 25.0 for a, b in runs]
    assert len(rpm) == len(runs)
    for r, t, v in zip(rpm, durations, volumes):
        delivered = r / 60.0 * float(s.displacement(r, settings.head_pressure)) * t
        assert abs(delivered - v) / v < 1e-4  # rpm printed to 0.001


def test_volumetric_mode_feeds_the_melt_volume(fpm_path):
    text = extruder_gcode(fpm_path, 20.0, 10.0, settings=ExtruderSettings(mode="volumetric"))
    e = sum(ln.params["E"] for ln in gcode(text) if ln.command == ("G", 1) and "E" in ln.params)
    work = fpm_path.length_by_kind()["deposit"]
    assert abs(e - 20.0 * 10.0 * work) < 1e-2 * len(fpm_path.segments())


def test_extruder_in_step_with_the_robot_program(nachi, fpm_path, tmp_path):
    placed = fpm_path.transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    prog = parse_program(write_program(nachi, placed, tmp_path, 1)[0])
    enables = [i for i in prog.instructions if i.kind == "set_output" and i.port == 11 and i.value == 1]
    lines = gcode(extruder_gcode(placed, 20.0, 10.0))
    waits_on = [ln for ln in lines if ln.command == ("M", 226) and ln.params == {"P": 11, "S": 1}]
    assert len(enables) == len(waits_on) == len(deposit_segments(placed, 20, 10, Screw(), ExtruderSettings()))
    temps = {
        (ln.command[1], ln.params["T"]) for ln in lines if ln.command[1] in (104, 109) and ln.params.get("S", 0) > 0
    }
    assert temps == {(c, t) for c in (104, 109) for t in range(4)}


def test_wrap_machining_follows_pitch_and_depth():
    s = Screw()
    lines = gcode(screw_machining_gcode(s, MachiningSettings(mode="wrap")))
    moves = [ln.params for ln in lines if ln.command == ("G", 1) and {"X", "A", "Z"} <= set(ln.params)]
    xaz = np.array([[m["X"], m["A"], m["Z"]] for m in moves])
    passes = np.split(xaz, np.flatnonzero(np.diff(xaz[:, 1]) < 0) + 1)
    finish = passes[-1]
    x, a, z = finish.T
    # the flight's lead: dX per turn equals the section pitch (away from section boundaries)
    for k in range(3):
        lo, hi = s.section_starts[k], s.section_starts[k + 1]
        inside = (x > lo + 1.0) & (x < hi - 1.0)
        lead = np.polyfit(a[inside] / 360.0, x[inside], 1)[0]  # mm per turn over the section
        assert abs(lead - s.pitch[k]) < 1e-4
    assert abs(a[-1] - 360.0 * s.turns_at(s.length)) < 1e-2
    # the finishing pass cuts to the full root: radius = D/2 - depth(x)
    assert np.allclose(z, s.diameter / 2 - s.depth_at(x), atol=2e-3)
    # roughing never goes deeper than the finishing pass
    assert all(np.all(p[:, 2] >= s.diameter / 2 - s.feed_depth - 1e-6) for p in passes)
    assert any(ln.command == ("G", 93) for ln in lines)


def test_helical_machining_traces_the_pitch():
    s = Screw()
    lines = gcode(screw_machining_gcode(s, MachiningSettings(mode="helical")))
    x = y = z = 0.0
    leads = []
    for ln in lines:
        p = ln.params
        if ln.command in (("G", 0), ("G", 1), ("G", 2)):
            nx, ny, nz = p.get("X", x), p.get("Y", y), p.get("Z", z)
            if ln.command == ("G", 2):
                cx, cy = x + p["I"], y + p["J"]
                r0, r1 = np.hypot(x - cx, y - cy), np.hypot(nx - cx, ny - cy)
                assert abs(r0 - r1) < 1e-3  # a true arc about the screw axis
                a0, a1 = np.arctan2(y - cy, x - cx), np.arctan2(ny - cy, nx - cx)
                sweep = (a0 - a1) % (2 * np.pi)  # clockwise
                leads.append(((z + nz) / 2, (nz - z) / sweep * 2 * np.pi))
            x, y, z = nx, ny, nz
    leads = np.array(leads)
    assert len(leads) > 40
    assert np.allclose(leads[:, 1], s.pitch_at(leads[:, 0]), atol=2e-3)


def test_cnc_gcode_for_machine_paths():
    path = block_toolpath((20, 10, 2), 1.0, 4.0, 0.25, kind=MACHINE, deposit_speed=5.0)
    lines = gcode(cnc_gcode(path, spindle_rpm=6000))
    g1 = [ln for ln in lines if ln.command == ("G", 1)]
    assert g1 and all(abs(ln.params["F"] - 300.0) < 1e-9 for ln in g1)
    assert any(ln.command == ("M", 3) for ln in lines) and any(ln.command == ("G", 0) for ln in lines)


def test_bad_settings():
    with pytest.raises(InputError, match="mode"):
        ExtruderSettings(mode="turbo")
    with pytest.raises(InputError, match="finish_stock"):
        MachiningSettings(finish_stock=5.0, depth_per_pass=2.0)
