"""out/viewer.html: the cell as a simulation, in one offline page (plotly, its JavaScript embedded).

One timeline over the path: the robot at point i (the pose nearest before it), the deposit built
up to point i, the program line (and the G-code line) that moves there. The layer slider jumps
along the same timeline; play resumes from wherever the timeline is. The page opens framed on the
part and its path ("part"); "whole cell" shows the cell. The tool is translucent and can be hidden;
the legend switches the table, the part, the surface and each kind of move. The robot is its
links on their DH frames (pipeline.report.scene.arm_bodies), moved in the page from the frames of
each pose. Every length is in mm in the robot base frame.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import plotly.graph_objects as go

from pipeline.report.scene import (
    KIND_COLOURS,
    TOOL_COLOUR,
    CellScene,
    bounding_cube,
    polyline_points,
    work_zone,
)
from slicing.toolpath import DEPOSIT, INK, KIND_NAMES, MACHINE, TRAVEL

#: The page's plot element id (fixed: the same job gives the same bytes).
DIV_ID = "robohm-cell"
#: Opacity of the tool's body (see-through: the nozzle's work stays in sight).
TOOL_OPACITY = 0.35
KINDS = (DEPOSIT, INK, MACHINE, TRAVEL)


def _mesh_trace(name: str, v: np.ndarray, f: np.ndarray, colour, opacity: float, **kw) -> go.Mesh3d:
    """A triangle mesh (vertices mm, faces) in one colour (or one a face: facecolor)."""
    return go.Mesh3d(
        x=v[:, 0],
        y=v[:, 1],
        z=v[:, 2],
        i=f[:, 0],
        j=f[:, 1],
        k=f[:, 2],
        color=colour,
        opacity=opacity,
        name=name,
        showlegend=True,
        flatshading=True,
        hoverinfo="name",
        **kw,
    )


def _lines(line: np.ndarray, style: dict, opacity: float, name: str, group: str, **kw) -> go.Scatter3d:
    """A polyline trace (rows (P,3) mm, NaN or None rows between runs)."""
    return go.Scatter3d(
        x=list(line[:, 0]) if line.dtype == object else line[:, 0],
        y=list(line[:, 1]) if line.dtype == object else line[:, 1],
        z=list(line[:, 2]) if line.dtype == object else line[:, 2],
        mode="lines",
        line=style,
        opacity=opacity,
        name=name,
        legendgroup=group,
        hoverinfo="name",
        **kw,
    )


def _round(a: np.ndarray, decimals: int) -> list:
    """An array as nested lists of rounded numbers (NaN -> None), for the page's JSON."""
    r = np.round(np.asarray(a, dtype=float), decimals) + 0.0
    return np.where(np.isfinite(r), r, None).tolist()


