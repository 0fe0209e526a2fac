"""`robohm map ...` and `robohm place`: the paper's maps as CSV + PNG, and placement reports."""

from __future__ import annotations

import csv
import io
import json
import textwrap
from pathlib import Path

import numpy as np

from pipeline.report.plotting import plt, save_figure
from robot.error_model import joint_sensitivity
from robot.evaluate import (
    PAPER_ERROR_GROUPS,
    ZIGZAG_ANGLES,
    best_cell,
    direction_fan,
    fan_map,
    line_map,
    paper_cube_centres,
    paper_path,
    zigzag_accuracy_study,
)
from robot.model import RobotModel
from robot.placement import TABLE_COLUMNS
from robot.poses import pose_matrix
from robot.stiffness import EXTRUDER_LOAD
from robot.stiffness_study import PAPER_II_ANGLES, stiffness_study
from robot.trackwidth import track_width_monte_carlo, track_widths


def _csv(path: Path, header: list[str], rows) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([f"{v:.6g}" if isinstance(v, (float, np.floating)) else v for v in r])
    path.write_text(buf.getvalue(), encoding="ascii")


def sensitivity_map(model: RobotModel, out: Path) -> tuple[list[str], str]:
    """Paper I Fig 5.4 and Table 5.1."""
    s = joint_sensitivity(model)
    _csv(
        out / "sensitivity.csv",
        ["joint", "average_error_mm", "rank"],
        [(f"J{j + 1}", float(s.average[j]), int(s.rank[j])) for j in range(6)],
    )
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), dpi=100)
    for k, (ax, (angles, err)) in enumerate(zip(axes.ravel(), s.curves)):
        for e in range(6):
            ax.plot(angles, err[:, e], lw=1, label=f"error on J{e + 1}")
        ax.set_title(f"J{k + 1} swept, {s.error_deg:g} deg error on each joint", fontsize=9)
        ax.set_xlabel(f"J{k + 1} [deg]")
        ax.set_ylabel("TCP error [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        "joint-error sensitivity (Paper I Fig 5.4); averages "
        + ", ".join(f"J{j + 1} {v:.3f}" for j, v in enumerate(s.average))
        + " mm",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, out / "sensitivity.png")
    return ["sensitivity.csv", "sensitivity.png"], "averages " + ", ".join(
        f"J{j + 1} {v:.3f} mm" for j, v in enumerate(s.average)
    )


def accuracy_maps(model: RobotModel, out: Path, executor=None, metric: str = "physical") -> tuple[list[str], str]:
    """Paper I Table 7.1 (zigzag study, in `metric`), Fig 6.2 (line map), Fig 6.6 (direction fan),
    Fig 6.7 (fans per patch)."""
    summary = "; ".join(
        [_zigzag_study(model, out, executor, metric), _line_study(model, out), _direction_fan(model, out)]
    )
    _patch_fans(model, out)
    names = ("zigzag_accuracy", "line_accuracy", "direction_fan", "patch_fans")
    return [f"{n}.{ext}" for n in names for ext in ("csv", "png")], summary


def _zigzag_study(model: RobotModel, out: Path, executor, metric: str) -> str:
    """Table 7.1: the 10x10x1 mm zigzag at the 45 cube centres (the table's numbering) x 12 angles
    (CSV + picture); its summary."""
    c = paper_cube_centres()
    E = zigzag_accuracy_study(model, c, metric, executor=executor)
    _csv(
        out / "zigzag_accuracy.csv",
        ["position", "x", "y", "z", *[f"angle_{a:g}" for a in ZIGZAG_ANGLES]],
        [(i + 1, *c[i], *E[i]) for i in range(len(c))],
    )
    i, j = best_cell(E)
    fig, axes = plt.subplots(3, 4, figsize=(13, 9), dpi=100, subplot_kw={"projection": "3d"})
    norm = (E - np.nanmin(E)) / max(np.nanmax(E) - np.nanmin(E), 1e-12)
    for k, ax in enumerate(axes.ravel()):
        sc = ax.scatter(
            c[:, 0], c[:, 1], c[:, 2], c=norm[:, k], cmap="RdYlGn_r", vmin=0, vmax=1, s=60, depthshade=False
        )
        ax.set_title(f"rotation {ZIGZAG_ANGLES[k]:g} deg", fontsize=9)
        ax.tick_params(labelsize=6)
    fig.colorbar(sc, ax=axes, shrink=0.6, label="normalised accuracy value (0 best)")
    fig.suptitle(
        f"zigzag accuracy map (Paper I Table 7.1, {metric} metric): best No. {i + 1}, centre "
        f"{tuple(float(v) for v in c[i])} mm at {ZIGZAG_ANGLES[j]:g} deg",
        fontsize=10,
    )
    save_figure(fig, out / "zigzag_accuracy.png")
    return (
        f"zigzag study ({metric} metric) best No. {i + 1} at {tuple(float(v) for v in c[i])} mm, "
        f"{ZIGZAG_ANGLES[j]:g} deg (E {E[i, j]:.1f})"
    )


