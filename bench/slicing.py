"""Slicing throughput against CuraEngine on equal work, then hatching and zigzag linking.

Run: .venv/bin/python bench/slicing.py [--triangles 1000000] [--layers 500] [--repeat 3]
When Debian's cura-engine (CuraEngine) and its fdmprinter definitions are installed (`make
bench-peers` does it as root: `apt-get install cura-engine`, and the definitions unpacked from
Debian's `cura` package into /opt/cura), it slices the same STL in the same run; or point
ROBOHM_CURA_DEFINITIONS at the definitions folder.

Equal work: CuraEngine runs its whole job (walls, infill, skin, G-code), but its -v log times
the two steps that are the same work as robohm's slicing to polygons: "slice of mesh" (the
triangle/plane intersections) and "slice make polygons" (segments joined into closed polygons).
robohm's figure is iter_layers from the Manifold to the last layer's shapely MultiPolygon, on
two parts: the sphere with bores and a block with 36 bores. The block's layers are released as
they stream (its 500 layers hold about 125 M vertices: 2 GB if kept); the sphere's are kept.
robohm's times are the best of --repeat runs (this VM's first touch of fresh memory is slow and
uneven), CuraEngine's the best of --cura-repeat (default 1: its whole job takes minutes).
Hatching is compared with shapely's intersection of the same scan lines; the zigzag figure is
split into its insets (GEOS buffers), its hatching, its material strips and the linking proper,
each timed on its own from the previous one's output.
"""

from __future__ import annotations

import argparse
import multiprocessing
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
import shapely  # noqa: E402
import trimesh  # noqa: E402

from slicing.bead import track_spacing
from slicing.crosssection import from_manifold, to_manifold  # noqa: E402
from slicing.layers import iter_layers, slice_layers  # noqa: E402
from slicing.raster import _bands, _linked, _strip_areas, scan_segments, track_grid, zigzag_toolpath
from slicing.toolpath import DEPOSIT  # noqa: E402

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


def best(fn, repeat: int):
    """(result of the last run, best wall time of `repeat` runs in s); each run's result is released
    before the next starts, so that two are never held at once."""
    times, out = [], None
    for _ in range(repeat):
        out = None
        out, t = timed(fn)
        times.append(t)
    return out, min(times)


