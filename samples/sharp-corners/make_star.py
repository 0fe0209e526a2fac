"""Write star.stl: a five-pointed star prism, 120 mm across its tips, 8 mm tall (the sample's part).

Run: ../../.venv/bin/python make_star.py (the committed star.stl is its output)."""

from pathlib import Path

import numpy as np
import trimesh
from shapely.geometry import Polygon

OUTER, INNER, HEIGHT = 60.0, 24.0, 8.0  # mm: the tips' and the notches' radius, the prism's height

angles = np.pi / 2 + np.arange(10) * np.pi / 5
radii = np.where(np.arange(10) % 2 == 0, OUTER, INNER)
star = Polygon(np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]))
mesh = trimesh.creation.extrude_polygon(star, HEIGHT)
mesh.export(Path(__file__).with_name("star.stl"))
print(f"star.stl: {len(mesh.faces)} triangles, {mesh.volume / 1000:.1f} cm3, watertight {mesh.is_watertight}")
