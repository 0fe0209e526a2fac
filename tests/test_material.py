"""The material balance: what the extruder G-code delivers is the part's volume.

The G-code's screw speeds are turned back into flow with the screw model and integrated over
each deposit segment's duration (the robot path's own lengths and speeds); the total is
compared with the mesh volume (trimesh), an independent computation."""

import numpy as np
import pytest
import trimesh
from gcodeparser import parse_gcode_lines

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
    rpm = np.array([ln.params["S"] for ln in parse_gcode_lines(text) if ln.command == ("M", 3)])
    d = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    runs = [(a, b) for k, a, b in path.segments() if k == DEPOSIT]
    durations = np.array([(d[a - 1 : b - 1] / path.speed[a:b]).sum() for a, b in runs])
    assert len(rpm) == len(runs)
    delivered = float((screw.flow(rpm, settings.head_pressure) * durations).sum())
    error = delivered / mesh.volume - 1.0
    with capsys.disabled():
        cm3 = (delivered / 1e3, mesh.volume / 1e3)
        print(f"\n{name}: the G-code delivers {cm3[0]:.1f} cm3, the mesh holds {cm3[1]:.1f} cm3 ({error:+.2%})")
    assert abs(error) < 0.03
