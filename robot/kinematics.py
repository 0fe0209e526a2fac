"""Batched forward/inverse kinematics and Jacobians for 6R arms, controller angles in degrees.

Everything takes a batch on the leading axis and works column-wise on (N,) arrays in
cache-sized chunks spread over a small thread pool (numpy ufuncs release the GIL). Radians
are used only inside this module.

The closed-form IK covers arms with an ortho-parallel base and a spherical wrist written as
standard DH rows (the NACHI SC300F, ABB IRB-type, KUKA KR-type, Fanuc M-type):
alpha = (+-90, 0, +-90, +-90, +-90, 0), a4 = a5 = a6 = 0, d5 = 0, a2 > 0; d2 + d3 may be a
lateral shoulder offset. Paper I §4.2 derives the NACHI case (eqs 25-30); this is the same
decomposition, written for the whole class: wrist centre -> J1, planar two-link J2/J3, then
the wrist from R36 = R03^T R06.

Branch order (index = 4*shoulder + 2*elbow + wrist), see BRANCHES:
- shoulder 0 "front": J1 faces the wrist centre; 1 "back": J1 turned half a turn away.
- elbow 0 "up": the elbow lies above the shoulder-wrist line when the arm reaches forward;
  1 "down".
- wrist 0 "noflip": DH theta5 in [0, 180]; 1 "flip": theta5 in (-180, 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from robot.exceptions import InputError, UnsupportedRobotError
from robot.jointpath import (
    NEAR_ELBOW_SINGULARITY,
    NEAR_SHOULDER_SINGULARITY,
    NEAR_WRIST_SINGULARITY,
)
from robot.model import RobotModel
from robot.parallel import chunked
from robot.reductions import column_max, column_min, max_over_last

BRANCHES: tuple[str, ...] = tuple(
    f"{s}/{e}/{w}" for s in ("front", "back") for e in ("up", "down") for w in ("noflip", "flip")
)


def _comb(terms):
    """Sum of c*v over (c, v) pairs, skipping zero coefficients and multiplying only where needed."""
    out = None
    for c, v in terms:
        if c == 0.0:
            continue
        t = v if c == 1.0 else (-v if c == -1.0 else c * v)
        out = t if out is None else out + t
    return 0.0 if out is None else out


def _as_joints(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise InputError(f"joint angles: expected shape (N, 6) or (6,), got {q.shape}")
    return q.reshape(-1, 6)


def _snap(x: float) -> float:
    """Round cos/sin of DH angles to exact 0/+-1 where they are (so _comb can skip terms)."""
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < 1e-15:
            return v
    return x


class _Chain:
    """Per-model constants for the column-wise DH chain."""

    def __init__(self, model: RobotModel):
        dh = model.dh_rad
        self.d = [float(x) for x in dh[:, 0]]
        self.a = [float(x) for x in dh[:, 1]]
        self.ca = [_snap(float(np.cos(x))) for x in dh[:, 2]]
        self.sa = [_snap(float(np.sin(x))) for x in dh[:, 2]]
        self.base_R = model.base[:3, :3].copy()
        self.base_p = model.base[:3, 3].copy()
        self.tool_R = model.tool[:3, :3].copy()
        self.tool_p = model.tool[:3, 3].copy()


def _frames(chain: _Chain, c: np.ndarray, s: np.ndarray, keep: bool):
    """Walk the DH chain column-wise. c, s: (6, n) cos/sin of DH angles.

    Returns the TCP frame (X, Y, Z, P as lists of (n,) arrays) and, with keep=True, the
    joint axes z_{i-1} (i = 1..6), origins o_0..o_6 (o_6: the flange) and the whole DH frames 0..6
    (each X, Y, Z, P) in the world frame.
    """
    B = chain.base_R
    X = [B[0, 0], B[1, 0], B[2, 0]]
    Y = [B[0, 1], B[1, 1], B[2, 1]]
    Z = [B[0, 2], B[1, 2], B[2, 2]]
    P = [chain.base_p[0], chain.base_p[1], chain.base_p[2]]
    axes, origins, frames = [], [], []
    for i in range(6):
        if keep:
            axes.append(Z)
            origins.append(P)
            frames.append((X, Y, Z, P))
        ci, si, ca, sa, a, d = c[i], s[i], chain.ca[i], chain.sa[i], chain.a[i], chain.d[i]
        Xn = [ci * X[k] + si * Y[k] for k in range(3)]
        T = [ci * Y[k] - si * X[k] for k in range(3)]
        Yn = [_comb(((ca, T[k]), (sa, Z[k]))) for k in range(3)]
        Zn = [_comb(((-sa, T[k]), (ca, Z[k]))) for k in range(3)]
        P = [_comb(((1.0, P[k]), (a, Xn[k]), (d, Z[k]))) for k in range(3)]
        X, Y, Z = Xn, Yn, Zn
    if keep:
        origins.append(P)
        frames.append((X, Y, Z, P))
    tR, tp = chain.tool_R, chain.tool_p
    Pt = [_comb(((1.0, P[k]), (tp[0], X[k]), (tp[1], Y[k]), (tp[2], Z[k]))) for k in range(3)]
    cols = [[_comb(((tR[0, j], X[k]), (tR[1, j], Y[k]), (tR[2, j], Z[k]))) for k in range(3)] for j in range(3)]
    return cols[0], cols[1], cols[2], Pt, axes, origins, frames


def _chain_joints(model: RobotModel, q: np.ndarray) -> tuple[int, _Chain, np.ndarray]:
    """(N, the model's DH chain constants, joints (N,6) deg) of joints q (N,6) or (6,) deg; each chunk of
    the work turns its own rows into DH angles (_chunk_frames), on the pool's threads."""
    q = _as_joints(q)
    return q.shape[0], model.derived("kinematics.chain", _Chain), q


def _chunk_frames(model: RobotModel, chain: _Chain, q: np.ndarray, keep: bool):
    """_frames of joints q (k,6) deg, a chunk of a batch: its DH angles made here, on the worker's thread
    (no (N,6) temporaries for the whole batch)."""
    th = model.to_dh(q).T
    return _frames(chain, np.cos(th), np.sin(th), keep=keep)


def fk(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """World -> TCP poses (N,4,4), mm, for controller joint angles q (N,6) or (6,) in degrees."""
    n, chain, q = _chain_joints(model, q)
    out = np.zeros((n, 4, 4))
    out[:, 3, 3] = 1.0

    def work(lo: int, hi: int) -> None:
        X, Y, Z, P, *_ = _chunk_frames(model, chain, q[lo:hi], keep=False)
        o = out[lo:hi]
        for k in range(3):
            o[:, k, 0] = X[k]
            o[:, k, 1] = Y[k]
            o[:, k, 2] = Z[k]
            o[:, k, 3] = P[k]

    chunked(n, work)
    return out


def wrench_torques(model: RobotModel, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Joint torques (N,6) (N*mm) of a wrench (6,) or (N,6) at the TCP in the world frame of fk (force N,
    moment N*mm): J^T w with J the world-frame geometric Jacobian, each joint's sign_i (z_i x (p - o_i)
    . F + z_i . M) from one chain walk, without forming the (N,6,6) Jacobian."""
    n, chain, q = _chain_joints(model, q)
    w = np.broadcast_to(np.asarray(wrench, dtype=float), (n, 6))
    sign = model.joint_sign
    out = np.empty((n, 6))

    def work(lo: int, hi: int) -> None:
        _, _, _, P, axes, origins, _ = _chunk_frames(model, chain, q[lo:hi], keep=True)
        F, M = w[lo:hi, :3].T, w[lo:hi, 3:].T
        for i in range(6):
            z = axes[i]
            r = [P[k] - origins[i][k] for k in range(3)]
            v = (z[1] * r[2] - z[2] * r[1], z[2] * r[0] - z[0] * r[2], z[0] * r[1] - z[1] * r[0])
            out[lo:hi, i] = sign[i] * (
                v[0] * F[0] + v[1] * F[1] + v[2] * F[2] + z[0] * M[0] + z[1] * M[1] + z[2] * M[2]
            )

    chunked(n, work)
    return out


def jacobian(model: RobotModel, q: np.ndarray, frame: str = "base") -> np.ndarray:
    """Geometric Jacobian (N,6,6) at the TCP w.r.t. controller angles in radians.

    Rows are (vx, vy, vz) in mm/rad and (wx, wy, wz) in rad/rad; columns are joints. frame:
    "world" (the frame of fk's poses), "base" (the robot base, DH frame 0) or "tool" (TCP).
    """
    if frame not in ("world", "base", "tool"):
        raise InputError(f"jacobian frame: expected 'world', 'base' or 'tool', got {frame!r}")
    n, chain, q = _chain_joints(model, q)
    sign = model.joint_sign
    out = np.empty((n, 6, 6))
    Rb = model.base[:3, :3]

    def work(lo: int, hi: int) -> None:
        X, Y, Z, P, axes, origins, _ = _chunk_frames(model, chain, q[lo:hi], keep=True)
        m = hi - lo
        o = out[lo:hi]
        for i in range(6):
            z = [np.broadcast_to(np.asarray(v, dtype=float), (m,)) for v in axes[i]]
            r = [P[k] - origins[i][k] for k in range(3)]
            v = (z[1] * r[2] - z[2] * r[1], z[2] * r[0] - z[0] * r[2], z[0] * r[1] - z[1] * r[0])
            for k in range(3):
                o[:, k, i] = sign[i] * v[k]
                o[:, 3 + k, i] = sign[i] * z[k]
        if frame == "tool":
            # Express in the TCP frame: rows become R^T rows (R's columns are X, Y, Z).
            lin = o[:, :3, :].copy()
            ang = o[:, 3:, :].copy()
            for r_, C in enumerate((X, Y, Z)):
                o[:, r_, :] = C[0][:, None] * lin[:, 0] + C[1][:, None] * lin[:, 1] + C[2][:, None] * lin[:, 2]
                o[:, 3 + r_, :] = C[0][:, None] * ang[:, 0] + C[1][:, None] * ang[:, 1] + C[2][:, None] * ang[:, 2]

    chunked(n, work)
    if frame == "base" and not np.allclose(Rb, np.eye(3)):
        out[:, :3] = np.einsum("ji,njk->nik", Rb, out[:, :3])
        out[:, 3:] = np.einsum("ji,njk->nik", Rb, out[:, 3:])
    return out


def tcp_positions(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The TCP positions (N,3) mm of fk(model, q), bit for bit, without the rotations (3 numbers a pose, not 16)."""
    n, chain, q = _chain_joints(model, q)
    out = np.empty((n, 3))

    def work(lo: int, hi: int) -> None:
        P = _chunk_frames(model, chain, q[lo:hi], keep=False)[3]
        for k in range(3):
            out[lo:hi, k] = P[k]

    chunked(n, work)
    return out


def fk_and_origins(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fk(model, q) (N,4,4) and joint_origins(model, q) (N,7,3), mm, from one walk of the chain."""
    n, chain, q = _chain_joints(model, q)
    poses = np.zeros((n, 4, 4))
    poses[:, 3, 3] = 1.0
    out = np.empty((n, 7, 3))

    def work(lo: int, hi: int) -> None:
        X, Y, Z, P, _, origins, _ = _chunk_frames(model, chain, q[lo:hi], keep=True)
        o = poses[lo:hi]
        for k in range(3):
            o[:, k, 0], o[:, k, 1], o[:, k, 2], o[:, k, 3] = X[k], Y[k], Z[k], P[k]
        for i, p in enumerate(origins):
            for k in range(3):
                out[lo:hi, i, k] = p[k]

    chunked(n, work)
    return poses, out


def dh_frames(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The DH frames (N,7,4,4) in the world frame for joints q (N,6) deg: frame 0 (the base) .. frame 6
    (the flange), from the same chain walk as fk (a drawing of the links)."""
    n, chain, q = _chain_joints(model, q)
    out = np.zeros((n, 7, 4, 4))
    out[:, :, 3, 3] = 1.0

    def work(lo: int, hi: int) -> None:
        *_, frames = _chunk_frames(model, chain, q[lo:hi], keep=True)
        for f, cols in enumerate(frames):
            for j, col in enumerate(cols):
                for k in range(3):
                    out[lo:hi, f, k, j] = col[k]

    chunked(n, work)
    return out


def joint_origins(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """DH frame origins (N,7,3) mm in the world frame for joints q (N,6) deg: o_0 (the base) .. o_6 (the flange)."""
    n, chain, q = _chain_joints(model, q)
    out = np.empty((n, 7, 3))

    def work(lo: int, hi: int) -> None:
        _, _, _, _, _, origins, _ = _chunk_frames(model, chain, q[lo:hi], keep=True)
        for i, o in enumerate(origins):
            for k in range(3):
                out[lo:hi, i, k] = o[k]

    chunked(n, work)
    return out


def manipulability(model: RobotModel, q: np.ndarray, length_mm: float = 1000.0) -> np.ndarray:
    """Yoshikawa manipulability sqrt(det(J J^T)) = |det J| (N,), translational rows divided by length_mm."""
    J = jacobian(model, q)
    J[:, :3] /= length_mm
    return np.abs(np.linalg.det(J))


def min_singular_value(model: RobotModel, q: np.ndarray, length_mm: float = 1000.0) -> np.ndarray:
    """Smallest singular value of the Jacobian (N,), translational rows divided by length_mm."""
    J = jacobian(model, q)
    J[:, :3] /= length_mm
    return np.linalg.svd(J, compute_uv=False)[:, -1]


class _IKGeometry:
    """Constants of the ortho-parallel / spherical-wrist decomposition of a RobotModel."""

    def __init__(self, model: RobotModel):
        dh = model.dh_rad
        d, a, alpha = dh[:, 0], dh[:, 1], dh[:, 2]
        ca, sa = np.cos(alpha), np.sin(alpha)
        problems = []
        for i, want in ((0, "+-90"), (1, "0"), (2, "+-90"), (3, "+-90"), (4, "+-90"), (5, "0")):
            ok = abs(ca[i]) < 1e-9 if want == "+-90" else abs(sa[i]) < 1e-9 and ca[i] > 0
            if not ok:
                problems.append(f"alpha{i + 1} = {np.degrees(alpha[i]):g} deg (expected {want})")
        for name, v in (("a4", a[3]), ("a5", a[4]), ("a6", a[5]), ("d5", d[4])):
            if abs(v) > 1e-9:
                problems.append(f"{name} = {v:g} mm (expected 0 for a spherical wrist)")
        if a[1] <= 0:
            problems.append(f"a2 = {a[1]:g} mm (expected > 0)")
        if problems:
            raise UnsupportedRobotError(
                f"{model.name} ({model.source}): the closed-form IK needs an ortho-parallel arm with a "
                "spherical wrist; " + "; ".join(problems)
            )
        self.d1, self.a1, self.a2, self.d6 = float(d[0]), float(a[0]), float(a[1]), float(d[5])
        self.s = float(d[1] + d[2])  # lateral offset along z1
        self.sa1, self.sa3, self.sa4, self.sa5 = (float(np.sign(sa[i])) for i in (0, 2, 3, 4))
        vx, vy = float(a[2]), float(-self.sa3 * d[3])  # forearm vector in frame 2 at theta3 = 0
        self.vnorm = float(np.hypot(vx, vy))
        self.psi = float(np.arctan2(vy, vx))
        if self.vnorm <= 0:
            raise UnsupportedRobotError(f"{model.name}: a3 and d4 are both zero")
        self.offset = dh[:, 3].copy()
        self.sign = model.joint_sign.copy()
        self.lower = model.joint_limits[:, 0].copy()
        self.upper = model.joint_limits[:, 1].copy()
        # degrees-per-radian scale and shift per joint for q = (theta - offset) * sign
        self.scale = (np.degrees(1.0) * self.sign)[None, :, None]
        self.shift = (-np.degrees(self.offset) * self.sign)[None, :, None]
        eps = 1e-9
        # after wrapping into [-180, 180) a joint can only need +360 if its upper limit is >= 180,
        # -360 if its lower limit is < -180, and a limit check if its range misses part of a turn
        self.wrap_up = [j for j in range(6) if self.upper[j] + eps >= 180.0 and self.lower[j] > -180.0]
        self.wrap_down = [j for j in range(6) if self.lower[j] - eps < -180.0 and self.upper[j] < 180.0]
        self.limited = [j for j in range(6) if not (self.lower[j] <= -180.0 + eps and self.upper[j] >= 180.0 - eps)]
        self.base_inv = np.linalg.inv(model.base)
        self.tool_inv = np.linalg.inv(model.tool)
        self.base_identity = bool(np.allclose(model.base, np.eye(4), atol=0, rtol=0))
        self.tool_rot_identity = bool(np.array_equal(model.tool[:3, :3], np.eye(3)))


def _ik_geometry(model: RobotModel) -> _IKGeometry:
    return model.derived("kinematics.ik", _IKGeometry)


def ik(
    model: RobotModel, T: np.ndarray, limits: bool = True, branches: Sequence[int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """All eight closed-form IK branches for world -> TCP poses T (N,4,4) or (4,4).

    Returns q (N,8,6) in controller degrees (wrapped into the joint limits where a 360 deg
    equivalent fits; NaN where a branch does not exist) and valid (N,8): the branch exists
    and, with limits=True, lies inside the joint limits. Branch order: BRANCHES.
    `branches` (indices into BRANCHES) computes only those, in that order: (N,len,6).
    """
    wanted = list(range(8)) if branches is None else [int(b) for b in branches]
    if any(not 0 <= b < 8 for b in wanted):
        raise InputError(f"ik branches must be indices 0..7, got {wanted}")
    geo = _ik_geometry(model)
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise InputError(f"poses: expected shape (N, 4, 4) or (4, 4), got {T.shape}")
    T = T.reshape(-1, 4, 4)
    n = T.shape[0]
    q_out = np.empty((n, len(wanted), 6))
    exists = np.empty((n, len(wanted)), dtype=bool)

    def work(lo: int, hi: int) -> None:
        flange = _flange_frames(geo, T[lo:hi])
        qs, ok = _dh_solutions(geo, flange, wanted)
        q, good = _controller_angles(geo, qs, ok, limits)
        q_out[lo:hi] = q.transpose(2, 0, 1)
        exists[lo:hi] = good.T

    chunked(n, work)
    return q_out, exists


def _flange_frames(geo: _IKGeometry, T: np.ndarray) -> tuple[np.ndarray, ...]:
    """Base-frame flange axes and wrist centre (mm) of TCP poses T (m,4,4):
    (ax, ay, az, nx, ny, nz, wx, wy, wz), each (m,)."""
    F = T if geo.base_identity else geo.base_inv @ T
    if not geo.tool_rot_identity:
        F = F @ geo.tool_inv
    # one transposing copy, so that every element below is a contiguous (m,) row
    C = F[:, :3, :].reshape(-1, 12).T.copy()
    R = C[:12].reshape(3, 4, -1)
    px, py, pz = C[3], C[7], C[11]
    if geo.tool_rot_identity:
        tp = -geo.tool_inv[:3, 3]  # the tool's translation (inverse of a pure translation)
        px = px - _comb(((tp[0], R[0, 0]), (tp[1], R[0, 1]), (tp[2], R[0, 2])))
        py = py - _comb(((tp[0], R[1, 0]), (tp[1], R[1, 1]), (tp[2], R[1, 2])))
        pz = pz - _comb(((tp[0], R[2, 0]), (tp[1], R[2, 1]), (tp[2], R[2, 2])))
    ax, ay, az = R[0, 2], R[1, 2], R[2, 2]  # flange z = z5
    nx, ny, nz = R[0, 0], R[1, 0], R[2, 0]  # flange x
    return ax, ay, az, nx, ny, nz, px - geo.d6 * ax, py - geo.d6 * ay, pz - geo.d6 * az


def _shoulder_angles(geo: _IKGeometry, wx: np.ndarray, wy: np.ndarray):
    """J1 of both shoulders as [(theta1, cos, sin)] and where the lateral offset can be met (None: always).

    Eq 25 generalised: r sin(theta1 - phi) = sa1 * s, s the lateral offset."""
    r = np.hypot(wx, wy)
    phi = np.arctan2(wy, wx)
    if geo.s != 0.0:
        ratio = geo.sa1 * geo.s / np.maximum(r, 1e-300)
        beta = np.arcsin(np.clip(ratio, -1.0, 1.0))
        return [(t1, np.cos(t1), np.sin(t1)) for t1 in (phi + beta, phi + np.pi - beta)], np.abs(ratio) <= 1.0
    rs = np.where(r > 0, r, 1.0)
    c1 = np.where(r > 0, wx / rs, 1.0)
    s1 = wy / rs
    return [(phi, c1, s1), (phi + np.pi, -c1, -s1)], None


def _arm_terms(geo: _IKGeometry, c1, s1, wx, wy, wz):
    """The planar J2/J3 problem of one shoulder: (reach, tau, delta, gam, hx, hy, A, B), each (m,)."""
    x1 = c1 * wx + s1 * wy - geo.a1
    y1 = geo.sa1 * (wz - geo.d1)
    a2, vn = geo.a2, geo.vnorm
    rho2 = x1 * x1 + y1 * y1
    # J3 (eq 26 generalised): rho^2 = a2^2 + |v|^2 + 2 a2 |v| cos(theta3 + psi)
    kappa = (rho2 - (a2 * a2 + vn * vn)) * (1.0 / (2.0 * a2 * vn))
    reach = np.abs(kappa) <= 1.0 + 1e-10
    kappa = np.clip(kappa, -1.0, 1.0)
    sk = np.sqrt(1.0 - kappa * kappa)
    gx = a2 + vn * kappa
    tau = np.arctan2(sk, kappa)  # theta3 + psi for the e = +1 elbow; negated for e = -1
    delta = np.arctan2(vn * sk, gx)  # angle of (upper arm + forearm) in frame 2, likewise
    gam = np.arctan2(y1, x1)  # angle of the wrist centre in frame 1
    # unit complex numbers: e^{i t23} = (x1 + i y1)/rho * (A + i e B) * e^{-i psi}, with
    # A = (a2 kappa + |v|)/|g|, B = a2 sk/|g|, |g| = |(gx, e |v| sk)|  (eq 27 composed)
    rho = np.sqrt(rho2)
    rho = np.where(rho > 0, rho, 1.0)
    cpsi, spsi = np.cos(geo.psi), np.sin(geo.psi)
    hx = (x1 * cpsi + y1 * spsi) / rho
    hy = (y1 * cpsi - x1 * spsi) / rho
    ginv = 1.0 / np.maximum(np.hypot(gx, vn * sk), 1e-300)
    return reach, tau, delta, gam, hx, hy, (a2 * kappa + vn) * ginv, (a2 * sk) * ginv


def _wrist_angles(geo: _IKGeometry, c23, s23, zA0, zB1, zB2, xA0, xB1, xB2):
    """DH theta4..6 (noflip) of one arm solution from R36 = R03^T R06 (eqs 28-30 generalised)."""
    # Rz(-t23) and Rx(-a3): columns z and x of R36
    z0 = c23 * zA0 + s23 * zB1
    z1 = geo.sa3 * zB2
    z2 = -geo.sa3 * (c23 * zB1 - s23 * zA0)
    x0 = c23 * xA0 + s23 * xB1
    x1_ = geo.sa3 * xB2
    x2 = -geo.sa3 * (c23 * xB1 - s23 * xA0)
    # z36 = (sa5 s5 c4, sa5 s5 s4, -sa4 sa5 c5)
    c5 = (-geo.sa4 * geo.sa5) * z2
    h = np.hypot(z0, z1)
    t5 = np.arctan2(h, c5)
    regular = h > 1e-12
    hs = np.where(regular, h, 1.0)
    c4 = np.where(regular, (geo.sa5 * z0) / hs, 1.0)
    s4 = np.where(regular, (geo.sa5 * z1) / hs, 0.0)
    t4 = np.arctan2(s4, c4)
    # theta6: Rx(-a5) Rz(-t5) Rx(-a4) Rz(-t4) x36 = (c6, s6, 0)
    u0 = c4 * x0 + s4 * x1_
    u1 = c4 * x1_ - s4 * x0
    t6 = np.arctan2((-geo.sa4 * geo.sa5) * u1, c5 * u0 + (geo.sa4 * h) * x2)
    return t4, t5, t6


def _dh_solutions(geo: _IKGeometry, flange, wanted: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """DH angles (B,6,m) rad of the branches `wanted` and whether each exists (B,m)."""
    ax, ay, az, nx, ny, nz, wx, wy, wz = flange
    slot = {b: k for k, b in enumerate(wanted)}
    qs = np.empty((len(wanted), 6, len(wx)))
    ok = np.empty((len(wanted), len(wx)), dtype=bool)
    shoulders, lat_ok = _shoulder_angles(geo, wx, wy)
    for sh, (t1, c1, s1) in enumerate(shoulders):
        if not any(b // 4 == sh for b in wanted):
            continue
        reach, tau, delta, gam, hx, hy, A, B = _arm_terms(geo, c1, s1, wx, wy, wz)
        if lat_ok is not None:
            reach &= lat_ok
        # R03^T on the flange x and z columns, first Rz(-t1) then Rx(-a1)
        zA0, zA1 = c1 * ax + s1 * ay, c1 * ay - s1 * ax
        xA0, xA1 = c1 * nx + s1 * ny, c1 * ny - s1 * nx
        zB1, zB2 = geo.sa1 * az, -geo.sa1 * zA1
        xB1, xB2 = geo.sa1 * nz, -geo.sa1 * xA1
        for el in range(2):
            b = 4 * sh + 2 * el
            if b not in slot and b + 1 not in slot:
                continue
            e = -geo.sa1 if el == 0 else geo.sa1  # elbow "up" lies above the shoulder-wrist line
            c23 = hx * A - e * hy * B
            s23 = hy * A + e * hx * B
            t4, t5, t6 = _wrist_angles(geo, c23, s23, zA0, zB1, zB2, xA0, xB1, xB2)
            arm = (t1, gam - e * delta, e * tau - geo.psi)
            # the flipped wrist (t4 + pi, -t5, t6 + pi) gives the same R36 for alpha4, alpha5 = +-90
            for w, wrist in enumerate(((t4, t5, t6), (t4 + np.pi, -t5, t6 + np.pi))):
                if b + w in slot:
                    k = slot[b + w]
                    for j, v in enumerate(arm + wrist):
                        qs[k, j] = v
                    ok[k] = reach
    return qs, ok


def _controller_angles(geo: _IKGeometry, qs: np.ndarray, ok: np.ndarray, limits: bool) -> tuple[np.ndarray, np.ndarray]:
    """DH radians (B,6,m) -> controller degrees wrapped into [-180, 180) (or by a turn into the
    limits), NaN where no solution; and valid (B,m): exists and, with limits, inside them."""
    q = qs * geo.scale + geo.shift  # q = (theta - offset) * sign
    q = np.remainder(q + 180.0, 360.0)
    q -= 180.0
    for j in geo.wrap_up:  # whole-turn shifts only on joints whose limits can take them
        q[:, j] = np.where(
            (q[:, j] < geo.lower[j] - 1e-9) & (q[:, j] + 360.0 <= geo.upper[j] + 1e-9), q[:, j] + 360.0, q[:, j]
        )
    for j in geo.wrap_down:
        q[:, j] = np.where(
            (q[:, j] > geo.upper[j] + 1e-9) & (q[:, j] - 360.0 >= geo.lower[j] - 1e-9), q[:, j] - 360.0, q[:, j]
        )
    good = ok
    if limits:
        for j in geo.limited:
            good = good & (q[:, j] >= geo.lower[j] - 1e-9) & (q[:, j] <= geo.upper[j] + 1e-9)
    return np.where(ok[:, None, :], q, np.nan), good


def _dh(model: RobotModel, q: np.ndarray) -> np.ndarray:
    return model.to_dh(_as_joints(q))


def wrist_centre_radius(model: RobotModel, q: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """Distance (N,) in mm of the wrist centre from the J1 axis, for joint angles q (N,6) deg."""
    geo = _ik_geometry(model)
    th = _dh(model, q) if theta is None else theta
    x1 = geo.a2 * np.cos(th[:, 1]) + geo.vnorm * np.cos(th[:, 1] + th[:, 2] + geo.psi)
    return np.hypot(geo.a1 + x1, geo.s)


def elbow_angle(model: RobotModel, q: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """Angle (N,) in degrees between the upper arm and the wrist-centre vector's line; 0 = stretched/folded."""
    geo = _ik_geometry(model)
    th = _dh(model, q) if theta is None else theta
    return np.degrees(np.abs(np.arcsin(np.sin(th[:, 2] + geo.psi))))


def wrist_angle(model: RobotModel, q: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """|sin|-distance (N,) in degrees of DH theta5 from 0 or 180 (the wrist singularity)."""
    th = _dh(model, q) if theta is None else theta
    return np.degrees(np.abs(np.arcsin(np.sin(th[:, 4]))))


def singularity_flags(
    model: RobotModel,
    q: np.ndarray,
    wrist_deg: float = 5.0,
    shoulder_mm: float = 50.0,
    elbow_deg: float = 5.0,
) -> np.ndarray:
    """Flag bits (N,) (robot.jointpath NEAR_*) for joint angles q (N,6) in degrees."""
    theta = _dh(model, q)
    flags = np.zeros(theta.shape[0], dtype=np.uint8)
    flags[wrist_angle(model, q, theta) < wrist_deg] |= NEAR_WRIST_SINGULARITY
    flags[wrist_centre_radius(model, q, theta) < shoulder_mm] |= NEAR_SHOULDER_SINGULARITY
    flags[elbow_angle(model, q, theta) < elbow_deg] |= NEAR_ELBOW_SINGULARITY
    return flags


@dataclass(frozen=True)
class Unwrapped:
    """One IK branch's joint path made continuous and shifted by whole turns (see unwrap_in_limits).

    q (..., P, 6) deg; shift (..., 6) the whole turns added (deg); margin (...) the smallest
    joint-limit margin over the path (deg, negative outside); fits (...) some whole-turn shift
    puts every joint inside its limits; first_jump (...) the first point whose step from the
    previous one exceeds max_step_deg on some joint (-1: none).
    """

    q: np.ndarray
    shift: np.ndarray
    margin: np.ndarray
    fits: np.ndarray
    first_jump: np.ndarray


def unwrap_in_limits(
    Q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_step_deg: float | None = None,
    *,
    free_steps: np.ndarray | None = None,
    ref: np.ndarray | None = None,
    clamp: bool = True,
) -> Unwrapped:
    """Branch-consistent joints from one branch's per-point IK solutions Q (..., P, 6) in degrees.

    Each step takes the 360-degree equivalent nearest zero (the minimum joint change of Paper I
    §4.2, as the controller turns a joint the short way). Then each joint is shifted by whole
    turns: towards ref (..., 6) deg if given, else so that its range sits in the middle of its
    limits (lower, upper (6,) deg); with clamp, only by shifts that keep the path inside the
    limits when one does. free_steps (..., P) marks points whose incoming step is not held
    to max_step_deg (joint-interpolated moves).
    """
    Q = np.asarray(Q, dtype=float)
    d = np.diff(Q, axis=-2)
    d -= 360.0 * np.round(d / 360.0)
    lead = Q.shape[:-2]
    first_jump = np.full(lead, -1)
    if max_step_deg is not None and d.shape[-2]:
        big = max_over_last(np.abs(d)) > max_step_deg
        if free_steps is not None:
            big &= ~np.asarray(free_steps, dtype=bool)[..., 1:]
        first_jump = np.where(big.any(axis=-1), big.argmax(axis=-1) + 1, -1)
    np.cumsum(d, axis=-2, out=d)
    q = np.concatenate([Q[..., :1, :], Q[..., :1, :] + d], axis=-2)
    qmin, qmax = column_min(q), column_max(q)
    kmin = np.ceil((lower - qmin) / 360.0 - 1e-12)
    kmax = np.floor((upper - qmax) / 360.0 + 1e-12)
    toward = (np.asarray(ref, dtype=float) - Q[..., 0, :]) if ref is not None else (lower + upper - qmin - qmax) / 2.0
    k = np.round(toward / 360.0)
    if clamp:
        k = np.clip(k, kmin, kmax)
    shift = 360.0 * k
    margin = np.minimum(qmin + shift - lower, upper - qmax - shift).min(axis=-1)
    q += shift[..., None, :]
    return Unwrapped(q, shift, margin, (kmin <= kmax).all(axis=-1), first_jump)


def inside_limits(model: RobotModel, Q: np.ndarray) -> np.ndarray:
    """Q (..., 6) as ik wrapped it: has every joint a place inside the limits? (...) bool."""
    geo = _ik_geometry(model)
    inside = np.ones(Q.shape[:-1], dtype=bool)
    for j in geo.limited:  # the others always fit after wrapping
        inside &= (Q[..., j] >= geo.lower[j] - 1e-9) & (Q[..., j] <= geo.upper[j] + 1e-9)
    return inside


def branch_of(model: RobotModel, q: np.ndarray, tol_deg: float = 1e-6) -> np.ndarray:
    """IK branch index (N,) of each joint configuration q (N,6) deg; -1 where none matches.

    Where branches coincide (at a singularity) the lowest index is reported.
    """
    q = _as_joints(q)
    Q, exists = ik(model, fk(model, q), limits=False)
    diff = max_over_last(np.abs(np.remainder(Q - q[:, None, :] + 180.0, 360.0) - 180.0))
    diff = np.where(exists, diff, np.inf)
    best = np.argmin(diff, axis=1)
    return np.where(diff[np.arange(len(q)), best] <= tol_deg, best, -1)
