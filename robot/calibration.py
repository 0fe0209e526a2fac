"""The cell as measured: a tool's TCP from poses that hold its tip at one point, and a plane (the
build plate, a fixture's top) from touched points. Lengths in mm, angles in degrees.

TCP, the "4-point" method taken to N >= 4 poses: pose i puts the flange at (R_i, p_i) (forward
kinematics of the joint angles read from the pendant) while the tip t (flange frame) stays at one
point P (robot base frame): R_i t + p_i = P, i.e. [R_i  -I] [t; P] = -p_i, linear in (t, P) and
solved by least squares over the 3N equations. A direction of t the poses do not observe is a
null direction of that matrix: one orientation leaves all of t unobserved, turns about a single
axis u leave t's component along u (the matrix's smallest right singular vector). The 95 %
intervals are the half-widths of the joint 95 % confidence ellipsoid of t (F-distribution, the
noise from the residuals): all three values lie inside their intervals together with 95 %
confidence, so each one alone does with more.

Tool axis (optional): from a pose that backs the tool away from the fixed point along its own axis
(orientation held), the fixed point lies on the axis ahead of the tip, so the axis pointing out of
the tip is -R^T (w - P) / |w - P| in the flange frame, w the tip at that pose.

Plane: z = a (x - x0) + b (y - y0) + c by least squares over the points (a touch probe and a
probe grid both measure height), the coefficients' covariance heteroscedasticity-consistent (HC3:
each point's own residual, as points far from the robot carry more of its joints' noise), the
height's interval from Student's t and the tilt's from the slopes' covariance. A box fixture's
frame is the 3-point user frame on that plane: its top's corner (the first point), x towards the
second point, z the plane's normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from robot.exceptions import InputError
from robot.kinematics import fk, ik, inside_limits, singularity_flags, tcp_positions
from robot.model import RobotModel

#: Fewest poses for a TCP: 3N - 6 >= 6 degrees of freedom left for the noise estimate.
MIN_TCP_POSES = 4
#: Fewest points for a plane: three fix it, the fourth gives its error.
MIN_PLANE_POINTS = 4
#: Largest condition number of the (scaled) TCP design matrix accepted: beyond it a direction of
#: the TCP is not observed (about 1.5 deg of tilt between poses at this bound).
MAX_CONDITION = 100.0
#: Fewest mm a pose that backs away along the tool's axis must move for the axis to be measured.
MIN_AXIS_MOVE_MM = 20.0
#: Confidence of every interval robohm states for a measured value.
CONFIDENCE = 0.95


@dataclass(frozen=True)
class TcpFit:
    """A TCP fitted to poses holding the tip at one point: tcp_mm (3,) flange -> tip, point_mm (3,)
    the fixed point (base frame), their 95 % half-widths (3,), each pose's residual_mm (N,) (its tip's
    distance from the fixed point), rms_mm (per coordinate), condition (of the scaled design matrix),
    axis (3,) the tool's axis out of the tip in the flange frame and its 95 % half-width (deg), or None."""

    tcp_mm: np.ndarray
    point_mm: np.ndarray
    tcp_ci_mm: np.ndarray
    point_ci_mm: np.ndarray
    residual_mm: np.ndarray
    rms_mm: float
    condition: float
    axis: np.ndarray | None = None
    axis_ci_deg: float | None = None

    def frame(self, nominal: np.ndarray) -> np.ndarray:
        """Flange -> TCP (4x4): the fitted tip; the nominal TCP's rotation (4x4 `nominal`), turned so
        that its z is the measured axis when one was measured (its turn about z kept)."""
        T = np.array(nominal, dtype=float)
        T[:3, 3] = self.tcp_mm
        if self.axis is not None:  # nominal z -> the flange's z -> the measured axis
            T[:3, :3] = rotation_onto_z(self.axis) @ rotation_onto_z(T[:3, 2]).T @ T[:3, :3]
        return T


