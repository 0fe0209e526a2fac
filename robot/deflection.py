"""The loaded arm: joint deflection under a load, pre-compensated targets, and joint-stiffness
identification from measured TCP displacements (beyond Paper II, which maps stiffness only).

The joint-spring model of Paper II (links rigid, each joint a torsion spring k_j): a load with
joint torques tau(q) = J(q)^T w (N*mm; w the wrench at the point it acts on, in N and N*mm)
turns joint j by tau_j / k_j, so commanded joints q_c settle at the self-consistent loaded
joints q_a = q_c + K^-1 tau(q_a) (loaded_joints). To land the loaded arm on planned joints
q_p, command q_c = q_p - K^-1 tau(q_p) (precompensate): q_p is then the fixed point, exactly.

Identification: for small deflections the TCP moves by d = J C J^T w with C = diag(1/k_j), so
every measured displacement is linear in the six compliances: d = A c with A's column j equal
to J_j (J_j . w) (identify_stiffness). Angles in degrees at the interface, mm and N throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from robot.exceptions import InputError
from robot.kinematics import jacobian, tcp_positions, wrench_torques
from robot.model import RobotModel

#: Standard gravity, m/s^2.
GRAVITY = 9.81
#: Joint configurations the loaded arm's fixed point updates at once (each row settles on its own).
SETTLE_ROWS = 262_144


def load_torques(model: RobotModel, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Joint torques tau (N, 6) in N*mm of a wrench (6,) or (N, 6) acting at the model's TCP:
    force (N) and moment (N*mm) in the world frame of fk (tau = J^T w, kinematics.wrench_torques)."""
    return wrench_torques(model, np.atleast_2d(np.asarray(q, dtype=float)), wrench)


def gravity_model(model: RobotModel, mass_kg: float, com_mm) -> tuple[RobotModel, np.ndarray]:
    """The model whose TCP is the tool's centre of mass com_mm (3,) (flange frame, mm) and the
    tool's weight there: (model, wrench (6,) N and N*mm)."""
    com = np.eye(4)
    com[:3, 3] = np.asarray(com_mm, dtype=float)
    return model.with_tool(com), np.array([0.0, 0.0, -mass_kg * GRAVITY, 0.0, 0.0, 0.0])


