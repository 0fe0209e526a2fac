"""The material balance: what the extruder G-code delivers is the part's volume, dwells included.

The G-code's screw steps (each held for its G4) are turned back into flow with the screw model,
delivered through the screw's first-order lag, and let out by the nozzle only beyond the most it
has held (the primes push back what the suck-backs draw); the total is compared with the mesh
volume (trimesh), an independent computation, within 1 %."""

import numpy as np
import pytest
import trimesh
from conftest import lagged_delivery, replay_screw
from test_screw_gcode import nozzle_exits

from postproc.bead import segment_motion
from postproc.gcode import extruder_gcode
from postproc.screw import Screw
from postproc.settings import ExtruderSettings, MotionSettings
from robot.model import load_robot
from robot.trajectory import MotionLimits
from slicing.layers import slice_layers
from slicing.parametric import block
from slicing.raster import zigzag_toolpath
from slicing.toolpath import DEPOSIT, load_toolpath

PARTS = {
    "100 mm block": lambda: block((100.0, 100.0, 100.0)),
    "100 mm cylinder": lambda: trimesh.creation.cylinder(radius=50.0, height=100.0, sections=256).apply_translation(
        [0, 0, 50.0]
    ),
    "fpm-large": lambda: block((800.0, 800.0, 500.0)),
}


@pytest.mark.parametrize("name", list(PARTS))
def test_extruder_gcode_delivers_the_part_volume(name, capsys):
    mesh = PARTS[name]()
    w, h, speed = 20.0, 10.0, 20.0  # Paper II's fused-pellet process
    path = zigzag_toolpath(slice_layers(mesh, h), w, 0.3, (0, 90), deposit_speed=speed, travel_speed=200.0)
    screw, settings = Screw(), ExtruderSettings()
    text = extruder_gcode(path, w, h, screw, settings)
    segments = replay_screw(text, lambda rpm: screw.flow(rpm, settings.head_pressure))
    assert len(segments) == sum(1 for k, a, b in path.segments() if k == DEPOSIT)
    delivered = float(nozzle_exits(segments, settings.response_s).sum())
    error = delivered / mesh.volume - 1.0
    with capsys.disabled():
        cm3 = (delivered / 1e3, mesh.volume / 1e3)
        print(f"\n{name}: the G-code delivers {cm3[0]:.1f} cm3, the mesh holds {cm3[1]:.1f} cm3 ({error:+.2%})")
    assert abs(error) < 0.01


#: The samples that lay beads with the screw extruder, and their part's volume (mm^3) from its model.
DEPOSITION_SAMPLES = {
    "adaptive-wall": lambda job: 200.0 * 40.0 * 40.0,
    "calibrated-cell": lambda job: 150.0 * 100.0 * 20.0,
    "fpm-large": lambda job: 800.0 * 800.0 * 500.0,
    "fpm-large-compensated": lambda job: 800.0 * 800.0 * 500.0,
    "sharp-corners": lambda job: trimesh.load(job / "star.stl").volume,
}


@pytest.mark.parametrize("name", list(DEPOSITION_SAMPLES))
def test_every_deposition_samples_gcode_delivers_its_part_with_the_dwells(sample_run, name):
    job = sample_run(name)
    text = (job / "out" / "programs" / "extruder.gcode").read_text()
    screw, settings = Screw(), ExtruderSettings()  # the samples keep the screw's defaults
    segments = replay_screw(text, lambda rpm: screw.flow(rpm, settings.head_pressure))
    delivered = float(nozzle_exits(segments, settings.response_s).sum())
    volume = DEPOSITION_SAMPLES[name](job)
    assert abs(delivered / volume - 1.0) < 0.01, (delivered, volume)
    # the primes and suck-backs are in it: every segment after the first refills what the last drew back
    assert sum(1 for _, f in segments if (f < 0).any()) == len(segments)


def test_the_star_keeps_its_bead_where_the_arm_slows(sample_run):
    """sharp-corners: the G-code's screw steps, replayed through this file's own lag, against the bead the
    robot's motion asks for (the motion model, checked against ruckig and closed forms in
    test_motion_model): within 5 % of the section beyond 3 mm of each start and stop, along every track."""
    out = sample_run("sharp-corners") / "out"
    path = load_toolpath(out / "toolpath_robot.npz")
    screw, ext, motion = Screw(), ExtruderSettings(), MotionSettings()
    segments = replay_screw(
        (out / "programs" / "extruder.gcode").read_text(), lambda r: screw.flow(r, ext.head_pressure)
    )
    runs = [(a, b) for k, a, b in path.segments() if k == DEPOSIT]
    assert len(segments) == len(runs) > 20
    limits = MotionLimits.of(load_robot("nachi_sc300f02"))
    d = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    cum = top = 0.0
    worst = 0.0
    for (times, flows), (a, b) in zip(segments, runs):
        prof = segment_motion(path.points[a - 1 : b], np.round(path.speed[a:b], 1), 1.0, limits)  # A=3: 1 mm
        ends = np.cumsum(prof.seconds)
        t = np.linspace(0.0, ends[-1], int(ends[-1] / 0.005) + 2)  # every 5 ms of the motion
        k = np.clip(np.searchsorted(ends, t, side="right"), 1, len(ends) - 1)
        s_in, _, _ = prof.state(k, t - (ends[k] - prof.seconds[k]))
        s = np.concatenate([[0.0], np.cumsum(prof.length_mm[1:])])[k - 1] + s_in
        area = 2.0 * float(np.dot(path.width[a:b], d[a - 1 : b - 1])) / float(prof.length_mm.sum())
        # the delivery at those times: the commands, cut at each sample (the robot moves after its prime dwell)
        at = t + motion.prime_s
        grid = np.union1d(times, at[at < times[-1]])
        step = np.clip(np.searchsorted(times, grid[:-1], side="right") - 1, 0, len(flows) - 1)
        c = cum + lagged_delivery(grid, flows[step], ext.response_s)
        left = np.maximum.accumulate(np.maximum(c, top))  # the nozzle: melt leaves beyond the most it held
        x = np.interp(at, grid, left)
        dv, dx = area * np.diff(s), np.diff(x)
        mid = 0.5 * (s[1:] + s[:-1])
        keep = (mid > 3.0) & (mid < s[-1] - 3.0) & (dv > 1e-9)
        worst = max(worst, float(np.max(np.abs(dx[keep] / dv[keep] - 1.0))))
        settled = cum + lagged_delivery(
            np.append(times, times[-1] + 20 * ext.response_s), np.append(flows, 0.0), ext.response_s
        )
        top, cum = max(top, float(left.max()), float(settled.max())), float(settled[-1])
    assert worst <= 0.05, worst
