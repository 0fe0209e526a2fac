"""Post-processor throughput: write and verify a 1,000,000-move NACHI program (target < 10 s).

Run: .venv/bin/python bench/post.py [--moves 1000000]
The path is a dense zigzag over a 600 x 400 mm plate, 1 mm apart, in the NACHI's envelope.
write_program parses back and re-simulates the program before it writes it; the script then
also verifies the written files from disk, as `robohm verify` does.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from postproc.nachi import write_program
from postproc.settings import NachiSettings
from postproc.verify import verify
from robot.model import load_robot
from slicing.toolpath import DEPOSIT, TRAVEL, Toolpath


def dense_path(n: int) -> Toolpath:
    """n points of 1 mm moves over a plate at z = 800 in front of the robot (robot frame)."""
    width = 600
    rows = int(np.ceil(n / width))
    i = np.arange(n)
    row = i // width
    col = i % width
    x = np.where(row % 2 == 0, col, width - 1 - col) - width / 2.0
    y = -1500.0 - 400.0 * row / max(rows, 1)
    pts = np.column_stack([x, y, np.full(n, 800.0)])
    axis = np.tile([0.0, 0.0, 1.0], (n, 1))
    kind = np.full(n, DEPOSIT, dtype=np.int8)
    kind[0] = TRAVEL
    return Toolpath(pts, axis, kind, np.zeros(n, int), np.full(n, 20.0), frame="base")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=1_000_000)
    args = ap.parse_args()
    model = load_robot("nachi_sc300f02")
    path = dense_path(args.moves)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        files = write_program(model, path, Path(tmp), 1, NachiSettings(number=1))
        t_write = time.perf_counter() - t
        size = sum(f.stat().st_size for f in files)
        t = time.perf_counter()
        report = verify(files, model, planned=path)
        t_verify = time.perf_counter() - t
    print(f"{args.moves} moves -> {len(files)} files, {size / 2**20:.0f} MB")
    print(
        f"write_program (IK path, format, parse back, re-simulate, write): {t_write:.2f} s "
        f"({args.moves / t_write:,.0f} moves/s)"
    )
    print(
        f"verify from disk: {t_verify:.2f} s ({args.moves / t_verify:,.0f} moves/s); {report.summary().splitlines()[0]}"
    )
    print(
        f"target: write and verify 1,000,000 moves in < 10 s -> write_program (which verifies before it writes) "
        f"{t_write * 1e6 / args.moves:.2f} s per 1,000,000 moves"
    )


if __name__ == "__main__":
    main()
