"""Screw model, extruder G-code in step with the robot, screw machining, CNC G-code.

G-code is read back with gcodeparser (an independent parser from PyPI)."""

import numpy as np
import pytest
from conftest import lagged_delivery, replay_screw
from gcodeparser import parse_gcode_lines
from scipy.optimize import brentq
from scipy.sparse import diags_array, eye_array, kron
from scipy.sparse.linalg import spsolve

from pipeline.report.program_pane import gcode_lines
from postproc.bead import arrival_times
from postproc.gcode import cnc_gcode, deposit_segments, extruder_gcode, screw_machining_gcode, screw_plan
from postproc.nachi import write_program
from postproc.nachi_parse import parse_program
from postproc.screw import INCH, Melt, Screw, shape_factors
from postproc.settings import ExtruderSettings, MachiningSettings
from robot.exceptions import InputError, PlanningError
from robot.poses import pose_matrix
from robot.trajectory import MotionLimits
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT, MACHINE, Toolpath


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


def _channel_flow_fd(depth, width, n=48):
    """Independent reference: finite-difference flow through a rectangular channel (depth x width),
    (drag with the top wall moving at 1, no pressure; pressure-driven with the walls at rest, the
    Poisson equation lap u = -1), both over the parallel-plate values (W H / 2 and W H^3 / 12)."""
    ny, nz = int(n * width / depth), n
    hy, hz = width / (ny + 1), depth / (nz + 1)
    Ly = diags_array([1.0, -2.0, 1.0], offsets=[-1, 0, 1], shape=(ny, ny)) / hy**2
    Lz = diags_array([1.0, -2.0, 1.0], offsets=[-1, 0, 1], shape=(nz, nz)) / hz**2
    L = (kron(eye_array(nz), Ly) + kron(Lz, eye_array(ny))).tocsc()
    top = np.zeros((nz, ny))
    top[-1, :] = -1.0 / hz**2  # u = 1 on the moving top wall
    # trapezoidal rule: the interior nodes, and the moving wall's nodes (u = 1) with half a cell
    drag = spsolve(L, top.ravel()).sum() * hy * hz + 0.5 * hz * ny * hy
    pressure = spsolve(L, -np.ones(ny * nz)).sum() * hy * hz
    return drag / (0.5 * width * depth), pressure / (width * depth**3 / 12.0)


@pytest.mark.parametrize("ratio", [0.1, 0.5, 1.0])
def test_shape_factors_against_a_finite_difference_channel(ratio):
    f_d, f_p = shape_factors(ratio, 1.0)
    ref_d, ref_p = _channel_flow_fd(ratio, 1.0)
    assert abs(f_d - ref_d) < 0.01 and abs(f_p - ref_p) < 0.01


def test_flow_model():
    s = Screw()
    rpm = np.array([30.0, 60.0, 120.0])
    # without back pressure the output is pure drag flow: proportional to rpm, F_d 1/2 W H Vb cos(phi)
    phi = np.arctan(s.pitch[2] / (np.pi * s.diameter))
    W = (s.pitch[2] - s.flight_width) * np.cos(phi)
    drag = 0.5 * W * s.metering_depth * np.pi * s.diameter * rpm / 60 * np.cos(phi)
    f_d, _ = shape_factors(s.metering_depth, W)
    assert np.allclose(s.flow(rpm, 0.0), f_d * drag)
    assert np.allclose(s.flow(rpm, 0.0, shaped=False), drag)
    # the bare formula overestimates the output of this H/W = 0.5 channel by about a third
    bare = s.flow(60.0, 20e6, shaped=False) / s.flow(60.0, 20e6)
    assert 1.2 < bare < 1.5
    assert np.all(s.flow(rpm, 10e6) < f_d * drag)
    assert np.allclose(s.displacement(rpm, 5e6) * rpm / 60, s.flow(rpm, 5e6))
    for q in (500.0, 4000.0):
        assert abs(s.flow(s.rpm_for_flow(q, 20e6), 20e6) - q) < 1e-6
    assert ExtruderSettings().head_pressure == 20e6  # Paper V's working pressure


