"""`robohm adapt JOB --scan SCAN --after-layer K`: the layers after K re-planned from a scan of the
part as built (vision.adapt), programmed and verified into out/adapt-K/.

The job must have been run (out/toolpath_robot.npz and out/placement.json are the plan). Each
step keeps adapt.npz (the grid, the scanned top and the height the first re-planned layer was
commanded to lay), so the next step measures what that layer really laid (the loss).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from pipeline.inputs import read_cell, read_part
from pipeline.job import Job
from pipeline.outputs import atomic_dir
from pipeline.report.plotting import plt, save_figure
from pipeline.settings import build
from pipeline.stages import cell_verify_settings, clear_stage, model_stage, part_pieces, post_stage
from robot.exceptions import InputError
from robot.model import load_robot
from robot.placement import Placement
from slicing.npz import write_npz
from slicing.toolpath import DEPOSIT, MACHINE, TRAVEL, Toolpath, load_toolpath, write_toolpath
from vision.adapt import HeightGrid, footprint_grid, layer_moves, plan_layers, top_height_map
from vision.adapt_settings import AdaptSettings
from vision.clouds import read_cloud
from vision.scanpath import machining_passes
from vision.units import in_mm


def adapt_outputs(job: Job, scan: str, after_layer: int, job_hash: str = "") -> tuple[list[Path], list[str]]:
    """Re-plan the job's layers after `after_layer` from the scan, write out/adapt-K/; (files, summary lines)."""
    folder = job.folder
    plan_file = folder / "out" / "toolpath_robot.npz"
    if not plan_file.is_file() or not (folder / "out" / "placement.json").is_file():
        raise InputError(
            f"{folder}: no plan in out/ (toolpath_robot.npz, placement.json): run `robohm run {folder}` first"
        )
    if job["model"]["multi_axis"] or job["process"]["kind"] != "deposit":
        raise InputError(
            f"{folder}: robohm adapt re-plans planar deposition jobs; this one is "
            + ("multi-axis" if job["model"]["multi_axis"] else f"[process] kind = {job['process']['kind']!r}")
        )
    nominal = load_toolpath(plan_file)
    h = float(job["process"]["layer_height_mm"])
    built = np.unique(nominal.layer[nominal.kind == DEPOSIT])
    k = int(after_layer)
    if not (built[0] <= k < built[-1]):
        raise InputError(
            f"--after-layer {k}: the plan's layers are {built[0]}..{built[-1]}; give a layer that has layers after it"
        )
    settings = build(AdaptSettings, job.values)
    top_k = nominal.points[layer_moves(nominal, k)]
    grid = footprint_grid(top_k, settings.cell_mm, 0.5 * float(job["process"]["track_width_mm"]))
    _, near = cKDTree(top_k[:, :2]).query(grid.inside_centres())
    z_plan = np.full(grid.inside.shape, np.nan)
    z_plan[grid.inside] = top_k[near, 2]
    cloud = in_mm(read_cloud(scan), job["measurement"]["units"], Path(scan))
    z_scan, coverage, fitness = _checked_scan(cloud, grid, z_plan, settings, scan, k)
    previous = folder / "out" / f"adapt-{k - 1}" / "adapt.npz"
    loss = _loss(previous, grid, z_scan)
    layers = built[built > k]
    plan = plan_layers(nominal, grid, z_scan - z_plan, z_scan, loss, layers, h, settings)
    path = plan.path
    if plan.face_z is not None:
        path = Toolpath.concatenate([_face_mill(grid, z_scan, plan.face_z, int(layers[0]), job), path])
    path = _entered_from_above(path, float(job["process"]["clearance_mm"]))
    # the part already stands to its highest scanned point: the verifier checks the arm against it
    path = replace(path, meta=dict(path.meta, built_height_mm=float(np.nanmax(z_scan))))
    robot = load_robot(job["robot"]["model"])
    cell = read_cell(job.values)
    T = np.asarray(json.loads((folder / "out" / "placement.json").read_text())["T_base_part"], dtype=float)
    mesh = model_stage(job["model"], read_part(job["model"]))
    pieces = part_pieces(mesh, None, Placement(T, {}), job["process"]["kind"])
    vs = cell_verify_settings(job.values, cell, robot, *pieces)
    path = clear_stage(path, cell, job.values, pieces[0], vs.collisions)
    files, report, _, _ = post_stage(path, robot, job.values, f"{job.name}-adapt-{k}", vs, cell, T, job_hash)
    record = _record(k, layers, grid, z_scan - z_plan, plan, coverage, fitness, loss, report.summary())
    record["machining_moves"] = int((path.kind == MACHINE).sum())
    out = folder / "out" / f"adapt-{k}"
    with atomic_dir(out) as tmp:
        (tmp / "programs").mkdir()
        for name, text in files.items():
            (tmp / "programs" / name).write_text(text, encoding="ascii", newline="\n")
        names = [f"programs/{n}" for n in files]
        names += write_toolpath(path, tmp, "toolpath_robot", ("npz",))
        write_npz(
            tmp / "adapt.npz",
            x_edges=grid.x_edges,
            y_edges=grid.y_edges,
            inside=grid.inside,
            z_start=np.where(np.isfinite(plan.start_error), plan.start_error + z_plan, np.nan),
            first_height=plan.first_height,
        )
        (tmp / "figures").mkdir()
        error_figure(grid, z_scan - z_plan, plan.predicted_error[0], tmp / "figures" / "height_error.png", k)
        (tmp / "adapt.json").write_text(json.dumps(record, indent=1, sort_keys=True), encoding="utf-8")
        (tmp / "verification.txt").write_text(report.summary() + "\n", encoding="utf-8")
        names += ["adapt.npz", "figures/height_error.png", "adapt.json", "verification.txt"]
    e = record["error_mm"]
    lines = [
        f"after layer {k}: top {e['min']:+.3f}..{e['max']:+.3f} mm from the plan (RMS {e['rms']:.3f}); layers "
        f"{layers[0]}..{layers[-1]} re-planned at {record['ratio']['min']:.2f}..{record['ratio']['max']:.2f} x "
        f"{h:g} mm" + (f"; face milled at z = {plan.face_z:.2f} mm first" if plan.face_z is not None else ""),
        report.summary(),
    ]
    return [out / n for n in names], lines


