"""The material balance: what the extruder G-code delivers is the part's volume, dwells included.

The G-code's screw steps (each held for its G4) are turned back into flow with the screw model,
delivered through the screw's first-order lag, and let out by the nozzle only beyond the most it
has held (the primes push back what the suck-backs draw); the total is compared with the mesh
volume (trimesh), an independent computation, within 1 %."""

import pytest
import trimesh
from conftest import replay_screw
from test_screw_gcode import nozzle_exits

from postproc.gcode import extruder_gcode
from postproc.screw import Screw
from postproc.settings import ExtruderSettings
from slicing.layers import slice_layers
from slicing.parametric import block
from slicing.raster import zigzag_toolpath
from slicing.toolpath import DEPOSIT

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