def test_unreachable_flow_is_a_clear_error():
    with pytest.raises(PlanningError, match="cannot deliver"):
        Screw().rpm_for_flow(1e7)


@pytest.fixture
def fpm_path():
    """Paper II's large-scale path, scaled down: 100 x 100 x 30 mm, 10 mm layers, 20 mm track."""
    return block_toolpath((100, 100, 30), 10.0, 20.0, 0.3, deposit_speed=25.0)


def nozzle_exits(segments, tau):
    """What leaves the nozzle in each segment (mm^3) of replayed screw commands (conftest.replay_screw):
    the lag's delivery, each segment starting from rest (the screw settles on the robot's travel), and
    the nozzle giving melt only beyond the most it has held (what a suck-back draws back, a prime
    pushes back first)."""
    cum, top, out = 0.0, 0.0, []
    for times, flows in segments:
        c = cum + lagged_delivery(np.append(times, times[-1] + 20 * tau), np.append(flows, 0.0), tau)
        out.append(max(top, c.max()) - top)
        top, cum = max(top, c.max()), c[-1]
    return np.array(out)


def test_extruder_steps_deliver_each_segments_material(fpm_path):
    s, settings = Screw(), ExtruderSettings()
    text = extruder_gcode(fpm_path, 20.0, 10.0, s, settings)
    segments = replay_screw(text, lambda rpm: s.flow(rpm, settings.head_pressure))
    # independent material per run: the layer width each move fills x the layer height x its length
    d = np.linalg.norm(np.diff(fpm_path.points, axis=0), axis=1)
    runs = [(a, b) for k, a, b in fpm_path.segments() if k == DEPOSIT]
    volumes = np.array([10.0 * float(np.dot(fpm_path.width[a:b], d[a - 1 : b - 1])) for a, b in runs])
    assert len(segments) == len(runs)
    exits = nozzle_exits(segments, settings.response_s)
    assert np.allclose(exits, volumes, rtol=1e-3)  # the primes refill the suck-backs: each segment its own
    # the screw follows the robot: several speeds in a segment (its start, its corners, its stop)
    assert all(len(np.unique(np.round(f[f > 0], 3))) > 2 for _, f in segments)


def test_volumetric_mode_feeds_the_melt_volume(fpm_path):
    text = extruder_gcode(fpm_path, 20.0, 10.0, settings=ExtruderSettings(mode="volumetric"))
    feeds = [ln.params["E"] for ln in gcode(text) if ln.command == ("G", 1) and "E" in ln.params]
    # the block's volume: the path fills each layer's area (100 x 100 mm) at its height (E printed to 0.001)
    assert abs(sum(feeds) - 100.0 * 100.0 * 30.0) < 1e-3 * len(feeds)


def test_unknown_firmware_is_a_clear_error():
    with pytest.raises(InputError, match="firmware 'klipper'.*marlin"):
        ExtruderSettings(firmware="klipper")
    text = extruder_gcode(block_toolpath((10, 10, 1), 0.5, 2.0, 0.3), 2.0, 0.5)
    assert "; firmware: marlin" in text and "M226 P<pin> S<state>" in text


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


def _wrap_samples(text, step_deg=0.2):
    """Cutting samples (X, A, Z) of a wrap-mode program every step_deg of A along each G1 move,
    and the lowest Z of any rapid (G0) move."""
    x = a = z = None
    out, rapid_z = [], np.inf
    for ln in gcode(text):
        if ln.command not in (("G", 0), ("G", 1)):
            continue
        p = ln.params
        nx, na, nz = p.get("X", x), p.get("A", a), p.get("Z", z)
        if ln.command == ("G", 1) and None not in (x, a, z):
            k = max(1, int(np.ceil(abs(na - a) / step_deg)))
            f = np.linspace(0, 1, k + 1)[1:]
            out.append(np.column_stack([x + f * (nx - x), a + f * (na - a), z + f * (nz - z)]))
        elif ln.command == ("G", 0) and nz is not None:
            rapid_z = min(rapid_z, nz)
        x, a, z = nx, na, nz
    return np.vstack(out), rapid_z