def joint_deflection(model: RobotModel, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Joint deflections (N, 6) deg of joints q (N, 6) deg under a wrench at the model's TCP."""
    k = np.asarray(model.joint_stiffness, dtype=float) * 1000.0  # N*m/rad -> N*mm/rad
    out = load_torques(model, q, wrench)
    out /= k  # in place: no (N, 6) temporaries beside the torques
    return np.degrees(out, out=out)


def loaded_joints(
    model: RobotModel, q_cmd: np.ndarray, wrench: np.ndarray, tol_deg: float = 1e-10, max_iter: int = 50
) -> np.ndarray:
    """The loaded joints q_a (N, 6) deg that commanded joints q_cmd settle at: q_a = q_cmd +
    K^-1 tau(q_a), by fixed-point iteration (a contraction while the deflection is small).

    It stops when no joint moves by tol_deg in an iteration; the error left is the contraction
    factor (about 1e-3 for a stiff arm) times that: 1e-6 deg, nm at the TCP, takes three
    iterations, the default five."""
    q_cmd = np.atleast_2d(np.asarray(q_cmd, dtype=float))
    w = np.asarray(wrench, dtype=float)
    qa = q_cmd.copy()
    for _ in range(max_iter):  # each iteration is one batched Jacobian over the whole path
        change = 0.0
        for a in range(0, len(qa), SETTLE_ROWS):  # a block of rows at a time, in place: no (N,6) temporaries
            b = a + SETTLE_ROWS
            nxt = joint_deflection(model, qa[a:b], w[a:b] if w.ndim == 2 else w)
            nxt += q_cmd[a:b]
            change = np.max([change, np.abs(nxt - qa[a:b]).max(initial=0.0)])  # NaN stays NaN: never settled
            qa[a:b] = nxt
        if change < tol_deg:
            return qa
    raise InputError(
        f"the loaded arm does not settle within {max_iter} iterations: the load is too large for the joint stiffnesses"
    )


def precompensate(model: RobotModel, q_plan: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Commanded joints (N, 6) deg whose loaded pose is q_plan (N, 6) deg: q_plan - K^-1 tau(q_plan)."""
    q_plan = np.atleast_2d(np.asarray(q_plan, dtype=float))
    return q_plan - joint_deflection(model, q_plan, wrench)


@dataclass(frozen=True)
class ToolLoad:
    """A tool hung on the arm: the model with the tool's TCP, the model whose TCP is the tool's
    centre of mass, and the tool's weight there (N and N*mm, world frame)."""

    tool_model: RobotModel
    load_model: RobotModel
    wrench: np.ndarray

    @classmethod
    def of(cls, model: RobotModel, tcp: np.ndarray, mass_kg: float, com_mm) -> "ToolLoad":
        """The tool with flange -> TCP `tcp` (4x4), mass_kg at com_mm (3,) in the flange frame."""
        load_model, wrench = gravity_model(model, mass_kg, com_mm)
        return cls(model.with_tool(tcp), load_model, wrench)

    def loaded(self, q_cmd: np.ndarray, tol_deg: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
        """The joints (N,6) deg commanded joints settle at under the weight (to tol_deg, see
        loaded_joints), and their TCP positions (N,3) mm."""
        qa = self.settled(q_cmd, tol_deg)
        return qa, tcp_positions(self.tool_model, qa)

    def settled(self, q_cmd: np.ndarray, tol_deg: float = 1e-10) -> np.ndarray:
        """The joints (N,6) deg commanded joints settle at under the weight (to tol_deg, see loaded_joints)."""
        return loaded_joints(self.load_model, q_cmd, self.wrench, tol_deg)

    def tcp(self, q: np.ndarray) -> np.ndarray:
        """TCP positions (N,3) mm of joints q (N,6) deg, unloaded."""
        return tcp_positions(self.tool_model, q)

    def precompensate(self, q_plan: np.ndarray) -> np.ndarray:
        """Commanded joints (N,6) deg whose loaded pose is q_plan (see precompensate)."""
        return precompensate(self.load_model, q_plan, self.wrench)


@dataclass(frozen=True)
class StiffnessEstimate:
    """Joint stiffnesses k (6,) N*m/rad with their 95 % half-widths ci (6,) (NaN where not
    identified), identified (6,) bool, the residuals (M,) mm (or mrad for rotation rows), their
    RMS, and the regressor's condition number (columns scaled by the model's compliances)."""

    k: np.ndarray
    ci: np.ndarray
    identified: np.ndarray
    residuals: np.ndarray
    rms: float
    condition: float


def regressor(model: RobotModel, q: np.ndarray, wrench: np.ndarray, rotations: bool = False) -> np.ndarray:
    """A (N*r, 6), r = 3 (or 6 with rotations): TCP displacement (mm, and rad) per unit joint
    compliance (rad per N*mm), A[:, j] = J_j (J_j . w), for joints q (N, 6) deg under wrenches
    (N, 6) at the TCP."""
    J = jacobian(model, np.atleast_2d(np.asarray(q, dtype=float)), frame="world")
    w = np.broadcast_to(np.asarray(wrench, dtype=float), (len(J), 6))
    A = J * np.einsum("nij,ni->nj", J, w)[:, None, :]  # (N, 6 rows, 6 joints)
    return A[:, : (6 if rotations else 3)].reshape(-1, 6)


def scaled_condition(model: RobotModel, A: np.ndarray) -> float:
    """Condition number of A with its columns scaled by the model's joint compliances (each column
    is then the displacement a joint's deflection of the model's size causes)."""
    c0 = 1.0 / (np.asarray(model.joint_stiffness, dtype=float) * 1000.0)
    s = np.linalg.svd(A * c0, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def identify_stiffness(
    model: RobotModel,
    q: np.ndarray,
    wrench: np.ndarray,
    displacement: np.ndarray,
    max_relative_ci: float = 0.2,
) -> StiffnessEstimate:
    """Joint stiffnesses from measured TCP displacements: q (N, 6) deg, wrench (N, 6) N and N*mm
    at the TCP (world frame), displacement (N, 3) mm or (N, 6) mm and rad. Bounded least squares
    on the compliances (>= 0); a joint is identified when its compliance is positive and its 95 %
    interval is within max_relative_ci of it."""
    d = np.asarray(displacement, dtype=float)
    rotations = d.shape[1] == 6
    A = regressor(model, q, wrench, rotations)
    b = d.reshape(-1)
    scale = np.linalg.norm(A, axis=0)
    usable = scale > 1e-12 * max(scale.max(), 1e-300)
    As = np.where(usable, A / np.where(usable, scale, 1.0), 0.0)
    sol = lsq_linear(As[:, usable], b, bounds=(0.0, np.inf), method="bvls")
    cs = np.zeros(6)
    cs[usable] = sol.x
    c = np.where(usable, cs / np.where(usable, scale, 1.0), 0.0)
    r = A @ c - b
    dof = max(len(b) - int(usable.sum()), 1)
    sigma2 = float(r @ r) / dof
    cov = np.full((6, 6), np.inf)
    Au = As[:, usable]
    cov_s = sigma2 * np.linalg.pinv(Au.T @ Au)
    idx = np.flatnonzero(usable)
    cov[np.ix_(idx, idx)] = cov_s / np.outer(scale[usable], scale[usable])
    sd_c = np.sqrt(np.clip(np.diag(cov), 0.0, np.inf))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = 1.96 * sd_c / c
        k = np.where(c > 0, 1.0 / c, np.nan) / 1000.0  # N*mm/rad -> N*m/rad
    identified = usable & (c > 0) & (rel < max_relative_ci)
    ci = np.where(identified, k * rel, np.nan)  # delta method: dk/k = dc/c
    return StiffnessEstimate(
        np.where(identified, k, np.nan),
        ci,
        identified,
        r,
        float(np.sqrt(np.mean(r**2))),
        scaled_condition(model, A),
    )


def measurement_plan(
    model: RobotModel, wrench: np.ndarray, count: int = 12, candidates: int = 400, seed: int = 0
) -> tuple[np.ndarray, float]:
    """Joint configurations (count, 6) deg, chosen greedily from seeded random candidates inside
    the joint limits (wrist away from its singularity), that minimise the scaled condition number
    of the stacked regressor under `wrench`; returns them and that condition number."""
    rng = np.random.default_rng(seed)
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    Q = rng.uniform(lo, hi, (candidates, 6))
    Q[:, 4] = np.where(np.abs(Q[:, 4]) < 20.0, 20.0 * np.sign(Q[:, 4] + 1e-9), Q[:, 4])
    c0 = 1.0 / (np.asarray(model.joint_stiffness, dtype=float) * 1000.0)
    blocks = regressor(model, Q, wrench).reshape(candidates, 3, 6) * c0
    chosen: list[int] = []
    for _ in range(count):  # greedy: the candidate that most improves the stacked matrix
        base = blocks[chosen].reshape(-1, 6) if chosen else np.zeros((0, 6))
        stacked = np.concatenate([np.broadcast_to(base, (candidates, *base.shape)), blocks], axis=1)
        s = np.linalg.svd(stacked, compute_uv=False)
        # until the matrix has full rank, grow the smallest singular value; then shrink the condition
        score = -s[:, -1] / s[:, 0] if len(base) + 3 < 6 else s[:, 0] / np.maximum(s[:, -1], 1e-300)
        score[chosen] = np.inf
        chosen.append(int(np.argmin(score)))
    A = regressor(model, Q[chosen], wrench)
    return Q[chosen], scaled_condition(model, A)