def viewer_figure(scene: CellScene) -> tuple[go.Figure, dict]:
    """The plotly figure of a scene (static meshes, the planned path faint and the built path by kind,
    the links, the tool, the TCP) and the trace numbers the page's script updates."""
    traces: list = []
    for m in scene.meshes:
        opacity = min(m.opacity, 0.35) if m.name == "part" else m.opacity
        traces.append(_mesh_trace(m.name, m.vertices, m.faces, m.colour, opacity))
    if scene.surface is not None:
        X, Y, Z = scene.surface
        traces.append(
            go.Surface(
                x=X,
                y=Y,
                z=Z,
                colorscale="Viridis",
                opacity=0.85,
                name="measured surface",
                showlegend=True,
                colorbar=dict(title=dict(text="surface z [mm]"), len=0.5, x=1.0),
            )
        )
    built: dict[str, int] = {}
    if scene.path is not None:
        for kind in KINDS:
            line, point = polyline_points(scene.path, scene.drawn, kind)
            if len(line) == 0:
                continue
            first = int(np.searchsorted(point, scene.drawn[0], side="right"))  # built at the timeline's start
            name = KIND_NAMES[kind]
            style = dict(color=KIND_COLOURS[kind], width=2 if kind == TRAVEL else 4)
            travel = kind == TRAVEL
            planned = dict(visible="legendonly") if travel else {}
            traces.append(_lines(line, style, 0.12, f"{name}, planned", f"{name} planned", **planned))
            built[name] = len(traces)
            # built up to the timeline's start, as plain lists: the page's script restyles this trace
            start = np.array(_round(line[:first], 2), dtype=object).reshape(-1, 3)
            traces.append(_lines(start, style, 0.6 if travel else 1.0, f"{name}, built to the point", name))
    arm, v0 = scene.arm, scene.robot_poses[0]
    n_link = arm.tool_vertex_from
    f_link = arm.faces[: arm.tool_from]
    robot = len(traces)
    traces.append(
        _mesh_trace("robot", v0[:n_link], f_link, None, 1.0, facecolor=list(scene.robot_colours[: arm.tool_from]))
    )
    tool = None
    if len(arm.faces) > arm.tool_from:
        tool = len(traces)
        traces.append(_mesh_trace("tool", v0[n_link:], arm.faces[arm.tool_from :] - n_link, TOOL_COLOUR, TOOL_OPACITY))
    tcp = len(traces)
    p = scene.tcp[0]
    traces.append(
        go.Scatter3d(x=[p[0]], y=[p[1]], z=[p[2]], mode="markers", marker=dict(size=5, color="#d62728"), name="TCP")
    )
    lo, hi = work_zone(scene)
    fig = go.Figure(data=traces)
    fig.update_layout(
        title=dict(text=scene.title, x=0.01),
        scene=dict(
            aspectmode="cube",
            xaxis=dict(title=dict(text="x [mm]"), range=[float(lo[0]), float(hi[0])]),
            yaxis=dict(title=dict(text="y [mm]"), range=[float(lo[1]), float(hi[1])]),
            zaxis=dict(title=dict(text="z [mm]"), range=[float(lo[2]), float(hi[2])]),
        ),
        legend=dict(x=0.01, y=0.95),
        margin=dict(l=0, r=0, t=40, b=0),
        height=720,
        uirevision="robohm",
    )
    return fig, {"built": built, "robot": robot, "tool": tool, "tcp": tcp}


def viewer_data(scene: CellScene, traces: dict, pane: list, gcode: list) -> dict:
    """What the page's script needs: the timeline's points, the built traces' vertices with the point
    each belongs to, the poses' DH frames, the arm's bodies in their frames, the layers, the lines."""
    path, drawn = scene.path, np.asarray(scene.drawn, dtype=int)
    kinds = {}
    if path is not None:
        for kind in KINDS:
            line, idx = polyline_points(path, drawn, kind)
            if len(line) == 0:
                continue
            kinds[KIND_NAMES[kind]] = {"x": _round(line[:, 0], 2), "y": _round(line[:, 1], 2)}
            kinds[KIND_NAMES[kind]] |= {"z": _round(line[:, 2], 2), "point": idx.tolist()}
    layers = []
    if path is not None and len(drawn):
        lay = path.layer[drawn]
        for v in np.unique(lay):
            at = np.flatnonzero(lay == v)
            layers.append([int(v), int(at[0]), int(at[-1])])  # layer, first and last timeline step
    arm = scene.arm
    frames = scene.frames[:, :, :3, :]  # (K,7,3,4): rotation and translation rows
    return {
        "points": drawn.tolist(),
        "layers": layers,
        "kinds": kinds,
        "traces": traces,
        "poses": scene.pose_index.tolist(),
        "frames": _round(frames.reshape(len(frames), -1), 4),
        "local": _round(arm.local, 3),
        "frameOf": arm.frame.tolist(),
        "toolFrom": int(arm.tool_vertex_from),
        "tcp": _round(scene.tcp, 3),
        "moves": [[int(k), f, int(no), text] for k, f, no, text in pane],
        "gcode": [[int(a), int(b), int(no), text] for a, b, no, text in gcode],
        "whole": _round(np.array(_whole(scene)), 1),
        "part": _round(np.array(work_zone(scene)), 2),
    }


