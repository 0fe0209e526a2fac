"""out/report.html: one self-contained page a process engineer can decide from.

It opens with what was made and whether it passed verification, then the placement, the
toolpath and joint pictures, the program summary and every warning. Images are embedded;
no dates or timings, so the same job gives the same page.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from pipeline.report.cautions import (
    bead_caution,
    caution_of,
    edge_caution,
    problem_fix,
    provisional_item,
    ranked,
    sag_caution,
)
from pipeline.report.layer_table import layer_rows, layers_html, programs_html
from pipeline.report.program_pane import MoveLines
from pipeline.report.webfont import font_face_css, font_stack, subset_font
from postproc.gcode import material_text
from robot.cell_measured import CALIBRATED_KEYS, value_rows
from robot.poses import pose_vector
from robot.wording import counted
from slicing.toolpath import KIND_NAMES, hours_minutes

_STYLE = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}\n"
    "table{border-collapse:collapse;margin:0.5em 0}"
    "th,td{border:1px solid #ccc;padding:4px 8px;text-align:left;vertical-align:top}\n"
    "th{background:#f4f4f4}.ok{color:#fff;background:#2a7;padding:2px 8px}"
    ".bad{color:#fff;background:#c33;padding:2px 8px}\n"
    "pre{background:#f7f7f7;padding:8px;overflow-x:auto;white-space:pre-wrap}"
    ".m{color:#555;font-size:90%}"
)
_TAGS = re.compile(r"<[^>]+>")
#: The comparison of robohm's maps with the papers' tables (linked where the report shows a map).
FIDELITY_DOC = Path(__file__).resolve().parents[2] / "docs" / "fidelity.md"


def _img(path: Path, alt: str = "") -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt or path.stem)}" src="data:image/png;base64,{data}" style="max-width:100%">'


def _table(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _metrics(rows: list[tuple[str, str, str]]) -> str:
    """A table of (metric, value with its unit, what it means)."""
    head = "<tr><th>metric</th><th>value</th><th>meaning</th></tr>"
    body = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td><td class=m>{html.escape(m)}</td></tr>"
        for k, v, m in rows
    )
    return f"<table>{head}{body}</table>"


#: What each placement score means (Papers I and II), shown beside its value.
PLACEMENT_METRICS = {
    "accuracy": (
        "accuracy value E",
        "deg x mm/deg",
        "joint travel weighted by Paper I Table 5.1's joint-error sensitivities, summed over the path; lower is better",
    ),
    "accuracy_paper": (
        "accuracy value E (paper metric)",
        "deg x rank",
        "joint travel weighted by Paper I Table 5.1's sensitivity ranks, summed over the work moves inside the layers "
        "(the form of Paper I Table 7.1); lower is better",
    ),
    "deflection_mm": (
        "largest TCP deflection",
        "mm",
        "the tool's weight on the joint stiffnesses of Paper II, worst point of the path; lower is better",
    ),
    "margin_deg": ("smallest joint-limit margin", "deg", "closest any joint comes to a limit; higher is better"),
    "sigma_min": (
        "smallest singular value",
        "",
        "of the Jacobian along the path: near 0 is near a singularity; higher is better",
    ),
}


def _problem_img(root: Path, caption: str | None) -> str:
    """The failure's picture with its caption, or nothing."""
    if caption is None or not (root / "problem.png").exists():
        return ""
    viewer = '<p><a href="viewer.html">the cell in 3D, the robot where it fails (viewer.html)</a></p>'
    img = _img(root / "problem.png", "the problem")
    return f"<h2>The problem</h2><p>{html.escape(caption)}</p>{img}{viewer if (root / 'viewer.html').exists() else ''}"


def _warnings_html(warnings, guessed: list[str], cell) -> str:
    """The ranked warnings, each with its consequence and what changes it, then the provisional cell
    values as one collapsible item."""
    items = []
    for w in warnings:
        more = "".join(
            f"<br><span class=m>{label}: {html.escape(v)}</span>"
            for label, v in (("consequence", w.consequence), ("change", w.change))
            if v
        )
        items.append(f"<li>{html.escape(w.what)}{more}</li>")
    if guessed:
        can = [k for k in guessed if CALIBRATED_KEYS.fullmatch(k)]
        act = f"measure {', '.join(can)} with robohm calibrate" if can else "measure them, then edit the cell file"
        listed = "".join(f"<li>{html.escape(k)}</li>" for k in guessed)
        items.append(
            f"<li><details><summary>{html.escape(provisional_item(guessed, cell.name))}</summary>"
            f"<span class=m>consequence: collisions, placement and deposition height rest on values taken "
            f"from elsewhere (see the cell's values)</span><br><span class=m>change: {html.escape(act)}</span>"
            f"<ul>{listed}</ul></details></li>"
        )
    return f"<ol>{''.join(items)}</ol>" if items else "<p>none</p>"