def shapely_hatch(polys, spacing: float, angles) -> int:
    """The same scan lines cut by shapely's intersection (the reference for scan_segments): segments."""
    lines = []
    for poly, a in zip(polys, angles):
        c, s = np.cos(np.radians(a)), np.sin(np.radians(a))
        pts = shapely.get_coordinates(poly)
        ys = pts @ np.array([-s, c])
        xs = pts @ np.array([c, s])
        k = np.arange(np.ceil(ys.min() / spacing - 0.5), np.floor(ys.max() / spacing - 0.5) + 1)
        y = (k + 0.5) * spacing
        x0, x1 = xs.min() - 1.0, xs.max() + 1.0
        ends = np.stack(
            [np.column_stack([c * x0 - s * y, s * x0 + c * y]), np.column_stack([c * x1 - s * y, s * x1 + c * y])], 1
        )
        lines.append(shapely.multilinestrings(shapely.linestrings(ends)) if len(y) else shapely.MultiLineString())
    cut = shapely.intersection(np.asarray(lines, dtype=object), np.asarray(polys, dtype=object))
    return int(shapely.get_num_geometries(shapely.get_parts(cut)).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--triangles", type=int, default=1_000_000)
    ap.add_argument("--layers", type=int, default=500)
    ap.add_argument("--dense-layers", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3, help="robohm runs per figure, best taken (default 3)")
    ap.add_argument("--cura-repeat", type=int, default=1, help="CuraEngine runs per part, best taken (default 1)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        parts = {}
        # the block first: its Manifold is released before the sphere's, kept for hatching, is loaded
        for name, build in (("block with 36 bores", bored_block), ("sphere with bores", part)):
            stl = Path(tmp) / f"{build.__name__}.stl"
            # built by manifold3d's booleans in a child process: their gigabyte of temporaries is not
            # robohm's, and stays out of this process's peak memory
            child = multiprocessing.get_context("fork").Process(target=export_stl, args=(build, args.triangles, stl))
            child.start()
            child.join()
            parts[name] = stl
        for name, stl in parts.items():
            man = None  # the block's Manifold is released before the sphere is loaded
            man = compare_with_cura(name, stl, args.layers, args.repeat, args.cura_repeat, name.startswith("sphere"))
    lo, hi = np.asarray(man.bounding_box()).reshape(2, 3)
    layers = slice_layers(man, (hi[2] - lo[2]) / args.layers)
    man = None  # the sphere's Manifold (about 260 MB) is not needed past its slicing: released before hatching
    polys = [layer.polygon for layer in layers]
    angles = ([0.0, 90.0] * (len(polys) // 2 + 1))[: len(polys)]
    (segs, _, _), t_hatch = best(lambda: scan_segments(polys, 1.0, angles), args.repeat)
    ref, t_ref = timed(lambda: shapely_hatch(polys, 1.0, angles))
    print(
        f"hatch the sphere's {len(polys)} layers at 1 mm: {len(segs):,} segments in {t_hatch:.2f} s; shapely's "
        f"intersection with the same lines {t_ref:.2f} s ({ref:,} segments) = {t_ref / t_hatch:.1f}x (target >= 4x)"
    )
    # dense layers: the sphere's largest sections, repeated, each at its own angle
    big = sorted(polys, key=lambda p: -p.area)[:20]
    dense = [big[i % len(big)] for i in range(args.dense_layers)]
    dense_angles = np.arange(args.dense_layers) * 7.0
    verts = sum(len(np.asarray(p.geoms[0].exterior.coords)) for p in dense if not p.is_empty)
    (segs, _, _), t_dense = best(lambda: scan_segments(dense, 1.0, dense_angles), args.repeat)
    ref, t_ref = timed(lambda: shapely_hatch(dense, 1.0, dense_angles))
    print(
        f"hatch {args.dense_layers} dense layers ({verts / args.dense_layers:.0f} outer vertices each): "
        f"{len(segs):,} segments in {t_dense:.2f} s; shapely {t_ref:.2f} s = {t_ref / t_dense:.1f}x (target >= 10x)"
    )
    zigzag(layers, args.repeat)
    print(f"peak memory: {peak_mb():.0f} MB (target < 1024 MB; the parts are built in a child process)")


def zigzag(layers, repeat: int) -> None:
    """The whole zigzag_toolpath on the sphere's layers, and its parts, each timed on its own: insets,
    hatching, material strips, and linking (runs, chains, tours, the lifted path)."""
    w, overlap = 1.0 / 0.7, 0.3
    path, t_all = best(lambda: zigzag_toolpath(layers, w, overlap, (0, 90)), repeat)
    n_points = len(path)
    path = None
    spacing = track_spacing(w, overlap)
    angles = ([0.0, 90.0] * (len(layers) // 2 + 1))[: len(layers)]
    centres, t_inset = best(lambda: _bands(layers, w, spacing, 0), repeat)

    def hatch():  # as zigzag_toolpath cuts them: the track lines (with their rings) and the half-way lines
        grid = track_grid(centres, spacing, angles)
        tracks = scan_segments(grid.parts, grid.pitch, grid.angle, phase=0.0, offset=grid.offset, with_rings=True)
        mid = scan_segments(grid.parts, grid.pitch, grid.angle, phase=0.5, offset=grid.offset)
        return grid, tracks, mid

    (grid, tracks, mid), t_hatch = best(hatch, repeat)
    owned = [layer.polygon for layer in layers]
    strips, t_strip = best(lambda: _strip_areas(grid, owned, 0.5 * w), repeat)
    # zigzag_toolpath's defaults: links up to 3 track widths worked, 5 mm clearance
    lifted, t_link = best(
        lambda: _linked(layers, angles, grid, tracks, mid, strips, w, spacing, 0, 3.0 * w, 5.0, DEPOSIT), repeat
    )
    assert len(lifted[0]) == n_points, "the bench's linking is not zigzag_toolpath's"
    print(
        f"zigzag toolpath: {n_points:,} points in {t_all:.2f} s; its parts: insets (GEOS buffers) {t_inset:.2f} s, "
        f"hatching (track grid, track and half-way lines) {t_hatch:.2f} s, material strips {t_strip:.2f} s, "
        f"linking (runs, chains, tours, lifted path) {t_link:.2f} s (the issue's linking before: 3.2 s for "
        "383,470 points; target <= 1.07 s)"
    )


def export_stl(build, triangles: int, path: Path) -> None:
    """Build a bench part and write it as STL (run in a child process)."""
    from_manifold(build(triangles)).export(path)


def compare_with_cura(name: str, stl: Path, layers: int, repeat: int, cura_repeat: int, keep: bool) -> m3.Manifold:
    """robohm's slicing to polygons against CuraEngine's slice + make polygons, on the same STL; the part."""
    body = to_manifold(trimesh.load(stl), str(stl))
    lo, hi = np.asarray(body.bounding_box()).reshape(2, 3)
    h = (hi[2] - lo[2]) / layers

    def run():
        if keep:
            return slice_layers(body, h)
        return sum(int(shapely.get_num_coordinates(layer.polygon)) for layer in iter_layers(body, h))

    sliced, t_slice = best(run, repeat)
    count = len(sliced) if keep else layers
    runs = [cura_seconds(stl, h) for _ in range(cura_repeat)]
    cura = None if None in runs else (min(r[0] for r in runs), min(r[1] for r in runs))
    head = f"{name} ({body.num_tri():,} triangles, {count} layers of {h:.3f} mm)"
    if cura is None:
        print(
            f"{head}: robohm slices to polygons in {t_slice:.2f} s; CuraEngine with fdmprinter definitions not "
            "installed: no peer figure (make bench-peers; see the docstring)"
        )
        return body
    whole, same = cura
    print(
        f"{head}: robohm slice to polygons {t_slice:.2f} s; CuraEngine slice of mesh + make polygons "
        f"{same:.2f} s (the same work) = {t_slice / same:.2f}x CuraEngine (target <= 1.0x, stretch 0.5x); "
        f"CuraEngine's whole job to G-code {whole:.2f} s (walls, infill, skin: more work)"
    )
    return body


if __name__ == "__main__":
    main()
