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
        q_plan = load.settled(q_cmd) if compensated else q_cmd
        target = load.tcp(q_plan)
        plain[rows] = np.linalg.norm(load.loaded(q_plan)[1] - target, axis=1)
        fixed[rows] = np.linalg.norm(load.loaded(load.precompensate(q_plan))[1] - target, axis=1)
    return idx, plain, fixed


def sag_figure(robot: RobotModel, q: np.ndarray, placed, tools: dict, compensated: bool, out: Path, title: str = ""):
    """The loaded TCP's distance from the plan (mm) along the layers: bold, the programs as written
    (compensated or not); thin, what the other choice would give."""
    idx, plain, fixed = sag_profile(robot, q, placed, tools, compensated)
    layer = np.asarray(placed.layer)
    _, start, inv, count = np.unique(layer, return_index=True, return_inverse=True, return_counts=True)
    x = layer[idx] + (idx - start[inv[idx]]) / count[inv[idx]]  # the layer, and how far along it
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=100)
    shown, other = (fixed, plain) if compensated else (plain, fixed)
    ax.plot(x, other, lw=0.7, ls="--", color="0.55", label="nominal targets" if compensated else "pre-compensated")
    ax.plot(
        x,
        shown,
        lw=1.6,
        color="tab:green" if compensated else "tab:red",
        label="this job: pre-compensated targets" if compensated else "this job: nominal targets (not compensated)",
    )
    ax.set_xlabel("layer")
    ax.set_ylabel("loaded TCP from the plan [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)

    def mm(v: float) -> str:
        return f"{v:.2f} mm" if v >= 0.005 else "under 0.005 mm"

    if compensated:
        what = (
            f"this job IS pre-compensated: the loaded TCP stays within {mm(fixed.max())} of the plan in the model "
            f"(nominal targets would sag up to {mm(plain.max())})"
        )
    else:
        what = (
            f"this job is NOT compensated: the tool's weight sags the TCP up to {mm(plain.max())} (RMS "
            f"{np.sqrt(np.mean(plain**2)):.2f} mm); pre-compensation would hold it within {mm(fixed.max())}"
        )
    ax.set_title(textwrap.fill(f"{title}: {what}", 100), fontsize=9)
    fig.tight_layout()
    save_figure(fig, out)
    return out


def bead_figure(curve: dict, worst: float, worst_before: float, edge_mm: float, tau_s: float, out: Path, title=""):
    """The deposited bead's section against its nominal (%) along the deposit segments' path length (mm):
    one screw speed per segment (grey) and the screw's steps following the robot (blue), the +-5 % band;
    the stretches within edge_mm of a start or stop marked (the check leaves them out)."""
    s = np.asarray(curve["s_mm"], dtype=float)
    after = 100.0 * (np.asarray(curve["after"], dtype=float) - 1.0)
    before = 100.0 * (np.asarray(curve["before"], dtype=float) - 1.0)
    edge = np.asarray(curve["edge"], dtype=bool)
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=100)
    ax.axhspan(-5.0, 5.0, color="tab:green", alpha=0.12, lw=0, label="+-5 % of the section")
    ax.plot(s, np.where(edge, np.nan, before), lw=0.8, color="0.5", label="one screw speed per segment (before)")
    ax.plot(
        s, np.where(edge, np.nan, after), lw=1.2, color="tab:blue", label="screw steps following the robot (this job)"
    )
    if edge.any():
        ax.plot(
            s[edge],
            np.clip(after[edge], -50, 50),
            ".",
            ms=2,
            color="tab:orange",
            label=f"within {edge_mm:g} mm of a start or stop",
        )
    lo = min(-10.0, float(np.nanmin(np.where(edge, np.nan, np.minimum(after, before)), initial=-10.0)))
    hi = max(10.0, float(np.nanmax(np.where(edge, np.nan, np.maximum(after, before)), initial=10.0)))
    ax.set_ylim(max(lo, -60.0) - 2, min(hi, 60.0) + 2)
    ax.set_xlabel("path length along the deposit segments [mm]")
    ax.set_ylabel("bead section from nominal [%]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    what = (
        f"the bead stays within {100 * worst:.1f} % of its section beyond {edge_mm:g} mm of each start and stop "
        f"({100 * worst_before:.0f} % at one screw speed per segment); screw response {tau_s:g} s (provisional)"
    )
    ax.set_title(textwrap.fill(f"{title}: {what}", 100), fontsize=9)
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