def _checked_scan(cloud, grid: HeightGrid, z_plan, settings: AdaptSettings, scan: str, k: int):
    """The scan's top height map, coverage and fitness; InputError when it misses the part or sits
    in another frame."""
    z_scan, coverage = top_height_map(cloud, grid)
    x0, x1, y0, y1 = grid.x_edges[0], grid.x_edges[-1], grid.y_edges[0], grid.y_edges[-1]
    if coverage < 0.5:
        raise InputError(
            f"{scan}: the scan covers {100 * coverage:.0f} % of layer {k}'s top (x {x0:.0f}..{x1:.0f}, "
            f"y {y0:.0f}..{y1:.0f} mm, robot base frame); scan the part's top, in the base frame"
        )
    ix = np.clip(np.searchsorted(grid.x_edges, cloud[:, 0]) - 1, 0, len(grid.x_edges) - 2)
    iy = np.clip(np.searchsorted(grid.y_edges, cloud[:, 1]) - 1, 0, len(grid.y_edges) - 2)
    over = grid.inside[ix, iy] & (cloud[:, 0] >= x0) & (cloud[:, 0] <= x1) & (cloud[:, 1] >= y0) & (cloud[:, 1] <= y1)
    fitness = float(np.mean(np.abs(cloud[over, 2] - z_plan[ix[over], iy[over]]) <= settings.max_deviation_mm))
    if fitness < settings.min_fitness:
        raise InputError(
            f"{scan}: only {100 * fitness:.0f} % of the points over the part lie within "
            f"{settings.max_deviation_mm:g} mm of layer {k}'s planned top (z {np.nanmean(z_plan):.1f} mm): "
            f"is the scan in the robot's base frame (limit [adapt] min_fitness = {settings.min_fitness:g})?"
        )
    return z_scan, coverage, fitness