def test_wrap_machining_cuts_the_designed_channel():
    """Simulate the cutter along the emitted G-code: a height field over the unrolled screw
    (axial position x angle), the radial end mill a disc of its radius at the cut's radius. In
    every section the channel between two flight turns is as wide (pitch - flight width) and
    as deep (the design's root depth) as designed, within 0.1 mm, and no flight is cut into."""
    s, settings = Screw(), MachiningSettings(mode="wrap")
    samples, rapid_z = _wrap_samples(screw_machining_gcode(s, settings))
    R, rc, e = s.diameter / 2, settings.tool_diameter / 2, s.flight_width
    assert rapid_z > R  # rapids only above the barrel radius
    turns = float(s.turns_at(s.length))

    def flight(t):  # the flight centre after t turns, from the design table (turns_at inverted)
        return brentq(lambda x: float(s.turns_at(x)) - t, 0.0, s.length)

    dx = 0.01
    grid = np.arange(0.0, s.length, dx) + dx / 2
    checked = {0: 0, 1: 0, 2: 0}
    for theta in (0.0, 37.0, 95.0, 150.0, 222.0, 300.0):
        off = ((samples[:, 1] - theta + 180.0) % 360.0) - 180.0
        arc = samples[:, 2] * np.radians(off)
        near = np.abs(arc) < rc
        x, z, half = samples[near, 0], samples[near, 2], np.sqrt(rc**2 - arc[near] ** 2)
        h = np.full(len(grid), R)  # material radius left at each x on this angle
        for lo, hi, zz in zip(np.searchsorted(grid, x - half).tolist(), np.searchsorted(grid, x + half).tolist(), z):
            np.minimum(h[lo:hi], zz, out=h[lo:hi])
        t = theta / 360.0 + np.arange(0, int(turns) + 1)
        for ta in t[(t > 0.1) & (t < turns - 1.1)]:
            a, b = flight(ta) + e / 2, flight(ta + 1) - e / 2  # the designed channel between two turns
            around = (grid > a - 1.0) & (grid < b + 1.0)
            cut = around & (h < R - 1e-9)
            assert abs(cut.sum() * dx - (b - a)) < 0.1
            floor = cut & (grid > a + 0.05) & (grid < b - 0.05)
            assert np.abs((R - h[floor]) - s.depth_at(grid[floor])).max() < 0.1
            lands = (grid > b + 0.01) & (grid < b + e - 0.01)  # the next flight turn: untouched
            assert np.all(h[lands] == R)
            checked[int(np.searchsorted(s.section_starts, 0.5 * (a + b)) - 1)] += 1
    assert min(checked.values()) >= 6  # every section's channel was measured


def test_a_cutter_wider_than_the_channel_is_refused():
    with pytest.raises(InputError, match="narrower than the 12 mm cutter.*screw_tool_diameter_mm"):
        screw_machining_gcode(Screw(), MachiningSettings(tool_diameter=12.0))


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
    # inside a section (a turn away from its ends) the channel's lead is the section's pitch
    inside = np.abs(leads[:, 0][:, None] - s.section_starts[None, :]).min(axis=1) > max(s.pitch)
    assert inside.sum() > 40
    assert np.allclose(leads[inside, 1], s.pitch_at(leads[inside, 0]), atol=2e-3)


