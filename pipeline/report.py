"""out/report.html: one self-contained page a process engineer can decide from.

It opens with what was made and whether it passed verification, then the placement, the
toolpath and joint pictures, the program summary and every warning. Images are embedded;
no dates or timings, so the same job gives the same page.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from pipeline.previews import plt, save_figure
from robot.model import RobotModel
from robot.poses import pose_vector
from slicing.toolpath import TRAVEL

_STYLE = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}\n"
    "table{border-collapse:collapse;margin:0.5em 0}"
    "th,td{border:1px solid #ccc;padding:4px 8px;text-align:left;vertical-align:top}\n"
    "th{background:#f4f4f4}.ok{color:#fff;background:#2a7;padding:2px 8px}"
    ".bad{color:#fff;background:#c33;padding:2px 8px}\n"
    "pre{background:#f7f7f7;padding:8px;overflow-x:auto}"
)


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


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}" style="max-width:100%">'


def _table(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def write_report(out: Path, job, mesh, layers, path, placement, posted: dict, files: list[str], cell=None) -> Path:
    """Write report.html next to the other outputs (figures read from out's folder); with the cell,
    its tools and every provisional value the run used."""
    root = out.parent
    lengths = path.length_by_kind()
    work = lengths["deposit"] + lengths["ink"] + lengths["machine"]
    ok = posted["ok"]
    v = pose_vector(placement.T_base_part)[0]
    programs = sorted(f for f in files if f.startswith("programs/"))
    nachi = [f for f in programs if not f.endswith(".gcode")]
    steps = sum((root / f).read_bytes().count(b"\r\n") for f in nachi)
    warnings = list(posted.get("warnings", [])) + [f"repair: {r}" for r in mesh.metadata.get("robohm_repairs", [])]
    warnings += [f"placement: {w}" for w in placement.scores.get("warnings", [])]
    flags = {k: n for k, n in posted.get("flags", {}).items() if n}
    if flags:
        warnings.append("points near singularities: " + ", ".join(f"{k} {n}" for k, n in flags.items()))
    status = "PASSED" if ok else "FAILED"
    summary = [
        ("job", job.name),
        (
            "made",
            f"{len(layers)} layers, {len(path)} path points, {work:.1f} mm of {job['process']['kind']} work, "
            f"{lengths['travel']:.1f} mm of travel",
        ),
        ("verification", posted["report"].splitlines()[0]),
        ("cycle time (estimate)", f"{posted['duration_s'] / 60:.1f} min (programmed speeds, no acceleration)"),
        ("IK branch", posted["branch"]),
        ("smallest joint-limit margin", f"{posted['margin_deg']:.2f} deg"),
        ("robot", job["robot"]["model"]),
    ]
    if cell is not None:
        summary.append(("cell", f"{cell.name} ({Path(cell.source).name}), build plate at z = {cell.table_top_z:g} mm"))
        summary.append(("tools", ", ".join(f"{t.name} H={t.h}" for t in cell.tools.values())))
        warnings += [f"provisional ({cell.name}): {p}" for p in cell.provisional]
    place_rows = [("T_base_part (x, y, z, Rz, Ry, Rx)", ", ".join(f"{x:.3f}" for x in v)), ("chosen by", placement.how)]
    for k in ("accuracy", "deflection_mm", "margin_deg", "sigma_min"):
        if k in placement.scores:
            place_rows.append((k.replace("_", " "), f"{placement.scores[k]:.4g}"))
    place_img = _img(root / "figures/placement_map.png") if (root / "figures/placement_map.png").exists() else ""
    proc = posted.get("process", {})
    process_rows = []
    if proc:
        bead = f"{proc['bead_mm'][0]:g} x {proc['bead_mm'][1]:g} mm, {proc['bead_shape']}"
        over = f"{proc['overlap']:.3f}" + (" (auto: no voids for this bead)" if proc["overlap_auto"] else "")
        process_rows += [
            ("bead (width x layer height)", bead),
            ("overlap; track spacing", f"{over}; {proc['spacing_mm']:.3f} mm nominal, evened out per island"),
            ("predicted voids (Paper V eq 3)", f"{100 * proc['voids']:.1f} %"),
        ]
        if "volume_cm3" in proc:
            process_rows += [
                ("material", f"{proc['volume_cm3']:.1f} cm³, {proc['mass_g']:.0f} g of melt"),
                ("flow", f"{proc['mean_flow_mm3_s']:.0f} mm³/s mean, {proc['max_flow_mm3_s']:.0f} mm³/s highest"),
                ("screw speed", f"{proc['min_rpm']:.1f} .. {proc['max_rpm']:.1f} rpm over {proc['segments']} segments"),
                ("screw model", proc["screw"]),
            ]
    prog_rows = [("NACHI programs", ", ".join(Path(f).name for f in nachi)), ("program steps", str(steps))]
    prog_rows += [(Path(f).name, "G-code") for f in programs if f.endswith(".gcode")]

    def figure(title: str, name: str) -> str:  # a section for a picture the run may not have made
        return (f"<h2>{title}</h2>" + _img(root / name)) if (root / name).exists() else ""

    items = "".join(f"<li>{html.escape(w)}</li>" for w in warnings)
    warn_html = f"<ul>{items}</ul>" if warnings else "<p>none</p>"
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>robohm report: {html.escape(job.name)}</title>
<style>{_STYLE}</style></head><body>
<h1>{html.escape(job.name)} <span class="{"ok" if ok else "bad"}">{status}</span></h1>
<p>{html.escape(job["job"]["description"])}</p>
{_table(summary)}
{("<h2>Process</h2>" + _table(process_rows)) if process_rows else ""}
<h2>Placement</h2>{_table(place_rows)}{place_img}
{figure("Build plan", "figures/plan.png")}
<h2>Toolpath</h2>{_img(root / "figures/toolpath.png")}
{figure("Track width check", "figures/track_widths.png")}
<h2>Joints along the path</h2>{_img(root / "figures/joints.png")}
{figure("Surface compensation", "figures/compensation.png")}
<h2>Programs</h2>{_table(prog_rows)}
<h2>Verification</h2><pre>{html.escape(posted["report"])}</pre>
<h2>Warnings</h2>{warn_html}
<h2>Files</h2><ul>{"".join(f"<li>{html.escape(f)}</li>" for f in files)}</ul>
</body></html>
"""
    out.write_text(page, encoding="utf-8")
    return out


def write_failure_report(out: Path, job, kind: str, message: str, problems: list[str]) -> Path:
    """out.failed/report.html: what failed and every problem, for a run that shipped nothing."""
    items = "".join(f"<li>{html.escape(p)}</li>" for p in problems)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>robohm report: {html.escape(job.name)} ({html.escape(kind)})</title>
<style>{_STYLE}</style></head><body>
<h1>{html.escape(job.name)} <span class="bad">{html.escape(kind)}</span></h1>
<p>{html.escape(job["job"]["description"])}</p>
<p>Nothing was written to out/: the last good run (if any) is still there.</p>
<pre>{html.escape(message)}</pre>
<h2>Problems ({len(problems)})</h2><ol>{items}</ol>
</body></html>
"""
    out.write_text(page, encoding="utf-8")
    return out
