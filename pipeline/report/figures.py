"""The figures of a run that are not maps or previews: joint angles along the path against their
limits (deg), the tool's sag along the path (mm), and the compensation's shift of each point (mm)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from pipeline.report.plotting import plt, save_figure
from postproc.motion import point_tools
from robot.deflection import ToolLoad
from robot.model import RobotModel
from slicing.toolpath import TRAVEL


def joints_figure(q: np.ndarray, robot: RobotModel, out: Path, title: str = "") -> Path:
    """Joint angles along the path with each joint's limits (one panel per joint)."""
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), dpi=100, sharex=True)
    idx = np.arange(len(q))
    stride = max(1, len(q) // 20000)
    for j, ax in enumerate(axes.ravel()):
        lo, hi = robot.joint_limits[j]
        ax.axhspan(lo, hi, color="tab:green", alpha=0.08)
        ax.axhline(lo, color="tab:red", lw=0.8)
        ax.axhline(hi, color="tab:red", lw=0.8)
        ax.plot(idx[::stride], q[::stride, j], lw=0.8, color="tab:blue")
        ax.set_title(f"J{j + 1} [deg], limits {lo:g}..{hi:g}", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("path point")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, out)
    return out


#: Points the sag figure simulates at most (an even subsample of longer paths).
SAG_POINTS = 20_000


def sag_profile(robot: RobotModel, q: np.ndarray, placed, tools: dict, compensated: bool):
    """The TCP's distance (mm) from the plan under the tools' weights along the path, as the
    programs stand and as the other choice would give: (point indices (n,), uncompensated (n,),
    compensated (n,)). q: the programmed joints (pre-compensated when `compensated`)."""
    idx = np.unique(np.linspace(0, len(q) - 1, min(len(q), SAG_POINTS)).astype(int))
    code, distinct = point_tools(placed, tools)
    plain = np.zeros(len(idx))
    fixed = np.zeros(len(idx))
    for k, use in enumerate(distinct):  # one batch per tool
        rows = code[idx] == k
        if not rows.any() or use.mass_kg <= 0:
            continue
        load = ToolLoad.of(robot, use.tcp, use.mass_kg, use.com_mm)
        q_cmd = q[idx[rows]]
        # the joints the plan needs: the loaded pose of pre-compensated targets, else the targets
        q_plan = load.loaded(q_cmd)[0] if compensated else q_cmd
        target = load.tcp(q_plan)
        plain[rows] = np.linalg.norm(load.loaded(q_plan)[1] - target, axis=1)
        fixed[rows] = np.linalg.norm(load.loaded(load.precompensate(q_plan))[1] - target, axis=1)
    return idx, plain, fixed


def sag_figure(robot: RobotModel, q: np.ndarray, placed, tools: dict, compensated: bool, out: Path, title: str = ""):
    """Predicted TCP sag under the tools' weight along the path, without and with pre-compensation."""
    idx, plain, fixed = sag_profile(robot, q, placed, tools, compensated)
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=100)
    mark = " (programmed)"
    ax.plot(idx, plain, lw=0.8, color="tab:red", label="nominal targets" + ("" if compensated else mark))
    ax.plot(idx, fixed, lw=1.2, color="tab:green", label="pre-compensated targets" + (mark if compensated else ""))
    ax.set_xlabel("path point")
    ax.set_ylabel("loaded TCP from the plan [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(
        textwrap.fill(
            f"{title}: the tool's weight on the joint springs sags the TCP up to {plain.max():.2f} mm "
            f"(RMS {np.sqrt(np.mean(plain**2)):.2f}); pre-compensated {fixed.max():.1e} mm in the model, "
            "plus the programs' rounding (see the verification)",
            100,
        ),
        fontsize=9,
    )
    fig.tight_layout()
    save_figure(fig, out)
    return out


def compensation_figure(before, after, out: Path, title: str = "") -> Path:
    """Heat map of the compensation offset cv = z' - z over the path (Paper III), work points only."""
    work = after.kind != TRAVEL
    cv = after.points[:, 2] - before.points[:, 2]
    fig, ax = plt.subplots(figsize=(8, 5), dpi=100)
    sc = ax.scatter(after.points[work, 0], after.points[work, 1], c=cv[work], s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="offset cv [mm]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(
        f"{title}: cv {cv[work].min():.2f} .. {cv[work].max():.2f} mm, mean {cv[work].mean():.2f} mm", fontsize=9
    )
    fig.tight_layout()
    save_figure(fig, out)
    return out