@dataclass(frozen=True)
class PlaneFit:
    """A plane fitted to points (N,3) mm: height_mm at (x0, y0), slopes (a, b) dz/dx, dz/dy, tilt_deg
    (the normal's angle from vertical), the 95 % half-widths of height and tilt, each point's
    residual_mm (N,) (measured minus fitted height), rms_mm, the points' xy extent (xmin, xmax, ymin, ymax),
    the coefficients' covariance and the t quantile of the intervals."""

    centre_xy: tuple[float, float]
    height_mm: float
    slopes: tuple[float, float]
    height_ci_mm: float
    tilt_deg: float
    tilt_ci_deg: float
    residual_mm: np.ndarray
    rms_mm: float
    extent: tuple[float, float, float, float]
    cov: np.ndarray  # (a, b, c)'s covariance (3,3)
    t_quantile: float  # Student's t for the 95 % intervals

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The plane's height (mm) at x, y (mm)."""
        return (
            self.height_mm
            + self.slopes[0] * (np.asarray(x) - self.centre_xy[0])
            + self.slopes[1] * (np.asarray(y) - self.centre_xy[1])
        )

    def height_ci_at(self, x: float, y: float) -> float:
        """95 % half-width (mm) of the plane's height at x, y (mm)."""
        g = np.array([x - self.centre_xy[0], y - self.centre_xy[1], 1.0])
        return float(self.t_quantile * np.sqrt(g @ self.cov @ g))


