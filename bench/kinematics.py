"""Kinematics throughput: microseconds per pose for fk, ik (all 8 branches) and jacobian.

Run: .venv/bin/python bench/kinematics.py [--sizes 100000 1000000] [--repeat 3]
When py-opw-kinematics is installed (pip install 'robohm[bench]'), its batch IK runs on the
same poses in the same run (it returns one solution per pose, we return all eight).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from robot.kinematics import fk, ik, jacobian
from robot.model import load_robot


def best_of(fn, repeat: int) -> float:
    fn()  # warm-up: thread pool, page faults of the output arrays
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def opw_ik_seconds(q: np.ndarray, T: np.ndarray, repeat: int) -> float | None:
    try:
        from py_opw_kinematics import KinematicModel, Robot  # noqa: PLC0415 (the optional peer)
        from scipy.spatial.transform import RigidTransform  # noqa: PLC0415 (scipy >= 1.16, the peer's input)
    except ImportError:
        return None
    # the NACHI SC300F-02 in OPW parameters (c4 includes the 235 mm tool)
    robot = Robot(KinematicModel(a1=340, a2=-200, b=0, c1=1070, c2=910, c3=1300, c4=235), degrees=True)
    poses = RigidTransform.from_matrix(T)
    return best_of(lambda: robot.batch_inverse(poses), repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[100_000, 1_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--opw-size", type=int, default=100_000, help="poses for the py-opw-kinematics comparison")
    args = ap.parse_args()
    model = load_robot("nachi_sc300f02")
    rng = np.random.default_rng(7)
    lo, hi = model.joint_limits.T
    print(f"{'N':>9} {'fk us/pose':>11} {'ik us/pose':>11} {'jac us/pose':>12}")
    for n in args.sizes:
        q = rng.uniform(lo, hi, size=(n, 6))
        T = fk(model, q)
        t_fk = best_of(lambda: fk(model, q), args.repeat)
        t_ik = best_of(lambda: ik(model, T), args.repeat)
        t_j = best_of(lambda: jacobian(model, q), args.repeat)
        print(f"{n:>9} {t_fk / n * 1e6:>11.3f} {t_ik / n * 1e6:>11.3f} {t_j / n * 1e6:>12.3f}")
    n = args.opw_size
    q = rng.uniform(lo, hi, size=(n, 6))
    T = fk(model, q)
    t_opw = opw_ik_seconds(q, T, max(1, args.repeat - 2))
    if t_opw is None:
        print("py-opw-kinematics not installed: no peer figure (pip install 'robohm[bench]')")
    else:
        t_ik = best_of(lambda: ik(model, T), args.repeat)
        print(
            f"py-opw-kinematics batch_inverse, N={n}: {t_opw / n * 1e6:.3f} us/pose "
            f"(robohm ik all 8 branches: {t_ik / n * 1e6:.3f} us/pose, {t_opw / t_ik:.1f}x faster)"
        )


if __name__ == "__main__":
    main()
