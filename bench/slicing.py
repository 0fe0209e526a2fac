"""Slicing throughput: a ~1M-triangle part sliced into 500 layers and hatched at 1 mm,
then 1000 dense layers hatched in one batch; seconds per stage and peak memory.

Run: .venv/bin/python bench/slicing.py [--triangles 1000000] [--layers 500]
When Debian's cura-engine (CuraEngine) and its fdmprinter definitions are installed, it slices
the same STL in the same run and the ratio is printed. The definitions come with Debian's
`cura` package; without its GUI: `apt-get install cura-engine && apt-get download cura &&
dpkg -x cura_*.deb /opt/cura`, or point ROBOHM_CURA_DEFINITIONS at the definitions folder.

Equal work: CuraEngine runs its whole job (walls, infill, skin, G-code), but its -v log times
the two steps that are the same work as robohm's slicing to polygons: "slice of mesh" (the
triangle/plane intersections) and "slice make polygons" (segments joined into closed polygons).
The comparison is robohm's slice_layers against the sum of those two, on two parts: the sphere
with bores and a block with 36 bores.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# this script is named like the package it measures: keep its own folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import manifold3d as m3  # noqa: E402
import numpy as np  # noqa: E402

from slicing.crosssection import from_manifold  # noqa: E402
from slicing.layers import slice_layers  # noqa: E402
from slicing.raster import scan_segments, zigzag_toolpath  # noqa: E402

CURA_DEFINITIONS = [
    Path(p) / "fdmprinter.def.json"
    for p in (
        os.environ.get("ROBOHM_CURA_DEFINITIONS", ""),
        "/usr/share/cura/resources/definitions",
        "/opt/cura/usr/share/cura/resources/definitions",
    )
    if p
]


def part(triangles: int) -> m3.Manifold:
    """A 200 mm sphere with bores and a boss: about `triangles` triangles."""
    seg = int(np.sqrt(triangles / 0.49))  # a manifold3d sphere has about 0.49 n^2 triangles
    body = m3.Manifold.sphere(100.0, circular_segments=seg)
    for k in range(6):
        a = k * np.pi / 3
        body = body - m3.Manifold.cylinder(260, 12, circular_segments=seg // 4).translate(
            [60 * np.cos(a), 60 * np.sin(a), -130]
        )
    return body


def bored_block(triangles: int) -> m3.Manifold:
    """A 300 x 300 x 60 mm block with 36 through bores of 20 mm: about `triangles` triangles."""
    seg = max(16, int(triangles / (36 * 4)))  # each bore's wall: about 4 triangles per segment
    body = m3.Manifold.cube([300.0, 300.0, 60.0]).translate([-150.0, -150.0, 0.0])
    for i in range(6):
        for j in range(6):
            bore = m3.Manifold.cylinder(80.0, 10.0, circular_segments=seg).translate(
                [-125 + 50 * i, -125 + 50 * j, -10]
            )
            body = body - bore
    return body


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cura_seconds(stl: Path, layer: float) -> tuple[float, float] | None:
    """(the whole job's wall time, "slice of mesh" + "slice make polygons" from its -v log) in s."""
    exe = shutil.which("CuraEngine")
    definition = next((p for p in CURA_DEFINITIONS if p.is_file()), None)
    if exe is None or definition is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        settings = {
            "layer_height": layer,
            "layer_height_0": layer,
            "infill_line_distance": 1.0,
            "machine_width": 400,
            "machine_depth": 400,
            "machine_height": 400,
            "center_object": "true",
        }
        cmd = [exe, "slice", "-v", "-j", str(definition)]
        for key, value in settings.items():
            cmd += ["-s", f"{key}={value}"]
        cmd += ["-l", str(stl), "-o", str(Path(tmp) / "out.gcode")]
        t = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=definition.parent)
        dt = time.perf_counter() - t
        if r.returncode != 0:
            return None
        log = r.stdout + r.stderr
        steps = [float(m) for m in re.findall(r"slice (?:of mesh|make polygons) took ([0-9.]+) seconds", log)]
        return (dt, sum(steps)) if len(steps) == 2 else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--triangles", type=int, default=1_000_000)
    ap.add_argument("--layers", type=int, default=500)
    ap.add_argument("--dense-layers", type=int, default=1000)
    args = ap.parse_args()
    man, t_build = timed(lambda: part(args.triangles))
    print(f"part: {man.num_tri()} triangles, built in {t_build:.2f} s")
    lo, hi = np.asarray(man.bounding_box()).reshape(2, 3)
    h = (hi[2] - lo[2]) / args.layers
    layers, t_slice = timed(lambda: slice_layers(man, h))
    print(f"slice {len(layers)} layers to polygons: {t_slice:.2f} s ({len(layers) / t_slice:.0f} layers/s)")
    polys = [layer.polygon for layer in layers]
    angles = [0.0, 90.0] * (len(polys) // 2 + 1)
    (segs, _, _), t_hatch = timed(lambda: scan_segments(polys, 1.0, angles[: len(polys)]))
    print(f"hatch at 1 mm: {len(segs)} segments in {t_hatch:.2f} s")
    path, t_zz = timed(lambda: zigzag_toolpath(layers, 1.0 / 0.7, 0.3, (0, 90)))
    print(f"zigzag toolpath (link + order): {len(path)} points in {t_zz:.2f} s")
    # dense layers: the sphere's largest sections, repeated, each at its own angle
    big = sorted(polys, key=lambda p: -p.area)[:20]
    dense = [big[i % len(big)] for i in range(args.dense_layers)]
    verts = sum(len(np.asarray(p.geoms[0].exterior.coords)) for p in dense if not p.is_empty)
    (segs, _, _), t_dense = timed(lambda: scan_segments(dense, 1.0, np.arange(args.dense_layers) * 7.0))
    print(
        f"hatch {args.dense_layers} dense layers ({verts / args.dense_layers:.0f} outer vertices each, "
        f"{len(segs)} segments): "
        f"{t_dense:.2f} s (target <= 2.5 s)"
    )
    print(f"peak memory: {peak_mb():.0f} MB (target < 2048 MB)")
    for name, body in (("sphere with bores", man), ("block with 36 bores", bored_block(args.triangles))):
        compare_with_cura(name, body, args.layers)


def compare_with_cura(name: str, body: m3.Manifold, layers: int) -> None:
    """robohm's slicing to polygons against CuraEngine's slice + make polygons, on the same STL."""
    lo, hi = np.asarray(body.bounding_box()).reshape(2, 3)
    h = (hi[2] - lo[2]) / layers
    sliced, t_slice = timed(lambda: slice_layers(body, h))
    with tempfile.TemporaryDirectory() as tmp:
        stl = Path(tmp) / "part.stl"
        from_manifold(body).export(stl)
        cura = cura_seconds(stl, h)
    head = f"{name} ({body.num_tri():,} triangles, {len(sliced)} layers of {h:.3f} mm)"
    if cura is None:
        print(
            f"{head}: robohm slices to polygons in {t_slice:.2f} s; CuraEngine with fdmprinter definitions not "
            "installed: no peer figure (apt-get install cura-engine; see the docstring)"
        )
        return
    whole, same = cura
    print(
        f"{head}: robohm slice to polygons {t_slice:.2f} s; CuraEngine slice of mesh + make polygons "
        f"{same:.2f} s (the same work) = {t_slice / same:.2f}x CuraEngine (target <= 1.0x, stretch 0.5x); "
        f"CuraEngine's whole job to G-code {whole:.2f} s (walls, infill, skin: more work)"
    )


if __name__ == "__main__":
    main()
