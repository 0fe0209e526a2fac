"""Map throughput: the paper's 45 x 12 zigzag accuracy study (target < 1 s) and a large map of
at least 1e6 pose evaluations (target < 10 s), serial and in a 2-process pool.

Run: .venv/bin/python bench/maps.py [--evaluations 1000000]
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from robot.choices import METRICS
from robot.evaluate import (
    candidate_transforms,
    evaluate_placements,
    evaluate_placements_chunked,
    paper_path,
    sensitivity_weights,
    zigzag_accuracy_study,
)
from robot.model import load_robot  # noqa: E402
from slicing.parametric import paper_zigzag  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evaluations", type=int, default=1_000_000)
    args = ap.parse_args()
    model = load_robot("nachi_sc300f02")
    sensitivity_weights(model)  # the Table 5.1 weights, computed once
    z = paper_zigzag()
    zigzag_accuracy_study(model)  # warm-up
    for metric in METRICS:
        t = time.perf_counter()
        E = zigzag_accuracy_study(model, metric=metric)
        t_study = time.perf_counter() - t
        print(
            f"zigzag accuracy study ({metric}), 45 positions x 12 angles x {len(paper_path().points)} points: "
            f"{t_study:.3f} s (target < 1 s); best E {np.nanmin(E):.1f}"
        )
    n_cand = int(np.ceil(args.evaluations / len(z.points)))
    side = int(np.ceil((n_cand / 12) ** (1 / 3)))
    g = np.linspace(-1, 1, side)
    zz, yy, xx = np.meshgrid(900 + 200 * g, -1500 + 250 * g, 400 * g, indexing="ij")
    pos = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
    T = candidate_transforms(pos, np.arange(0, 360, 30))
    n = len(T) * len(z.points)
    t = time.perf_counter()
    E, sol = evaluate_placements(model, z.points, z.axis, T)
    t_serial = time.perf_counter() - t
    print(
        f"large map, {len(T)} placements x {len(z.points)} points = {n:,} pose evaluations: {t_serial:.2f} s serial "
        f"({n / t_serial:,.0f} poses/s; target < 10 s); {sol.feasible.mean():.0%} feasible"
    )
    # spawn, not fork: the parent holds the kinematics thread pool
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context("spawn")) as pool:
        t = time.perf_counter()
        E2, _, _ = evaluate_placements_chunked(model, z.points, z.axis, T, executor=pool, chunks=8)
        t_pool = time.perf_counter() - t
    same = np.array_equal(np.nan_to_num(E, nan=-1), np.nan_to_num(E2, nan=-1))
    print(
        f"the same map in 8 chunks on a 2-process pool: {t_pool:.2f} s ({n / t_pool:,.0f} poses/s); identical: {same}"
    )


if __name__ == "__main__":
    main()