def _loss(previous: Path, grid: HeightGrid, z_scan: np.ndarray) -> np.ndarray:
    """What the last layer laid below its command (nx, ny) mm, from the previous step's record; 0 without one."""
    if not previous.is_file():
        return np.zeros(grid.inside.shape)
    with np.load(previous) as p:
        same = p["inside"].shape == grid.inside.shape and np.allclose(p["x_edges"], grid.x_edges)
        if not same:
            return np.zeros(grid.inside.shape)
        loss = p["first_height"] - (z_scan - p["z_start"])
    return np.where(grid.inside & np.isfinite(loss), loss, 0.0)


def _face_mill(grid: HeightGrid, z_scan: np.ndarray, face_z: float, layer: int, job: Job) -> Toolpath:
    """Raster passes (MACHINE) that face the scanned top down to face_z, tagged with `layer`."""
    cx = 0.5 * (grid.x_edges[1:] + grid.x_edges[:-1])
    cy = 0.5 * (grid.y_edges[1:] + grid.y_edges[:-1])
    p = machining_passes(
        z_scan,
        np.full(z_scan.shape, face_z),
        cx,
        cy,
        step_over=0.5 * grid.cell_mm,
        depth_of_cut=2.0,
        clearance=float(job["process"]["clearance_mm"]),
    )
    return Toolpath(p.points, p.axis, p.kind, np.full(len(p.points), layer), p.speed, "base", {}, p.width)


def _entered_from_above(path: Toolpath, clearance: float) -> Toolpath:
    """The path with a travel point clearance mm above its first point: a program that starts on a
    part half built comes down onto it, not across it."""
    above = path.points[:1] + path.axis[:1] * max(clearance, 1.0)
    return Toolpath(
        np.vstack([above, path.points]),
        np.vstack([path.axis[:1], path.axis]),
        np.concatenate([[TRAVEL], path.kind]).astype(path.kind.dtype),
        np.concatenate([path.layer[:1], path.layer]),
        np.concatenate([path.speed[:1], path.speed]),
        path.frame,
        path.meta,
        np.concatenate([[np.nan], path.width]),
    )


def _record(k, layers, grid, error, plan, coverage, fitness, loss, verification) -> dict:
    """adapt.json: what the step measured and changed."""
    e = error[grid.inside]
    after = plan.predicted_error[0][grid.inside]
    r = plan.ratio[plan.path.kind == DEPOSIT]
    return {
        "after_layer": int(k),
        "layers": [int(layers[0]), int(layers[-1])],
        "cells": int(grid.inside.sum()),
        "cell_mm": grid.cell_mm,
        "scan_coverage": round(coverage, 4),
        "scan_fitness": round(fitness, 4),
        "error_mm": {k_: round(float(f(e)), 4) for k_, f in (("min", np.min), ("max", np.max), ("mean", np.mean))}
        | {"rms": round(float(np.sqrt(np.mean(e**2))), 4)},
        "predicted_after_next_layer_mm": {"min": round(float(after.min()), 4), "max": round(float(after.max()), 4)},
        "ratio": {"min": round(float(r.min()), 4), "max": round(float(r.max()), 4)},
        "loss_mm": {"mean": round(float(np.mean(loss[grid.inside])), 4)},
        "face_mill_z_mm": None if plan.face_z is None else round(plan.face_z, 4),
        "verification": verification,
    }


def error_figure(grid: HeightGrid, error: np.ndarray, predicted: np.ndarray, out: Path, k: int) -> Path:
    """The top's error from the plan as scanned after layer k, and as predicted after the next layer."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), dpi=100, sharex=True)
    lim = max(float(np.nanmax(np.abs(error))), 1e-3)
    extent = (grid.x_edges[0], grid.x_edges[-1], grid.y_edges[0], grid.y_edges[-1])
    for ax, values, title in (
        (axes[0], error, f"scanned after layer {k}"),
        (axes[1], predicted, f"predicted after layer {k + 1} (re-planned)"),
    ):
        im = ax.imshow(values.T, origin="lower", extent=extent, cmap="RdBu", vmin=-lim, vmax=lim, aspect="equal")
        ax.set_title(f"top height error, {title}: {np.nanmin(values):+.2f}..{np.nanmax(values):+.2f} mm", fontsize=9)
        ax.set_ylabel("y [mm]")
        fig.colorbar(im, ax=ax, label="mm (negative: low)")
    axes[1].set_xlabel("x [mm]")
    fig.tight_layout()
    save_figure(fig, out)
    return out