def rotation_onto_z(axis: np.ndarray) -> np.ndarray:
    """The smallest rotation (3,3) taking the z axis onto the unit vector `axis` (Rodrigues)."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(z, a), float(z @ a)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def flange_poses(model: RobotModel, q_deg: np.ndarray) -> np.ndarray:
    """Base -> flange poses (N,4,4) mm of controller joint angles (N,6) deg (the model's tool ignored)."""
    return fk(model.with_tool(np.eye(4)), np.asarray(q_deg, dtype=float).reshape(-1, 6))


def tcp_design(R: np.ndarray) -> np.ndarray:
    """The (3N, 6) matrix [R_i  -I] of the equations R_i t - P = -p_i for flange rotations R (N,3,3)."""
    n = len(R)
    A = np.zeros((n, 3, 6))
    A[:, :, :3] = R
    A[:, :, 3:] = -np.eye(3)
    return A.reshape(3 * n, 6)


def _observed(A: np.ndarray, where: str) -> float:
    """The scaled design matrix's condition number; InputError naming the TCP direction the poses
    do not observe when it exceeds MAX_CONDITION."""
    _, s, Vt = np.linalg.svd(A / np.sqrt(len(A) / 3), full_matrices=False)
    cond = float(s[0] / max(s[-1], 1e-300))
    if cond <= MAX_CONDITION:
        return cond
    if np.sum(s < s[0] / MAX_CONDITION) >= 3:
        raise InputError(
            f"{where}: every pose holds the tool in about the same orientation (condition number {cond:.3g} > "
            f"{MAX_CONDITION:g}): no direction of the TCP is observed; turn the tool between poses, "
            "tilted about at least two different axes"
        )
    d = Vt[-1, :3] / np.linalg.norm(Vt[-1, :3])
    d = np.round(d * np.sign(d[np.argmax(np.abs(d))]), 2) + 0.0  # no "-0.00"
    raise InputError(
        f"{where}: the poses do not observe the TCP along the flange's ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f}) "
        f"direction (condition number {cond:.3g} > {MAX_CONDITION:g}): every pose turns the tool about that "
        "one axis; add poses tilted about another axis"
    )


def solve_tcp(model: RobotModel, q_tip: np.ndarray, q_axis: np.ndarray | None = None, where: str = "poses") -> TcpFit:
    """The TCP of poses q_tip (N,6) deg that hold the tip at one point, by linear least squares, and
    the tool's axis from poses q_axis (M,6) deg backed away from that point along it (optional)."""
    q_tip = np.asarray(q_tip, dtype=float).reshape(-1, 6)
    n = len(q_tip)
    if n < MIN_TCP_POSES:
        raise InputError(f"{where}: {n} poses hold the tip at the point; at least {MIN_TCP_POSES} are needed")
    F = flange_poses(model, q_tip)
    A = tcp_design(F[:, :3, :3])
    b = -F[:, :3, 3].reshape(-1)
    cond = _observed(A, where)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    e = (A @ x - b).reshape(n, 3)  # R_i t + p_i - P: pose i's tip minus the fixed point
    dof = 3 * n - 6
    s2 = float((e**2).sum() / dof)
    C = np.linalg.inv(A.T @ A)
    # simultaneous 95 % half-widths: the box around the joint confidence ellipsoid of the three values
    scale = np.sqrt(3.0 * stats.f.ppf(CONFIDENCE, 3, dof) * s2)
    ci = scale * np.sqrt(np.diag(C))
    axis = axis_ci = None
    if q_axis is not None and len(q_axis):
        axis, axis_ci = _axis(model, np.asarray(q_axis, dtype=float).reshape(-1, 6), x[:3], x[3:], s2, where)
    return TcpFit(x[:3], x[3:], ci[:3], ci[3:], np.linalg.norm(e, axis=1), float(np.sqrt(s2)), cond, axis, axis_ci)


def _axis(model, q, t, P, s2, where) -> tuple[np.ndarray, float]:
    F = flange_poses(model, q)
    w = np.einsum("nij,j->ni", F[:, :3, :3], t) + F[:, :3, 3]
    d = w - P
    dist = np.linalg.norm(d, axis=1)
    short = np.flatnonzero(dist < MIN_AXIS_MOVE_MM)
    if len(short):
        raise InputError(
            f"{where}: axis pose {int(short[0]) + 1} backs the tip only {dist[short[0]]:.1f} mm from the fixed "
            f"point; at least {MIN_AXIS_MOVE_MM:g} mm along the tool's axis are needed to measure it"
        )
    local = -np.einsum("nji,nj->ni", F[:, :3, :3], d) / dist[:, None]  # -R^T (w - P) / |w - P|
    axis = local.mean(axis=0)
    axis /= np.linalg.norm(axis)
    # each direction's error across it: the tip's and the point's noise (sqrt(2) sigma) over the distance
    sigma = np.sqrt(2.0 * s2) / dist
    half = np.sqrt(stats.chi2.ppf(CONFIDENCE, 2)) * np.sqrt((sigma**2).sum()) / len(dist)
    return axis, float(np.degrees(half))


def fit_plane(points: np.ndarray, where: str = "points") -> PlaneFit:
    """The plane z = a (x - x0) + b (y - y0) + c of points (N,3) mm by least squares; InputError when
    there are too few points or they lie on a line."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(p)
    if n < MIN_PLANE_POINTS:
        raise InputError(
            f"{where}: {n} points; at least {MIN_PLANE_POINTS} are needed "
            "(three fix a plane, the fourth gives its error)"
        )
    c0 = p[:, :2].mean(axis=0)
    xy = p[:, :2] - c0
    s = np.linalg.svd(xy, compute_uv=False)
    across = float(s[-1] / np.sqrt(n))
    if across < 1.0 or s[-1] < 1e-3 * s[0]:
        raise InputError(
            f"{where}: the points lie on a line (they spread only {across:.2g} mm across it): a plane needs points "
            "that are not in a row; touch at least three corners"
        )
    G = np.column_stack([xy, np.ones(n)])
    coef, *_ = np.linalg.lstsq(G, p[:, 2], rcond=None)
    r = p[:, 2] - G @ coef
    dof = n - 3
    s2 = float(r @ r / dof)
    # heteroscedasticity-consistent (HC3) covariance: touched points far from the robot carry more of
    # the joints' noise than near ones, and those sit at the corners, where a pooled variance
    # (weighting each point by 1 - its leverage) underrates them
    inv = np.linalg.inv(G.T @ G)
    lev = np.einsum("ij,jk,ik->i", G, inv, G)
    w = r**2 / np.maximum(1.0 - lev, 1e-9) ** 2
    cov = inv @ (G.T * w) @ G @ inv
    t = float(stats.t.ppf(0.5 + CONFIDENCE / 2, dof))
    slope = float(np.hypot(coef[0], coef[1]))
    tilt = float(np.degrees(np.arctan(slope)))
    # the tilt's half-width: the slope vector's largest standard deviation, in degrees at this tilt
    tilt_ci = float(np.degrees(t * np.sqrt(np.linalg.eigvalsh(cov[:2, :2])[-1]) / (1.0 + slope**2)))
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    return PlaneFit(
        (float(c0[0]), float(c0[1])),
        float(coef[2]),
        (float(coef[0]), float(coef[1])),
        float(t * np.sqrt(cov[2, 2])),
        tilt,
        tilt_ci,
        r,
        float(np.sqrt(s2)),
        (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])),
        cov,
        t,
    )


def fixture_frame(points: np.ndarray, fit: PlaneFit, where: str = "points") -> tuple[np.ndarray, float]:
    """The frame (4x4) of a box fixture's top from points (N,3) mm touched on it, the first at a corner
    and the second along the edge that is the box's x from it (the 3-point user frame, its plane fitted
    to all of them): origin the corner on the plane, z the plane's upward normal, x towards the second
    point; and the 95 % half-width (deg) of its turn about z (the edge's direction over its length)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    z = np.array([-fit.slopes[0], -fit.slopes[1], 1.0])
    z /= np.linalg.norm(z)
    off = (p[:, 2] - fit.height_at(p[:, 0], p[:, 1])) * z[2]  # each point's signed distance from the plane
    on = p - off[:, None] * z  # the points moved onto the fitted plane
    origin, edge = on[0], on[1] - on[0]
    length = float(np.linalg.norm(edge))
    if length < MIN_AXIS_MOVE_MM:
        raise InputError(
            f"{where}: the second point lies {length:.1f} mm from the first (the corner); touch it at least "
            f"{MIN_AXIS_MOVE_MM:g} mm along the fixture's x edge"
        )
    x = edge / length
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = origin
    yaw = float(np.degrees(fit.t_quantile * np.sqrt(2.0) * fit.rms_mm / length))
    return T, yaw


def tcp_plan(
    model: RobotModel, tcp: np.ndarray, point: np.ndarray, count: int = 8, tilt_deg: float = 30.0
) -> tuple[np.ndarray, float]:
    """Joint configurations (count, 6) deg that hold a tip at `tcp` (4x4 flange -> TCP) on `point`
    (3,) mm, its axis pointing down and tilted by up to tilt_deg about well-spread horizontal axes,
    inside the joint limits and away from singularities, chosen greedily to minimise the condition
    number of the TCP's design matrix; returns them and that condition number. InputError when
    fewer than MIN_TCP_POSES such poses exist at the point."""
    az = np.radians(np.arange(0.0, 360.0, 30.0))
    tilts = np.radians(np.array([0.5, 0.75, 1.0]) * tilt_deg)
    spins = np.radians(np.array([-60.0, 0.0, 60.0]))
    A, T, S = np.meshgrid(az, tilts, spins, indexing="ij")
    A, T, S = A.ravel(), T.ravel(), S.ravel()
    # tool axis down (z = -Z), tilted by T towards azimuth A, then turned by S about its own axis
    axis = np.column_stack([np.sin(T) * np.cos(A), np.sin(T) * np.sin(A), -np.cos(T)])
    frames = np.zeros((len(A), 4, 4))
    frames[:, :3, :3] = [_down_frame(a, s) for a, s in zip(axis, S)]
    frames[:, :3, 3] = np.asarray(point, dtype=float)
    frames[:, 3, 3] = 1.0
    held = model.with_tool(np.asarray(tcp, dtype=float))
    q_all, ok = ik(held, frames)
    for b in range(q_all.shape[1]):  # away from singularities, inside the limits
        qb = np.nan_to_num(q_all[:, b])
        ok[:, b] &= inside_limits(model, qb) & (singularity_flags(held, qb) == 0)
    branch = int(np.argmax(ok.sum(axis=0)))  # one arm configuration for every pose: the one most reach
    q, cand = q_all[:, branch], np.flatnonzero(ok[:, branch])
    if len(cand) < MIN_TCP_POSES:
        raise InputError(
            f"only {len(cand)} poses hold the tip at ({', '.join(f'{v:g}' for v in point)}) mm inside the joint "
            f"limits, away from singularities; choose a point nearer the middle of the robot's reach (--point)"
        )
    R = flange_poses(model, q[cand])[:, :3, :3]
    blocks = tcp_design(R).reshape(len(cand), 3, 6)
    chosen: list[int] = []
    for _ in range(min(count, len(cand))):
        base = blocks[chosen].reshape(-1, 6)
        stacked = np.concatenate([np.broadcast_to(base, (len(cand), *base.shape)), blocks], axis=1)
        s = np.linalg.svd(stacked, compute_uv=False)
        score = s[:, 0] / np.maximum(s[:, -1], 1e-300)
        score[chosen] = np.inf
        chosen.append(int(np.argmin(score)))
    A_sel = tcp_design(R[chosen])
    s = np.linalg.svd(A_sel / np.sqrt(len(chosen)), compute_uv=False)
    return q[cand][chosen], float(s[0] / s[-1])


def _down_frame(axis: np.ndarray, spin: float) -> np.ndarray:
    """A rotation (3,3) whose z is `axis`, its x the base x projected across it, turned by spin (rad)."""
    z = axis / np.linalg.norm(axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(spin), np.sin(spin)
    return np.column_stack([c * x + s * y, -s * x + c * y, z])


def touched_points(model: RobotModel, tcp: np.ndarray, q_deg: np.ndarray) -> np.ndarray:
    """The tip positions (N,3) mm, base frame, of joint angles (N,6) deg with the tool `tcp` (4x4)."""
    return tcp_positions(model.with_tool(np.asarray(tcp, dtype=float)), np.asarray(q_deg, dtype=float).reshape(-1, 6))
