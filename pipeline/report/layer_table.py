"""The report's table of layers and of program files: per layer its time, material, path length and
the program line it starts on; per file its size, line count and first lines."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from pipeline.report.program_pane import MoveLines
from slicing.toolpath import TRAVEL, hours_minutes

#: Lines of each program file the report shows.
HEAD_LINES = 8


def layer_rows(
    placed, layer_cm3: dict, dwell_s: float, moves: MoveLines | None, layer_s: dict | None = None
) -> list[tuple[int, float, float, float, str]]:
    """(layer, seconds, cm³, path length mm, first program line) of each layer of the robot-frame path:
    its moves as the motion model runs them (layer_s: {str(layer): s}, from the verifier) or else at the
    programmed speeds, and the dwells of its work segments (dwell_s each); its material from the
    extruder's segments (layer_cm3: {str(layer): cm³}); the program line of its first point, or of the
    first matched move after it (moves: pipeline.report.program_pane)."""
    n = len(placed)
    if n < 2:
        return []
    d = np.concatenate([[0.0], np.linalg.norm(np.diff(placed.points, axis=0), axis=1)])
    t = d / np.maximum(placed.speed, 1e-9)
    layer = np.asarray(placed.layer)
    work = placed.kind != TRAVEL
    starts = np.flatnonzero(work & np.concatenate([[True], ~work[:-1]]))  # the first point of each work segment
    layers, first = np.unique(layer, return_index=True)
    length = np.bincount(np.searchsorted(layers, layer), weights=d, minlength=len(layers))
    secs = np.bincount(np.searchsorted(layers, layer), weights=t, minlength=len(layers))
    if layer_s:
        secs = np.array([float(layer_s.get(str(int(v)), s)) for v, s in zip(layers, secs)])
    secs += dwell_s * np.bincount(np.searchsorted(layers, layer[starts]), minlength=len(layers))
    lines = moves.first_from(first) if moves is not None else [None] * len(first)
    rows = []
    for k, (v, at) in enumerate(zip(layers.tolist(), lines)):
        line = f"{at[0]} line {at[1]}" if at is not None else ""
        rows.append(
            (int(v), float(secs[k]), float(layer_cm3.get(str(v), layer_cm3.get(v, 0.0))), float(length[k]), line)
        )
    return rows


def layers_html(rows, previews: list[str]) -> str:
    """The layers section: a table (collapsed beyond a screenful) and, with layer pictures, a slider over them."""
    if not rows:
        return ""
    head = "<tr><th>layer</th><th>time</th><th>material</th><th>path length</th><th>first program line</th></tr>"
    body = "".join(
        f"<tr><td>{v}</td><td>{hours_minutes(s)}</td><td>{c:.3g} cm³</td><td>{m / 1000:.3f} m</td>"
        f"<td>{html.escape(line)}</td></tr>"
        for v, s, c, m, line in rows
    )
    table = f"<table>{head}{body}</table>"
    if len(rows) > 12:
        table = f"<details><summary>{len(rows)} layers: time, material, length, first line</summary>{table}</details>"
    note = (
        "<p class=m>Each layer's moves as the motion model runs them (acceleration, jerk, A= blending) and the "
        "dwells of its work segments (the "
        "joint moves of approaches and tool changes are in the cycle time only); material as the extruder "
        "G-code delivers it.</p>"
    )
    strip = ""
    if previews:
        files = ",".join(f'"{html.escape(p)}"' for p in previews)
        strip = (
            f'<p><label>layer picture <input id="rb-layer-pic" type="range" min="0" max="{len(previews) - 1}" '
            f'value="0" style="width:30em"></label> <span id="rb-layer-name">{html.escape(previews[0])}</span></p>'
            f'<img id="rb-layer-img" src="{html.escape(previews[0])}" alt="layer picture" style="max-width:100%">'
            f"<script>(function(){{var f=[{files}],s=document.getElementById('rb-layer-pic');"
            "s.addEventListener('input',function(){document.getElementById('rb-layer-img').src=f[+s.value];"
            "document.getElementById('rb-layer-name').textContent=f[+s.value];});})();</script>"
        )
    return f"<h2>Layers</h2>{note}{table}{strip}"


def programs_html(files: dict[str, bytes]) -> str:
    """The programs section: each program file's (name -> bytes) size, line count and first lines."""
    rows = []
    for f, data in files.items():
        lines = data.decode("utf-8", errors="replace").splitlines()
        head = "\n".join(lines[:HEAD_LINES])
        rows.append(
            f"<tr><th>{html.escape(Path(f).name)}</th><td>{len(data) / 1024:,.1f} kB</td><td>{len(lines):,}</td>"
            f"<td><details><summary>first {min(HEAD_LINES, len(lines))} lines</summary>"
            f"<pre>{html.escape(head)}</pre></details></td></tr>"
        )
    head = "<tr><th>file</th><th>size</th><th>lines</th><th>beginning</th></tr>"
    return f"<table>{head}{''.join(rows)}</table>"
