"""A large part end to end at growing resolution: wall time and peak memory per stage, cost per point.

Run: .venv/bin/python bench/large_job.py [--sizes 0.3,0.6,1.2,2.4] [--command run|slice]
The part is a 1280 x 144 x 133 mm block (the size of issue #14's real 1.5 MB STEP part) at a fixed
placement (the placement search is bench/maps.py's), deposited with 1.6 mm tracks at a layer height
chosen for about the asked number of millions of path points. Each size is one `robohm run` of a new
job folder (every stage computed, and cached as in a user's first run) in a child process: its stderr
progress lines mark the stages, and the child's resident memory (with the private pages of the
processes it forks to draw the pictures) is polled every 20 ms, so that each stage's peak is its own.
The last column is the cost per point against the smallest size (linear growth: 1.0).
Goals (issue #34, quiet 2 cores): 608k points <= 20 s and <= 1.0 GB; 2.4 M <= 60 s and <= 1.5 GB;
cost per point at 2.4 M within 1.3x of that at 0.3 M.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import trimesh

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

JOB = """[model]
block_mm = [1280, 144, 133]
[process]
kind = "deposit"
tool = "laser"
layer_height_mm = {layer}
track_width_mm = 1.6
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
#: Path points per mm of layer height at 1.6 mm tracks (608,342 points at 0.5 mm layers).
POINTS_MM = 608_342 * 0.5
BIN = Path(sys.executable).parent
ROBOHM = [str(BIN / "robohm")] if (BIN / "robohm").is_file() else [sys.executable, "-m", "pipeline.cli"]
STAGE = re.compile(r"^robohm: (.+?)(?: \(\d+ of \d+\))?: (?:\d+ of \d+, )?([0-9.]+) s$")
POINTS = re.compile(r"([0-9,]+) moves")


def _kb(path: str, field: str) -> int:
    """A kB field of a /proc file (0 when the file or the field is gone)."""
    try:
        with open(path) as fh:
            for line in fh:
                if line.startswith(field):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _children(pid: int) -> list[int]:
    """The child processes of pid now (the run's forked picture drawers)."""
    out = []
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            out += [int(c) for c in (task / "children").read_text().split()]
    except OSError:
        pass
    return out


def rss_gb(pid: int) -> float:
    """The memory (GB) process pid holds now: its resident memory and its children's own pages (a forked
    child shares the parent's pages until it writes them: only its private ones count); 0 once gone."""
    kb = _kb(f"/proc/{pid}/status", "VmRSS")
    for child in _children(pid):
        rollup = f"/proc/{child}/smaps_rollup"
        kb += _kb(rollup, "Private_Clean") + _kb(rollup, "Private_Dirty")
    return kb / 2**20


def run_size(millions: float, command: str) -> dict:
    """One size end to end: {'points', 'wall', 'peak', 'stages': [(label, s, peak GB)], 'code', 'out_mb'}."""
    layer = round(POINTS_MM / (millions * 1e6), 4)
    with tempfile.TemporaryDirectory() as tmp:
        job = Path(tmp) / "large"
        job.mkdir()
        (job / "job.toml").write_text(JOB.format(layer=layer))
        argv = [*ROBOHM, "run", str(job)]  # a new folder: every stage computed, and cached as a user's run is
        if command == "slice":
            trimesh.creation.box((1280, 144, 133)).export(job / "block.stl")
            argv = [*ROBOHM, "slice", str(job / "block.stl"), "-o", str(job / "out"), "--layer", str(layer)]
            argv += ["--track", "1.6", "--angles", "90"]
        t0 = time.perf_counter()
        child = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        peak, overall = [0.0], [0.0]

        def poll() -> None:
            while child.poll() is None:
                now = rss_gb(child.pid)
                peak[0], overall[0] = max(peak[0], now), max(overall[0], now)
                time.sleep(0.02)

        watcher = threading.Thread(target=poll, daemon=True)
        watcher.start()
        stages = []
        for line in child.stderr:
            m = STAGE.match(line.strip())
            if m:
                stages.append((m.group(1), float(m.group(2)), peak[0]))
                peak[0] = 0.0
        out = child.stdout.read()
        child.wait()
        watcher.join()
        wall = time.perf_counter() - t0
        found = POINTS.search(out)
        size = sum(p.stat().st_size for p in (job / "out").rglob("*") if p.is_file()) if (job / "out").is_dir() else 0
    points = int(found.group(1).replace(",", "")) if found else int(millions * 1e6)
    return {
        "layer": layer,
        "points": points,
        "wall": wall,
        "peak": overall[0],
        "stages": stages,
        "code": child.returncode,
        "out_mb": size / 2**20,
        "message": out.strip().splitlines()[-1][:200] if out.strip() else "",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="0.3,0.6,1.2,2.4", help="millions of path points (default 0.3,0.6,1.2,2.4)")
    ap.add_argument("--command", choices=["run", "slice"], default="run", help="what each size runs (default run)")
    args = ap.parse_args()
    results = []
    for millions in [float(v) for v in args.sizes.split(",")]:
        r = run_size(millions, args.command)
        results.append(r)
        print(f"\n{r['points']:,} path points (layer {r['layer']:g} mm): exit {r['code']}, {r['message']}")
        for label, s, gb in r["stages"]:
            print(f"  {label[:58]:58s} {s:7.1f} s  peak {gb:5.2f} GB")
        print(f"  {'end to end':58s} {r['wall']:7.1f} s  peak {r['peak']:5.2f} GB   out/ {r['out_mb']:.0f} MB")
    base = results[0]["wall"] / max(results[0]["points"], 1)
    print(f"\n{'points':>10} {'wall s':>8} {'peak GB':>8} {'us/point':>9} {'x smallest':>10} {'out/ MB/M':>10}  goal")
    for r in results:
        per = r["wall"] / max(r["points"], 1)
        goal = ""
        if abs(r["points"] - 608_342) / 608_342 < 0.1:
            goal = f"<= 20 s, <= 1.0 GB: {'met' if r['wall'] <= 20 and r['peak'] <= 1.0 else 'NOT MET'}"
        elif abs(r["points"] - 2.4e6) / 2.4e6 < 0.1:
            ok = r["wall"] <= 60 and r["peak"] <= 1.5 and per / base <= 1.3
            goal = f"<= 60 s, <= 1.5 GB, <= 1.3x: {'met' if ok else 'NOT MET'}"
        print(
            f"{r['points']:>10,} {r['wall']:8.1f} {r['peak']:8.2f} {per * 1e6:9.1f} {per / base:10.2f} "
            f"{r['out_mb'] / (r['points'] / 1e6):10.0f}  {goal}"
        )


if __name__ == "__main__":
    main()
