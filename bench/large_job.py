"""A large part through `robohm slice` (default) or a whole `robohm run`: wall time, peak memory, outputs.

Run: .venv/bin/python bench/large_job.py [--command slice|run] [--layer MM] [--track MM]
The part is a 1280 x 144 x 133 mm block (the size of issue #14's real 1.5 MB STEP part), sliced
so that the path has millions of points (default layer 0.2 mm, track 1 mm, rasters at 90 deg:
about 2.4 M points, near that part's 2.9 M within the raster's edge-crossing limit). `run` places
it at a fixed transform (the placement search is bench/maps.py's) and computes every stage. The
command runs in a child process, so that its peak resident memory (ru_maxrss) is its own.
Targets (issue #17, for slice): under 15 s and 1.5 GB peak.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import trimesh  # noqa: E402

JOB = """[model]
block_mm = [1280, 144, 133]
[process]
kind = "deposit"
tool = "laser"
layer_height_mm = {layer}
track_width_mm = {track}
overlap = 0.3
angles_deg = [90]
speed_mm_s = 20
travel_speed_mm_s = 100
[placement]
transform = [0, -1700, 735, 0, 0, 0]
[limits]
max_path_points = 10000000
max_layers = 100000
max_placement_evaluations = 10000000000
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--command", choices=["slice", "run"], default="slice", help="what to run (default slice)")
    ap.add_argument("--layer", type=float, default=0.2, help="layer height, mm (default 0.2: about 2.4 M points)")
    ap.add_argument("--track", type=float, default=1.0, help="track width, mm (default 1.0)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        job = Path(tmp) / "large"
        job.mkdir()
        (job / "job.toml").write_text(JOB.format(layer=args.layer, track=args.track))
        robohm = str(Path(sys.executable).with_name("robohm"))
        if args.command == "slice":
            trimesh.creation.box((1280, 144, 133)).export(job / "block.stl")
            cmd = [robohm, "slice", str(job / "block.stl"), "-o", str(job / "out"), "--quiet"]
            cmd += ["--layer", str(args.layer), "--track", str(args.track), "--angles", "90"]
        else:
            cmd = [robohm, "run", str(job), "--quiet"]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20  # KiB -> GiB
        print(r.stdout.strip() or r.stderr.strip())
        out = job / "out"
        if out.is_dir():
            sizes = sorted(
                ((p.stat().st_size, p.relative_to(out)) for p in out.rglob("*") if p.is_file()), reverse=True
            )
            total = sum(s for s, _ in sizes)
            print(f"outputs: {total / 2**20:.0f} MB in {len(sizes)} files; largest:")
            for s, p in sizes[:6]:
                print(f"  {s / 2**20:8.1f} MB  {p}")
            if (out / "robohm.log").is_file():
                print("stage times (robohm.log):")
                for line in (out / "robohm.log").read_text().splitlines():
                    if " in " in line or line.rstrip().endswith(" s"):
                        print("  " + line.split(" ", 1)[1])
        print(
            f"large {args.command}: {wall:.1f} s wall (target < 15 s), peak memory {peak_gb:.2f} GB (target < 1.5 GB), "
            f"exit {r.returncode}"
        )


if __name__ == "__main__":
    main()