def _line_study(model: RobotModel, out: Path) -> str:
    """Fig 6.2: a 50 mm line along +y in every 50 mm patch of four heights (CSV + picture); its summary."""
    centres, El = line_map(model)
    _csv(out / "line_accuracy.csv", ["x", "y", "z", "accuracy"], [(*p, e) for p, e in zip(centres, El)])
    zs = np.unique(centres[:, 2])
    fig, axes = plt.subplots(1, len(zs), figsize=(4.2 * len(zs), 4), dpi=100)
    for ax, z in zip(np.atleast_1d(axes), zs):
        m = centres[:, 2] == z
        xs, ys = np.unique(centres[m, 0]), np.unique(centres[m, 1])
        grid = El[m].reshape(len(ys), len(xs))
        im = ax.imshow(grid, origin="lower", extent=(xs[0] - 25, xs[-1] + 25, ys[0] - 25, ys[-1] + 25), cmap="RdYlGn_r")
        b = np.nanargmin(El[m])
        ax.add_patch(plt.Rectangle((centres[m][b, 0] - 25, centres[m][b, 1] - 25), 50, 50, fill=False, lw=2, ec="blue"))
        ax.set_title(f"z = {z:g} mm", fontsize=9)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle("50 mm line along +y: accuracy value per 50 mm patch (Paper I Fig 6.2; blue: best)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out / "line_accuracy.png")
    return f"line map best at {tuple(float(v) for v in centres[np.nanargmin(El)])}"


def _direction_fan(model: RobotModel, out: Path) -> str:
    """Fig 6.6: 50 mm lines from one point in 12 directions (CSV + picture); its summary."""
    fan = direction_fan(model)
    _csv(out / "direction_fan.csv", ["angle_deg", "accuracy"], list(zip(ZIGZAG_ANGLES, fan)))
    fig, ax = plt.subplots(figsize=(5.5, 5.5), dpi=100)
    cmap = plt.cm.RdYlGn_r
    nf = (fan - fan.min()) / max(np.ptp(fan), 1e-12)
    for a, v, n in zip(ZIGZAG_ANGLES, fan, nf):
        r = np.radians(a)
        ax.arrow(
            0,
            0,
            50 * np.cos(r),
            50 * np.sin(r),
            width=2.5 if v == fan.min() else 0.8,
            color=cmap(n),
            length_includes_head=True,
        )
    ax.set_xlim(-60, 60)
    ax.set_ylim(-60, 60)
    ax.set_aspect("equal")
    ax.set_title(
        f"50 mm lines from (200, -1500, 1200): best towards {ZIGZAG_ANGLES[int(np.argmin(fan))]:g} deg", fontsize=9
    )
    save_figure(fig, out / "direction_fan.png")
    return f"fan best towards {ZIGZAG_ANGLES[int(np.argmin(fan))]:g} deg"


def _patch_fans(model: RobotModel, out: Path) -> None:
    """Fig 6.7: the best direction of a 50 mm line in each 120 mm patch (CSV + picture)."""
    pc, Ef = fan_map(model)
    best_angle = np.asarray(ZIGZAG_ANGLES)[np.nanargmin(np.where(np.isfinite(Ef), Ef, np.inf), axis=1)]
    _csv(
        out / "patch_fans.csv",
        ["x", "y", "z", "best_angle_deg", *[f"angle_{a:g}" for a in ZIGZAG_ANGLES]],
        [(*p, float(b), *e) for p, b, e in zip(pc, best_angle, Ef)],
    )
    zs = np.unique(pc[:, 2])
    fig, axes = plt.subplots(1, len(zs), figsize=(4.2 * len(zs), 3.8), dpi=100)
    for ax, z in zip(np.atleast_1d(axes), zs):
        m = pc[:, 2] == z
        r = np.radians(best_angle[m])
        ax.quiver(pc[m, 0], pc[m, 1], np.cos(r), np.sin(r), color="tab:green", scale=18)
        ax.set_title(f"z = {z:g} mm", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
    fig.suptitle("best direction of a 50 mm line in each 120 mm patch (Paper I Fig 6.7)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out / "patch_fans.png")


def stiffness_maps(model: RobotModel, out: Path, load=EXTRUDER_LOAD) -> tuple[list[str], str]:
    """Paper II: the 45-cube map of the 100x100x30 mm path at 6 angles, and the large path's angles."""
    angles = PAPER_II_ANGLES
    c = paper_cube_centres()
    small = stiffness_study(model, paper_path(100.0, 30.0, 10.0, 20.0, 0.3), c, angles, load)
    E, D = small.E, small.deflection
    _csv(
        out / "stiffness_cubes.csv",
        ["position", "x", "y", "z", *[f"E_{a:g}" for a in angles], *[f"deflection_mm_{a:g}" for a in angles]],
        [(i + 1, *c[i], *E[i], *D[i]) for i in range(len(c))],
    )
    large = stiffness_study(model, paper_path(800.0, 500.0, 10.0, 20.0, 0.3), [[0.0, -1600.0, 800.0]], angles, load)
    El, Dl = large.E, large.deflection
    _csv(out / "stiffness_large.csv", ["angle_deg", "E", "max_deflection_mm"], list(zip(angles, El[0], Dl[0])))
    spread = (np.nanmax(El) - np.nanmin(El)) / np.nanmax(El) if np.isfinite(El).any() else float("nan")
    fig = plt.figure(figsize=(12, 5), dpi=100)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    n = (E[:, 0] - np.nanmin(E[:, 0])) / max(np.nanmax(E[:, 0]) - np.nanmin(E[:, 0]), 1e-12)
    sc = ax.scatter(c[:, 0], c[:, 1], c[:, 2], c=n, cmap="RdYlGn", s=80, depthshade=False)
    fig.colorbar(sc, ax=ax, shrink=0.6, label="normalised stiffness index (1 stiffest)")
    ax.set_title("100x100x30 mm path, angle 0 (Paper II Fig 7.4)", fontsize=9)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    b = fig.add_subplot(1, 2, 2)
    b.bar([f"{a:g}" for a in angles], Dl[0], color="tab:orange")
    b.set_xlabel("rotation about z [deg]")
    b.set_ylabel(f"largest TCP deflection under {np.linalg.norm(load[:3]):.0f} N [mm]")
    b.set_title(f"800x800x500 mm at (0, -1600, 800): index spread {100 * spread:.1f}%", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "stiffness.png")
    i = int(np.nanargmax(E[:, 0]))
    summary = (
        f"stiffest cube No. {i + 1} {tuple(float(v) for v in c[i])} mm; "
        f"large path index spread over angles {100 * spread:.1f}%, "
        f"largest deflection {np.nanmax(Dl):.2f} mm under {np.linalg.norm(load[:3]):.0f} N"
    )
    return ["stiffness_cubes.csv", "stiffness_large.csv", "stiffness.png"], summary


def trackwidth_figure(widths, nominal: float, path: Path, title: str) -> None:
    """Paper I Fig 7.7's picture: spacing (mm) per track gap for each joint-error group, against
    the nominal spacing and its +-10% band."""
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=100)
    for k, w in enumerate(widths):
        ax.plot(np.arange(1, len(w) + 1), w, marker=".", lw=0.8, label=f"joint error group {k + 1}")
    for t, style in ((nominal, "-"), (0.9 * nominal, "--"), (1.1 * nominal, "--")):
        ax.axhline(t, color="red", ls=style)
    ax.set_xlabel("track gap")
    ax.set_ylabel("track spacing [mm]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def trackwidth_map(
    model: RobotModel,
    out: Path,
    at=(0.0, -1700.0, 900.0, 90.0, 0.0, 0.0),
    sigma_deg=(0.02,) * 6,
    runs: int = 50,
    seed: int = 0,
) -> tuple[list[str], str]:
    """Paper I Fig 7.7: track spacing with the three joint-error groups, and a Monte-Carlo run, for
    the paper's zigzag at its best cube (No. 39, which the paper calls [100, -1600, 1000]) at 90 deg."""
    T = pose_matrix(np.asarray(at, dtype=float))[0]
    z = paper_path()
    tracks = (z.tracks, z.layer[z.tracks[:, 0]])
    widths = [track_widths(model, T, g, z, tracks) for g in PAPER_ERROR_GROUPS]
    frac = track_width_monte_carlo(model, T, sigma_deg, z, tracks, runs=runs, seed=seed)
    _csv(
        out / "trackwidth.csv",
        ["segment", *[f"group_{k + 1}_mm" for k in range(3)]],
        [(i + 1, *[w[i] for w in widths]) for i in range(len(widths[0]))],
    )
    _csv(out / "trackwidth_montecarlo.csv", ["run", "fraction_in_tolerance"], list(enumerate(frac, start=1)))
    trackwidth_figure(
        widths,
        1.4,
        out / "trackwidth.png",
        f"track spacing vs 1.4 mm +-10% (Paper I Fig 7.7); Monte-Carlo sigma {sigma_deg[0]:g} deg: "
        f"{100 * frac.mean():.1f}% of gaps in tolerance",
    )
    summary = ", ".join(f"group {k + 1}: {w.min():.4f}..{w.max():.4f} mm" for k, w in enumerate(widths))
    return [
        "trackwidth.csv",
        "trackwidth_montecarlo.csv",
        "trackwidth.png",
    ], summary + f"; Monte-Carlo {100 * frac.mean():.1f}% in tolerance"


MAPS = {
    "sensitivity": sensitivity_map,
    "accuracy": accuracy_maps,
    "stiffness": stiffness_maps,
    "trackwidth": trackwidth_map,
}


def placement_files(placement, out: Path, figures: str = "", map_figure: bool = True) -> list[str]:
    """placement.json, placement_candidates.csv and (under out/figures) placement_map.png for a
    robot.placement.Placement (the map only with map_figure; placement_figure draws it alone);
    returns the names relative to out."""
    (out / "placement.json").write_text(
        json.dumps(
            {
                "T_base_part": np.round(placement.T_base_part, 9).tolist(),
                "scores": placement.scores,
                "how": placement.how,
            },
            indent=1,
            sort_keys=True,
        ),
        encoding="utf-8",
    )
    names = ["placement.json"]
    if placement.table:
        keys = list(TABLE_COLUMNS)  # a fixed order: the cache's JSON sorts the rows' keys
        _csv(out / "placement_candidates.csv", keys, [[r[k] for k in keys] for r in placement.table])
        names.append("placement_candidates.csv")
    if placement.maps and map_figure:
        picture = f"{figures}/placement_map.png" if figures else "placement_map.png"
        placement_figure(placement, out / picture)
        names.append(picture)
    return names


def placement_figure(placement, out: Path) -> Path:
    """The placement search's scores as a picture (see _placement_figure)."""
    pos, score = placement.maps["positions"], placement.maps["score"]
    best = np.where(np.isfinite(score), score, np.inf).min(axis=1)
    save_figure(_placement_figure(pos, score, best, placement), out)
    return out


def _placement_figure(pos: np.ndarray, score: np.ndarray, best: np.ndarray, placement):
    """The search's scores: over the angles when it tried one position, as an x-y map when every
    position had the same height (a part on the table), else in 3D; the chosen placement marked."""
    chosen = placement.scores["position"]
    span = np.ptp(pos, axis=0) if len(pos) else np.zeros(3)
    ok = np.isfinite(best)
    fig = plt.figure(figsize=(7.5, 5.5), dpi=100)
    label = "score at the best angle (lower is better)"
    if np.all(span < 1.0):  # one position: the score of each angle tried
        ax = fig.add_subplot()
        angles = np.asarray(placement.maps.get("angles_deg", np.arange(score.shape[1])), dtype=float)
        ax.plot(angles, score[0], "o-", color="tab:blue")
        ax.axvline(float(placement.scores.get("angle_deg", angles[np.nanargmin(score[0])])), color="tab:red", lw=1)
        ax.set_xlabel("rotation about z [deg]")
        ax.set_ylabel("score (lower is better)")
        ax.grid(alpha=0.3)
    elif span[2] < 1.0:  # on the table: x, y only
        ax = fig.add_subplot()
        sc = ax.scatter(pos[ok, 0], pos[ok, 1], c=best[ok], cmap="RdYlGn_r", s=40)
        ax.scatter(pos[~ok, 0], pos[~ok, 1], c="lightgray", s=12, label="unreachable")
        ax.scatter([chosen[0]], [chosen[1]], marker="*", s=250, c="blue", label="chosen")
        fig.colorbar(sc, ax=ax, shrink=0.8, label=label)
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.legend(fontsize=7)
    else:
        ax = fig.add_subplot(projection="3d")
        sc = ax.scatter(pos[ok, 0], pos[ok, 1], pos[ok, 2], c=best[ok], cmap="RdYlGn_r", s=25, depthshade=False)
        ax.scatter(pos[~ok, 0], pos[~ok, 1], pos[~ok, 2], c="lightgray", s=8, depthshade=False, label="unreachable")
        ax.scatter([chosen[0]], [chosen[1]], [chosen[2]], marker="*", s=250, c="blue", label="chosen")
        fig.colorbar(sc, ax=ax, shrink=0.6, label=label)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.legend(fontsize=7)
    ax.set_title(textwrap.fill(placement.how, 90), fontsize=8)
    fig.tight_layout()
    return fig