def _cell_values(rows: list[tuple[str, str, str]], cell) -> str:
    """The section listing each cell value the run used as measured (with its source) or provisional."""
    if cell is None:
        return ""
    head = "<tr><th>value</th><th>status</th><th>source</th></tr>"
    body = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(st)}</td><td class=m>{html.escape(src)}</td></tr>"
        for k, st, src in rows
    )
    intro = (
        f"<p>{html.escape(cell.name)} ({html.escape(Path(cell.source).name)}): the values robohm calibrate "
        "measured, and the ones taken from elsewhere; the rest are as the cell file gives them.</p>"
    )
    return f"<h2>The cell's values</h2>{intro}<table>{head}{body}</table>"


def styled_page(title: str, body: str, text_for_fonts: str | None = None, subset=subset_font) -> str:
    """A whole page in the report's style: the embedded font subsets of its text (default: the body's
    text), the body (HTML)."""
    if text_for_fonts is None:
        text_for_fonts = html.unescape(_TAGS.sub(" ", body))
    fonts = font_face_css(text_for_fonts + title, subset=subset)
    style = _STYLE.replace("font-family:sans-serif", f"font-family:{font_stack()}")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{fonts}
{style}</style></head><body>
{body}
</body></html>
"""


def write_report(
    out: Path,
    job,
    mesh,
    layers,
    path,
    placement,
    posted: dict,
    files: list[str],
    cell=None,
    tools=None,
    settings: list[tuple[str, str, str, bool]] = (),
    subset=subset_font,
    placed=None,
    moves: MoveLines | None = None,
) -> Path:
    """Write report.html next to the other outputs (figures read from out's folder): the verdict and
    the key figures first, then the process, placement, pictures, programs, verification, the
    effective job and the files; tools: the cell tool of each kind of work (pipeline.stages.job_tools);
    settings: every key of the job as (section, key, its value as TOML text, set by "auto"); subset:
    the web fonts' subsetter (pipeline.report.webfont.subset_font, or a cache of it); placed: the
    robot-frame path as programmed and moves its program lines (pipeline.report.program_pane), for the
    table of layers."""
    root = out.parent
    lengths = path.length_by_kind()
    work = lengths["deposit"] + lengths["ink"] + lengths["machine"]
    ok = posted["ok"]
    v = pose_vector(placement.T_base_part)[0]
    programs = sorted(f for f in files if f.startswith("programs/"))
    nachi = [f for f in programs if not f.endswith(".gcode")]
    data = {f: (root / f).read_bytes() for f in programs}
    steps = sum(data[f].count(b"\r\n") for f in nachi)
    texts = list(posted.get("warnings", [])) + [f"repair: {r}" for r in mesh.metadata.get("robohm_repairs", [])]
    texts += [f"placement: {w}" for w in placement.scores.get("warnings", [])]
    flags = {k: n for k, n in posted.get("flags", {}).items() if n}
    if flags:
        texts.append("points near singularities: " + ", ".join(f"{k} {n}" for k, n in flags.items()))
    pl = job["placement"]
    warnings = ranked(
        [
            sag_caution(posted.get("sag_mm"), posted.get("compensated", False), job["process"]["layer_height_mm"]),
            bead_caution(posted.get("process", {})),
            edge_caution(
                placement.scores.get("position"),  # only a search scores a position
                pl["region"],
                cell.table_xy if cell is not None else None,
                pl["step_mm"],
            ),
            *(caution_of(t) for t in texts),
        ]
    )
    cell_rows = value_rows(cell.measured, cell.provisional) if cell is not None else []
    guessed = [k for k, status, _ in cell_rows if status == "provisional"]
    status = "PASSED" if ok else "FAILED"
    proc = posted.get("process", {})
    if cell is not None and "motion_limits" in proc:  # the motion model's limits: the robot's, not measured
        cell_rows.append(("the arm's motion limits", "provisional", proc["motion_limits"]))
    if cell is not None and "screw_response_s" in proc:
        cell_rows.append(
            ("the screw's response time", "provisional", f"{proc['screw_response_s']:g} s, [extruder] response_s")
        )
    clearance = posted.get("clearance_mm")
    key = [
        (
            "verdict",
            posted["report"].splitlines()[0],
            "the programs as written, parsed back and re-simulated in the cell",
        ),
        (
            "made",
            f"{len(layers)} layer{'s' * (len(layers) != 1)}, {len(path):,} path points",
            f"{job['process']['kind']} work",
        ),
        (
            "cycle time",
            hours_minutes(posted["duration_s"]),
            f"{posted.get('cycle_parts', '')}; with the arm's acceleration, jerk and A= blending (the robot "
            f"TOML's [motion], provisional); {hours_minutes(posted.get('programmed_s', 0.0))} at the programmed "
            "speeds without acceleration; the programs' headers and the verdict state the same",
        ),
        (
            "path length",
            f"{(work + lengths['travel']) / 1000:.2f} m "
            f"({work / 1000:.2f} m work, {lengths['travel'] / 1000:.2f} m travel)",
            "TCP travel along the programmed points",
        ),
    ]
    if "volume_cm3" in proc:
        key.append(
            (
                "material deposited",
                material_text(proc["volume_cm3"], proc["mass_g"], proc.get("material", "melt")),
                "what leaves the nozzle as the extruder G-code runs the screw (its lag, the primes that push back "
                "what the suck-backs draw), at the melt's density",
            )
        )
    if "bead_worst" in proc:
        key.append(
            (
                "bead",
                f"within {100 * proc['bead_worst']:.1f} % of its section",
                f"beyond {proc['bead_edge_mm']:g} mm of each start and stop, the screw's steps following the robot "
                f"(one screw speed per segment: {100 * proc['bead_worst_before']:.0f} %); screw response "
                f"{proc['screw_response_s']:g} s, provisional ([extruder] response_s)"
                + (
                    f"; the blends of A= cut the corners: the deposit path is {100 * proc['blend_cut']:.1f} % shorter "
                    "than programmed and its bead that much fuller (a tighter [post] work_zone_mm cuts less)"
                    if proc.get("blend_cut", 0.0) >= 0.005
                    else ""
                ),
            )
        )
    if clearance is not None:
        key.append(
            (
                "smallest clearance",
                f"{clearance:.0f} mm ({posted.get('clearance_where', '')})",
                "robot links from the table, fixtures and keep-outs (the cell keeps at least "
                + (f"{cell.min_clearance_mm:g} mm)" if cell is not None else "its minimum)"),
            )
        )
    key += [
        ("smallest joint-limit margin", f"{posted['margin_deg']:.2f} deg", "closest any joint comes to its limit"),
        ("IK branch", posted["branch"], "the arm configuration held along the whole path"),
        (
            "warnings",
            str(len(warnings) + bool(guessed)),
            "listed below, what changes the part first, each with what to change",
        ),
    ]
    p = job["process"]
    process_rows = [
        ("layer height", f"{p['layer_height_mm']:g} mm"),
        ("track width", f"{p['track_width_mm']:g} mm"),
        ("speeds", f"{p['speed_mm_s']:g} mm/s working, {p['travel_speed_mm_s']:g} mm/s travel"),
        ("raster angles; perimeters", f"{', '.join(f'{a:g}' for a in p['angles_deg'])} deg; {p['perimeters']}"),
    ]
    for kind, t in sorted((tools or {}).items()):
        out_no = f"output O{t.output}" if t.output is not None else "no enable output"
        process_rows.append((f"tool for {KIND_NAMES[kind]}", f"{t.name}, tool number H={t.h}, {out_no}"))
    if proc:
        over = f"{proc['overlap']:.3f}" + (" (auto: no voids for this bead)" if proc["overlap_auto"] else "")
        process_rows += [
            (
                "bead (width x layer height)",
                f"{proc['bead_mm'][0]:g} x {proc['bead_mm'][1]:g} mm, {proc['bead_shape']}",
            ),
            ("overlap; track spacing", f"{over}; {proc['spacing_mm']:.3f} mm nominal, evened out per island"),
            ("predicted voids", f"{100 * proc['voids']:.1f} % (Paper V eq 3)"),
        ]
        if "volume_cm3" in proc:
            process_rows += [
                (
                    "extruder flow",
                    f"{proc['mean_flow_mm3_s']:.0f} mm³/s mean, {proc['max_flow_mm3_s']:.0f} mm³/s highest",
                ),
                (
                    "screw speed",
                    f"{proc['min_rpm']:.1f} .. {proc['max_rpm']:.1f} rpm over {counted(proc['segments'], 'segment')}",
                ),
                ("barrel zones", ", ".join(f"{c:g}" for c in job["extruder"]["zone_temps_c"]) + " °C (feed .. nozzle)"),
                ("screw model", proc["screw"]),
            ]
    place_rows = [
        (
            "T_base_part",
            ", ".join(f"{x:.3f}" for x in v) + " (x, y, z mm; Rz, Ry, Rx deg)",
            "where the part frame sits",
        ),
        ("chosen by", placement.how, ""),
    ]
    paper_metric = placement.scores.get("accuracy_metric") == "paper"
    for k in ("accuracy", "deflection_mm", "margin_deg", "sigma_min"):
        if k in placement.scores:
            name, unit, meaning = PLACEMENT_METRICS["accuracy_paper" if k == "accuracy" and paper_metric else k]
            place_rows.append((name, f"{placement.scores[k]:.4g} {unit}".strip(), meaning))
    prog_rows = [("NACHI programs", ", ".join(Path(f).name for f in nachi)), ("program steps", f"{steps:,}")]
    dwell = job["post"]["prime_s"] + job["post"]["retract_s"]
    rows = layer_rows(
        placed if placed is not None else path, proc.get("layer_cm3", {}), dwell, moves, posted.get("layer_s")
    )
    previews = sorted(f for f in files if f.startswith("figures/layers/") and f.endswith(".png"))

    def figure(title: str, name: str) -> str:  # a section for a picture the run may not have made
        return (f"<h2>{title}</h2>" + _img(root / name)) if (root / name).exists() else ""

    warn_html = _warnings_html(warnings, guessed, cell)
    effective = "".join(
        f"<tr><th>[{s}] {html.escape(k)}</th><td>{html.escape(x)}{' (auto)' if auto else ''}</td></tr>"
        for s, k, x, auto in settings
    )
    links = "".join(f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>' for f in files)
    viewer = '<p><a href="viewer.html">open the interactive 3D view of the cell (viewer.html)</a></p>'
    fidelity = (
        f"<p>How the accuracy and stiffness terms compare with the papers' own tables, and why they differ: "
        f'<a href="{FIDELITY_DOC.as_uri()}">docs/fidelity.md</a>.</p>'
        if (root / "figures/placement_map.png").exists()
        else ""
    )
    cell_img = _img(root / "figures/cell.png", "the part in the cell") if (root / "figures/cell.png").exists() else ""
    body = f"""<h1>{html.escape(job.name)} <span class="{"ok" if ok else "bad"}">{status}</span></h1>
<p>{html.escape(job["job"]["description"])}</p>
{_metrics(key)}
{cell_img}{viewer if "viewer.html" in files else ""}
<h2>Warnings</h2>{warn_html}
<h2>Process settings</h2>{_table(process_rows)}
{_cell_values(cell_rows, cell)}
<h2>Placement</h2>{_metrics(place_rows)}
{figure("Placement search", "figures/placement_map.png")}{fidelity}
{figure("Build plan", "figures/plan.png")}
<h2>Toolpath</h2>{_img(root / "figures/toolpath.png")}
{figure("Track width check", "figures/track_widths.png")}
<h2>Joints along the path</h2>{_img(root / "figures/joints.png")}
{figure("Sag under the tool's weight", "figures/sag.png")}
{figure("The bead along the path", "figures/bead.png")}
{figure("Surface compensation", "figures/compensation.png")}
{layers_html(rows, previews)}
<h2>Programs</h2>{_table(prog_rows)}{programs_html(data)}
<h2>Verification</h2><pre>{html.escape(posted["report"])}</pre>
<h2>The effective job</h2><p>Every key with the value this run used (also in
<a href="job.resolved.toml">job.resolved.toml</a>).</p><details><summary>show all keys</summary>
<table>{effective}</table></details>
<h2>Files</h2><ul>{links}</ul>"""
    page = styled_page(f"robohm report: {job.name}", body, html.unescape(_TAGS.sub(" ", body)), subset)
    out.write_text(page, encoding="utf-8")
    return out


def write_failure_report(
    out: Path, job, kind: str, message: str, problems: list[str], picture: str | None = None
) -> Path:
    """out.failed/report.html: what failed and every problem (each with what changes it), for a run that
    shipped nothing; picture: the caption of problem.png beside it (the first problem drawn), if drawn."""
    items = "".join(
        f"<li>{html.escape(p)}"
        + (f"<br><span class=m>change: {html.escape(fix)}</span>" if (fix := problem_fix(p)) else "")
        + "</li>"
        for p in problems
    )
    body = f"""<h1>{html.escape(job.name)} <span class="bad">{html.escape(kind)}</span></h1>
<p>{html.escape(job["job"]["description"])}</p>
<p>Nothing was written to out/: the last good run (if any) is still there.</p>
<pre>{html.escape(message)}</pre>
{_problem_img(out.parent, picture)}
<h2>Problems ({len(problems)})</h2><ol>{items}</ol>"""
    page = styled_page(f"robohm report: {job.name} ({kind})", body, html.unescape(_TAGS.sub(" ", body)))
    out.write_text(page, encoding="utf-8")
    return out
