"""Compensation throughput: 1e6 path points bent onto the Paper III probe-grid surface (target < 2 s).

Run: .venv/bin/python bench/compensation.py [--points 1000000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from slicing.toolpath import DEPOSIT, Toolpath  # noqa: E402
from vision.compensate import compensate  # noqa: E402
from vision.surface import ParametricSurface, fit_probe_surface, read_points  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    args = ap.parse_args()
    pts = read_points(ROOT / "samples" / "boeing-board" / "probe.csv")
    surface = fit_probe_surface(pts)
    rng = np.random.default_rng(0)
    n = args.points
    p = np.column_stack([rng.uniform(-790, 790, n), rng.uniform(-2090, -1310, n), np.full(n, 737.5)])
    path = Toolpath(
        p, np.tile([0.0, 0.0, 1.0], (n, 1)), np.full(n, DEPOSIT), np.zeros(n, int), np.full(n, 20.0), frame="base"
    )
    t = time.perf_counter()
    out = compensate(path, surface)
    dt = time.perf_counter() - t
    print(
        f"{n:,} points onto the probe-grid surface z(x, y): {dt:.3f} s ({n / dt:,.0f} points/s; target < 2 s); "
        f"cv {out.meta['compensation']['min_mm']:.2f}..{out.meta['compensation']['max_mm']:.2f} mm"
    )
    t = time.perf_counter()
    out = compensate(path, surface, tilt=True)
    print(f"with the tool tilted to the surface normal: {time.perf_counter() - t:.3f} s")
    grid = pts[np.lexsort((pts[:, 1], pts[:, 0]))].reshape(6, 6, 3)
    para = ParametricSurface.through(grid)
    m = min(n, 200_000)
    t = time.perf_counter()
    para.height(p[:m, 0], p[:m, 1])
    dt = time.perf_counter() - t
    print(
        f"parametric surface p(u, v), Newton-Raphson on (u, v) (Paper III eq 7): {m:,} points in {dt:.3f} s "
        f"({m / dt:,.0f} points/s)"
    )


if __name__ == "__main__":
    main()
