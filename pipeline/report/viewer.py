"""out/viewer.html: the cell in 3D in one offline page (plotly, its JavaScript embedded).

The robot moves along the path with the play button or the pose slider; the layer slider
shows the part built up to a layer; "whole cell" and "work zone" frame the view; the legend
switches the table, the part, the surface and each kind of move on and off. Every length is in
mm in the robot base frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import plotly.graph_objects as go

from pipeline.report.scene import KIND_COLOURS, CellScene, path_polylines, work_zone
from slicing.toolpath import DEPOSIT, INK, KIND_NAMES, MACHINE, TRAVEL

#: At most this many steps on the layer slider (layers are grouped evenly beyond it).
MAX_LAYER_STEPS = 40
#: The page's plot element id (fixed: the same job gives the same bytes).
DIV_ID = "robohm-cell"


def _mesh_trace(name: str, v: np.ndarray, f: np.ndarray, colour: str | None, opacity: float) -> go.Mesh3d:
    """A triangle mesh (vertices mm, faces) in one colour (None: coloured per face afterwards)."""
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
    )


def _layer_groups(scene: CellScene) -> list[tuple[int, int]]:
    """(first, last) layer index of each step of the layer slider."""
    layers = np.unique(scene.path.layer[scene.drawn]) if scene.path is not None and len(scene.drawn) else []
    if len(layers) == 0:
        return []
    edges = np.array_split(layers, min(len(layers), MAX_LAYER_STEPS))
    return [(int(g[0]), int(g[-1])) for g in edges if len(g)]


def viewer_figure(scene: CellScene) -> go.Figure:
    """The plotly figure of a scene: static meshes, path traces by kind and layer group, the robot
    (animated over its poses), the measured surface."""
    traces: list = [_mesh_trace(m.name, m.vertices, m.faces, m.colour, m.opacity) for m in scene.meshes]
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
    groups = _layer_groups(scene)
    layer_of: list[int] = []  # the group of each path trace
    shown: set[int] = set()  # the kinds with a legend entry (one entry a kind, for all its traces)
    for g, (a, b) in enumerate(groups):
        mask = (scene.path.layer >= a) & (scene.path.layer <= b)
        for kind in (DEPOSIT, INK, MACHINE, TRAVEL):
            line = path_polylines(scene.path, scene.drawn, kind, mask)
            if len(line) == 0:
                continue
            traces.append(
                go.Scatter3d(
                    x=line[:, 0],
                    y=line[:, 1],
                    z=line[:, 2],
                    mode="lines",
                    line=dict(color=KIND_COLOURS[kind], width=2 if kind == TRAVEL else 4),
                    opacity=0.6 if kind == TRAVEL else 1.0,
                    name=KIND_NAMES[kind],
                    legendgroup=KIND_NAMES[kind],
                    showlegend=kind not in shown,
                    hoverinfo="name",
                    visible=g == 0,  # the page opens on the first layers: the robot at its first point stays in view
                )
            )
            layer_of.append(g)
            shown.add(kind)
    robot_trace = len(traces)
    v0 = scene.robot_poses[0]
    robot = _mesh_trace("robot and tool", v0, scene.robot_faces, None, 1.0)
    robot.update(facecolor=scene.robot_colours, color=None)
    traces.append(robot)
    traces.append(_tcp_trace(scene.tcp[0]))
    fig = go.Figure(data=traces)
    fig.frames = [
        go.Frame(
            data=[go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2]), _tcp_trace(t)],
            traces=[robot_trace, robot_trace + 1],
            name=f"p{int(i)}",
        )
        for v, t, i in zip(scene.robot_poses, scene.tcp, scene.pose_index)
    ]
    sliders = [
        dict(
            active=0,
            currentvalue=dict(prefix="robot at path point "),
            pad=dict(t=40),
            steps=[
                dict(
                    label=str(int(i)),
                    method="animate",
                    args=[[f"p{int(i)}"], dict(mode="immediate", frame=dict(duration=0, redraw=True))],
                )
                for i in scene.pose_index
            ],
        )
    ]
    if groups:
        first_path = robot_trace - len(layer_of)  # the path traces come just before the robot's
        steps = []
        for g, (a, b) in enumerate(groups):
            visible = [True] * len(traces)
            for t, tg in enumerate(layer_of):
                visible[first_path + t] = tg <= g
            steps.append(dict(label=str(b), method="restyle", args=[{"visible": visible}]))
        sliders.append(dict(active=0, currentvalue=dict(prefix="built up to layer "), pad=dict(t=110), steps=steps))
    fig.update_layout(
        title=dict(text=scene.title, x=0.01),
        scene=dict(
            aspectmode="data",
            xaxis=dict(title=dict(text="x [mm]")),
            yaxis=dict(title=dict(text="y [mm]")),
            zaxis=dict(title=dict(text="z [mm]")),
        ),
        legend=dict(x=0.01, y=0.92),
        margin=dict(l=0, r=0, t=40, b=0),
        height=820,
        sliders=sliders,
        updatemenus=[
            _buttons(
                0.0,
                False,
                dict(
                    label="play",
                    method="animate",
                    args=[None, dict(frame=dict(duration=120, redraw=True), fromcurrent=True)],
                ),
                dict(label="pause", method="animate", args=[[None], dict(mode="immediate")]),
            ),
            _buttons(
                0.12,
                True,
                dict(label="whole cell", method="relayout", args=[_whole_cell()]),
                dict(label="work zone", method="relayout", args=[_work_zone(scene)]),
            ),
        ],
    )
    return fig


def _buttons(y: float, active: bool, *buttons: dict) -> dict:
    """A row of buttons at the left edge, y up from the bottom (a fraction of the plot's height)."""
    return dict(type="buttons", showactive=active, x=0.01, y=y, xanchor="left", yanchor="bottom", buttons=list(buttons))


def _whole_cell() -> dict:
    return {f"scene.{a}axis.autorange": True for a in "xyz"} | {"scene.aspectmode": "data"}


def _work_zone(scene: CellScene) -> dict:
    """The scene's axis ranges of the work zone cube (pipeline.report.scene.work_zone)."""
    lo, hi = work_zone(scene)
    out = {f"scene.{a}axis.range": [float(x0), float(x1)] for a, x0, x1 in zip("xyz", lo, hi)}
    return out | {"scene.aspectmode": "cube"}


def _tcp_trace(p: np.ndarray) -> go.Scatter3d:
    return go.Scatter3d(
        x=[p[0]], y=[p[1]], z=[p[2]], mode="markers", marker=dict(size=6, color="#d62728"), name="TCP", hoverinfo="name"
    )


def write_viewer(scene: CellScene, out: Path, note: str = "") -> Path:
    """Write the self-contained viewer page (no network: plotly.js is embedded)."""
    fig = viewer_figure(scene)
    notes = [note, *scene.notes]
    caption = " ".join(n for n in notes if n)
    # marks the page as drawn (a browser test reads it) and shows the notes under the plot
    post = (
        "var el = document.getElementById('{plot_id}'); el.setAttribute('data-robohm-scene', 'ready');"
        + f"var p = document.createElement('p'); p.textContent = {json.dumps(caption)}; el.parentNode.appendChild(p);"
    )
    fig.write_html(
        out,
        include_plotlyjs=True,
        full_html=True,
        div_id=DIV_ID,
        post_script=post,
        auto_play=False,
        config=dict(displaylogo=False, responsive=True),
    )
    return out