def _whole(scene: CellScene) -> tuple[np.ndarray, np.ndarray]:
    """The cube around the whole cell and the robot."""
    return bounding_cube(np.concatenate([m.vertices for m in scene.meshes] + [scene.robot_poses[0]]))


_CONTROLS = """<div id="robohm-controls" style="display:flex;flex-wrap:wrap;gap:.6em;align-items:center;margin:.4em 0">
<button id="rb-play" type="button">play</button><button id="rb-pause" type="button">pause</button>
<label>path point <input id="rb-time" type="range" min="0" max="0" value="0" style="width:28em"></label>
<span id="rb-time-text"></span>
<label>built up to layer <input id="rb-layer" type="range" min="0" max="0" value="0" style="width:12em"></label>
<span id="rb-layer-text"></span>
<button id="rb-view-part" type="button">part</button><button id="rb-view-cell" type="button">whole cell</button>
<label><input id="rb-tool" type="checkbox" checked> tool</label>
</div>"""

_PANE = """<pre id="rb-pane" style="margin:.3em 0;padding:.4em;background:#f4f4f4;white-space:pre-wrap;
overflow-wrap:anywhere;min-height:3.2em"></pre>"""

_SCRIPT = """
(function () {
  var D = JSON.parse(document.getElementById('robohm-data').textContent);
  var el = document.getElementById('%(div)s');
  var time = document.getElementById('rb-time'), layer = document.getElementById('rb-layer');
  var nPts = D.points.length, timer = null, state = {step: 0, point: 0, pose: 0, built: {}, tool: true};
  window.robohmViewer = state; window.robohmData = D;
  time.max = Math.max(nPts - 1, 0);
  layer.max = Math.max(D.layers.length - 1, 0);
  function upper(a, v) { var lo = 0, hi = a.length; while (lo < hi) { var m = (lo + hi) >> 1;
    if (a[m] <= v) lo = m + 1; else hi = m; } return lo; }
  function posed(k) {
    var F = D.frames[k], n = D.local.length, x = new Array(n), y = new Array(n), z = new Array(n);
    for (var v = 0; v < n; v++) { var f = 12 * D.frameOf[v], p = D.local[v];
      x[v] = F[f] * p[0] + F[f + 1] * p[1] + F[f + 2] * p[2] + F[f + 3];
      y[v] = F[f + 4] * p[0] + F[f + 5] * p[1] + F[f + 6] * p[2] + F[f + 7];
      z[v] = F[f + 8] * p[0] + F[f + 9] * p[1] + F[f + 10] * p[2] + F[f + 11]; }
    return [x, y, z];
  }
  var movePoints = D.moves.map(function (r) { return r[0]; });
  var layerSteps = D.layers.map(function (r) { return r[1]; });
  function line(i) {
    var text = '', m = upper(movePoints, i) - 1;
    if (m >= 0) { var r = D.moves[m]; text = r[1] + ' line ' + r[2] + ' (point ' + r[0] + '): ' + r[3]; }
    for (var g = 0; g < D.gcode.length; g++) { var s = D.gcode[g];
      if (s[0] <= i && i <= s[1]) { text += '\\nextruder.gcode line ' + s[2] + ' (points ' + s[0] + '..' + s[1] +
        '): ' + s[3]; break; } }
    return text || 'no program line moves to this point (a joint move, or the first point)';
  }
  function show(step, drawn) {  // drawn: the plot already shows this step (the page as written shows step 0)
    step = Math.max(0, Math.min(nPts - 1, step | 0));
    var i = nPts ? D.points[step] : 0, k = Math.max(upper(D.poses, i) - 1, 0);
    state.step = step; state.point = i; state.pose = D.poses[k];
    time.value = step;
    var ids = [], xs = [], ys = [], zs = [];
    Object.keys(D.kinds).forEach(function (name) {
      var K = D.kinds[name], n = upper(K.point, i);
      state.built[name] = n ? K.point[n - 1] : -1;
      ids.push(D.traces.built[name]); xs.push(K.x.slice(0, n)); ys.push(K.y.slice(0, n)); zs.push(K.z.slice(0, n));
    });
    var P = posed(k), t = D.toolFrom;
    ids.push(D.traces.robot); xs.push(P[0].slice(0, t)); ys.push(P[1].slice(0, t)); zs.push(P[2].slice(0, t));
    if (D.traces.tool !== null) {
      ids.push(D.traces.tool); xs.push(P[0].slice(t)); ys.push(P[1].slice(t)); zs.push(P[2].slice(t)); }
    ids.push(D.traces.tcp); xs.push([D.tcp[k][0]]); ys.push([D.tcp[k][1]]); zs.push([D.tcp[k][2]]);
    if (!drawn) Plotly.restyle(el, {x: xs, y: ys, z: zs}, ids);
    var L = upper(layerSteps, step) - 1;
    if (L >= 0) { layer.value = L; document.getElementById('rb-layer-text').textContent = 'layer ' + D.layers[L][0]; }
    document.getElementById('rb-time-text').textContent = 'point ' + i + ' (robot at point ' + state.pose + ')';
    document.getElementById('rb-pane').textContent = line(i);
  }
  function pause() { if (timer !== null) { clearInterval(timer); timer = null; } state.playing = false; }
  function play() {
    pause(); state.playing = true;
    var stride = Math.max(1, Math.round(nPts / 600));
    timer = setInterval(function () { if (state.step >= nPts - 1) { pause(); return; }
      show(state.step + stride); }, 60);
  }
  function view(box) {
    Plotly.relayout(el, {'scene.xaxis.range': [box[0][0], box[1][0]], 'scene.yaxis.range': [box[0][1], box[1][1]],
      'scene.zaxis.range': [box[0][2], box[1][2]], 'scene.aspectmode': 'cube'});
  }
  time.addEventListener('input', function () { pause(); show(+time.value); });
  layer.addEventListener('input', function () { pause(); var r = D.layers[+layer.value]; if (r) show(r[2]); });
  document.getElementById('rb-play').addEventListener('click', play);
  document.getElementById('rb-pause').addEventListener('click', pause);
  document.getElementById('rb-view-part').addEventListener('click', function () { view(D.part); });
  document.getElementById('rb-view-cell').addEventListener('click', function () { view(D.whole); });
  document.getElementById('rb-tool').addEventListener('change', function (e) {
    state.tool = e.target.checked;
    if (D.traces.tool !== null) Plotly.restyle(el, {visible: e.target.checked}, [D.traces.tool]); });
  state.show = show; state.play = play; state.pause = pause;
  show(0, true);
  el.setAttribute('data-robohm-scene', 'ready');
})();
"""


def write_viewer(scene: CellScene, out: Path, note: str = "", pane=(), gcode=()) -> Path:
    """Write the self-contained viewer page (no network: plotly.js is embedded). pane: (path point,
    program file, line number, line) rows of the moves (pipeline.report.program_pane.MoveLines.pane)
    and gcode: (first, last point, line number, line) rows, for the program pane."""
    fig, traces = viewer_figure(scene)
    data = viewer_data(scene, traces, list(pane), list(gcode))
    notes = " ".join(n for n in [note, *scene.notes] if n)
    plot = fig.to_html(
        include_plotlyjs=True, full_html=False, div_id=DIV_ID, config=dict(displaylogo=False, responsive=True)
    )
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(scene.title)}</title></head>"
        '<body style="font-family:sans-serif;margin:.6em">'
        f"{_CONTROLS}{plot}{_PANE}<p>{html.escape(notes)}</p>"
        f'<script type="application/json" id="robohm-data">{payload}</script>'
        f"<script>{_SCRIPT % {'div': DIV_ID}}</script></body></html>\n"
    )
    out.write_text(page, encoding="utf-8")
    return out
