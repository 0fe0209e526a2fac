"""Position error from DH parameter errors, and the joint-error sensitivity study (Paper I §5).

The error model (Paper I eqs 34-37): every DH row gets errors (d theta, d d, d a, d alpha)
and the tool length an error dl; the position error is |P_r - P|, the distance between the
TCP of the perturbed and the nominal chain. Angles in degrees, lengths in mm.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from robot.kinematics import tcp_positions
from robot.model import RobotModel

#: Paper I §5 base configuration, its minus signs restored (the same pose as J4 = 180, J5 = 50).
PAPER_BASE_Q = (-90.0, 70.0, -20.0, 0.0, -50.0, 90.0)
#: Paper I §5 sweep ranges per joint (deg), minus signs restored.
PAPER_SWEEPS = ((-180.0, 180.0), (0.0, 150.0), (-60.0, 30.0), (-180.0, 180.0), (-120.0, 120.0), (-180.0, 180.0))


def perturbed(model: RobotModel, dparams: np.ndarray, tool_dl: float = 0.0) -> RobotModel:
    """The model with DH errors dparams (6,4): d theta (deg), d d (mm), d a (mm), d alpha (deg)
    per joint (eq 34), and the tool length error tool_dl (mm, along the tool z, eq 35)."""
    dp = np.asarray(dparams, dtype=float).reshape(6, 4)
    dh = np.array(model.dh, dtype=float)
    dh[:, 0] += dp[:, 1]
    dh[:, 1] += dp[:, 2]
    dh[:, 2] += dp[:, 3]
    dh[:, 3] += dp[:, 0] * model.joint_sign  # an angle error of the joint reading
    tool = np.array(model.tool, dtype=float)
    tool[:3, 3] += tool_dl * tool[:3, 2]
    return replace(model, dh=dh, tool=tool)


def position_error(
    model: RobotModel, q: np.ndarray, dparams: np.ndarray, tool_dl: float = 0.0, vector: bool = False
) -> np.ndarray:
    """TCP position error (N,) in mm, |P_r - P| (eq 37), for joints q (N,6) deg; (N,3) with vector=True."""
    d = tcp_positions(perturbed(model, dparams, tool_dl), q) - tcp_positions(model, q)
    return d if vector else np.linalg.norm(d, axis=1)


@dataclass(frozen=True)
class Sensitivity:
    """Joint-error sensitivity: `average` (6,) mm, the mean TCP error a unified joint error on
    each joint causes over all sweeps; `rank` (6,) 1 = least sensitive (Table 5.1's order);
    `curves[s]` = (angles (n,) deg of swept joint s, errors (n,6) mm with the error on each joint)."""

    average: np.ndarray
    rank: np.ndarray
    curves: tuple
    error_deg: float
    q0: tuple


def joint_sensitivity(
    model: RobotModel, q0=None, error_deg: float = 0.01, step_deg: float = 1.0, sweeps=PAPER_SWEEPS
) -> Sensitivity:
    """Paper I §5: sweep each joint in turn over its range in step_deg steps from q0 (default
    PAPER_BASE_Q), apply error_deg to each joint in turn, and average the TCP errors.

    The average of joint e is the mean, over the six sweeps, of each sweep's mean error.
    """
    q0 = np.asarray(PAPER_BASE_Q if q0 is None else q0, dtype=float)
    curves = []
    per_sweep = []
    for s, (lo, hi) in enumerate(sweeps):
        angles = np.arange(lo, hi + 1e-9, step_deg)
        q = np.tile(q0, (len(angles), 1))
        q[:, s] = angles
        base = tcp_positions(model, q)
        err = np.empty((len(angles), 6))
        for e in range(6):  # one perturbed chain per erroneous joint, batched over the sweep
            qe = q.copy()
            qe[:, e] += error_deg
            err[:, e] = np.linalg.norm(tcp_positions(model, qe) - base, axis=1)
        curves.append((angles, err))
        per_sweep.append(err.mean(axis=0))
    average = np.mean(per_sweep, axis=0)
    rank = np.empty(6, dtype=int)
    rank[np.argsort(average, kind="stable")] = np.arange(1, 7)
    return Sensitivity(average, rank, tuple(curves), error_deg, tuple(q0))