def test_machining_gcode_holds_only_the_machining_segments():
    """A hybrid path (deposit layers, then a machining pass, then a tilted machining pass): the
    G-code's cutting moves are exactly the path's machining moves, nothing deposited, nothing tilted."""
    dep = block_toolpath((20, 10, 2), 1.0, 4.0, 0.25)
    mach = block_toolpath((20, 10, 2), 1.0, 4.0, 0.25, kind=MACHINE, deposit_speed=5.0)
    tilted = mach.transformed(pose_matrix([0, 0, 0, 0, 30, 0])[0])
    path = Toolpath.concatenate([dep, mach, tilted])
    lines = gcode(cnc_gcode(path, spindle_rpm=6000, header=("robohm test",)))
    pos, cuts, plunges = None, [], []
    for ln in lines:
        if ln.command in (("G", 0), ("G", 1)):
            new = np.array([ln.params.get(k, pos[i] if pos is not None else np.nan) for i, k in enumerate("XYZ")])
            if ln.command == ("G", 1):
                # the G-code's own plunge from its safe height to the segment's start, or one of the path's moves
                (plunges if "plunge" in (ln.comment or "") else cuts).append((pos, new, ln.params.get("F")))
            pos = new
    wanted = [  # the path's machining moves: each segment's plunge from its lift, then its cuts
        (path.points[i - 1], path.points[i])
        for i in range(1, len(path))
        if path.kind[i] == MACHINE and path.axis[i, 2] > 0.99
    ]
    moves = cuts
    assert all(np.allclose(c[0][:2], c[1][:2]) and c[0][2] >= c[1][2] for c in plunges)
    assert len(moves) == len(wanted) and len(plunges) == sum(1 for k, a, b in mach.segments() if k == MACHINE)
    for (a, b, f), (pa, pb) in zip(moves, wanted):
        assert np.allclose(a, pa, atol=1e-4) and np.allclose(b, pb, atol=1e-4) and abs(f - 300.0) < 1e-9
    assert any(ln.command == ("M", 3) for ln in lines)
    text = cnc_gcode(path)
    assert "left out (tool axis not along +z" in text
    with pytest.raises(InputError, match="no machining segment"):
        cnc_gcode(dep)


def test_bad_settings():
    with pytest.raises(InputError, match="mode"):
        ExtruderSettings(mode="turbo")
    with pytest.raises(InputError, match="finish_stock"):
        MachiningSettings(finish_stock=5.0, depth_per_pass=2.0)


def _with_short_work(path: Toolpath) -> Toolpath:
    """path followed by a deposit of no length (on the travel point before it) and one of 1e-7 mm that
    carries a strip's material (width 5e7 mm: the flow of the issue's thin lip), each after a travel."""
    end = path.points[-1] + [30.0, 0.0, 0.0]
    pts = np.array([end, end, end + [0, 30.0, 0], end + [0, 30.0, 1e-7], end + [0, 60.0, 0], end + [30, 60.0, 0]])
    kind = np.array([0, DEPOSIT, 0, DEPOSIT, 0, DEPOSIT])
    tail = Toolpath(
        pts,
        np.tile([0.0, 0.0, 1.0], (6, 1)),
        kind,
        np.full(6, int(path.layer[-1])),
        np.full(6, 20.0),
        frame=path.frame,
        width=np.array([np.nan, 2.0, np.nan, 5e7, np.nan, 2.0]),
    )
    return Toolpath.concatenate([path, tail])


def test_short_work_is_dropped_and_the_screw_stays_in_step(nachi, tmp_path):
    """Deposit segments of no length (or nearly none) become travel, with a note; the robot's enables
    and the extruder's segments then count the same, and the flow stays what the beads need."""
    path = _with_short_work(block_toolpath((20, 20, 2), 1.0, 2.0, 0.3))
    placed = path.transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    with pytest.raises(PlanningError, match="too short to lay a bead"):
        deposit_segments(placed, 2.0, 1.0, Screw(), ExtruderSettings())
    clean, notes = placed.without_short_work()
    assert notes == [
        "dropped 2 deposit segments shorter than 0.05 mm (layer 1): too short to work, moved over as travel"
    ]
    assert (clean.kind == DEPOSIT).sum() == (placed.kind == DEPOSIT).sum() - 2 and (clean.kind[-1] == DEPOSIT)
    segs = deposit_segments(clean, 2.0, 1.0, Screw(), ExtruderSettings())
    prog = parse_program(write_program(nachi, clean, tmp_path, 1)[0])
    enables = [i for i in prog.instructions if i.kind == "set_output" and i.port == 11 and i.value == 1]
    lines = gcode(extruder_gcode(clean, 2.0, 1.0, segments=segs))
    waits_on = [ln for ln in lines if ln.command == ("M", 226) and ln.params == {"P": 11, "S": 1}]
    assert len(enables) == len(waits_on) == len(segs)
    assert max(g.flow_mm3_s for g in segs) <= 1.0 * 3.0 * 20.0 + 1e-9  # layer x widest strip x speed
    again, none = clean.without_short_work()
    assert again is clean and none == []


def test_a_deposit_slower_than_the_programs_speed_resolution_is_refused(fpm_path):
    slow = Toolpath(
        fpm_path.points,
        fpm_path.axis,
        fpm_path.kind,
        fpm_path.layer,
        np.full(len(fpm_path), 0.04),
        width=fpm_path.width,
    )
    with pytest.raises(InputError, match=r"deposit segment 0 .* moves at 0.04 mm/s: .*S=0.0 would not move"):
        extruder_gcode(slow, 20.0, 10.0)


@pytest.mark.parametrize("response_s", [0.001, 3.0, 30.0])
def test_any_screw_response_gives_steps_that_lay_the_block_and_say_what_they_lay(fpm_path, response_s):
    s, settings = Screw(), ExtruderSettings(response_s=response_s)
    segs = deposit_segments(fpm_path, 20.0, 10.0, s, settings)
    plan = screw_plan(fpm_path, 20.0, 10.0, segs, s, settings)
    text = extruder_gcode(fpm_path, 20.0, 10.0, s, settings, segments=segs, plan=plan)
    exits = nozzle_exits(replay_screw(text, lambda rpm: s.flow(rpm, settings.head_pressure)), response_s)
    # a screw far slower than the arm's starts and stops cannot follow them (the bead says so), but the
    # steps still lay the block's material, and robohm's figure of it is what the G-code delivers
    assert abs(exits.sum() / (100.0 * 100.0 * 30.0) - 1.0) < 0.015
    assert exits.sum() == pytest.approx(plan.bead_after.volume_mm3, rel=2e-3)
    assert (plan.bead_after.worst > 0.05) == (response_s > 1.0)


def test_the_program_pane_names_the_screw_step_that_runs_at_each_point(tmp_path):
    # a 100 mm square at 60 mm/s in 10 mm moves, one deposit segment: the pane's rows cover its points in
    # order, the corners' points (where A=3's 1 mm blend holds the arm to sqrt(a R) = 32 mm/s) under steps of
    # their own, the straight sides' under the cruise's step
    side = np.linspace(0.0, 100.0, 11)
    ring = np.concatenate(
        [np.column_stack([side, 0 * side]), np.column_stack([100 + 0 * side, side])[1:]]
        + [np.column_stack([side[::-1], 100 + 0 * side])[1:], np.column_stack([0 * side, side[::-1]])[1:]]
    )
    pts = np.column_stack([ring, np.zeros(len(ring))])
    n = len(pts)
    kind = np.full(n, DEPOSIT, dtype=np.int8)
    kind[0] = 0
    path = Toolpath(pts, np.tile([0, 0, 1.0], (n, 1)), kind, np.zeros(n, int), np.full(n, 60.0), width=np.full(n, 4.0))
    s, settings = Screw(), ExtruderSettings()
    (g,) = deposit_segments(path, 4.0, 2.0, s, settings)
    f = tmp_path / "extruder.gcode"
    f.write_text(extruder_gcode(path, 4.0, 2.0, s, settings))
    lim = MotionLimits.default()
    arrivals = [0.5 + t for t in arrival_times(path.points, path.speed, [(g.start, g.stop)], 1.0, lim)]
    rows = gcode_lines(f, arrivals)
    covered = [p for a, b, _, _ in rows for p in range(a, b + 1)]
    assert covered == list(range(g.start, g.stop))
    lines = f.read_text().splitlines()
    assert all(lines[no - 1].strip() == text for _, _, no, text in rows)
    cruise = [text for a, b, _, text in rows if a <= 5 <= b][0]
    # the cruise lays the segment's material over the path the robot runs: A=3's 1 mm blends cut each of the
    # three corners by 2 - pi/2 mm, so the bead's section is 4 x 2 mm^2 x 400 / (400 - 3 (2 - pi/2))
    flow = 8.0 * 400.0 / (400.0 - 3.0 * (2.0 - np.pi / 2.0)) * 60.0
    written = float(s.flow(float(cruise.split("S")[1]), settings.head_pressure))
    assert cruise.startswith("M3 S") and written == pytest.approx(flow, rel=settings.step_tolerance)  # its band
    corner = [text for a, b, _, text in rows if a <= 10 <= b][0]  # the move into the first corner
    assert corner != cruise
