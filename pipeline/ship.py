"""What a run writes into out/ beside its programs: the toolpaths, contour points, placement files, the
pictures, the cell in 3D (picture, viewer, glTF) and the report.

A picture is drawn only when what it shows changed: each is kept in the job's cache under the content
of its inputs (arrays by their bytes; pipeline.cache.content_key) and copied from there otherwise, so
an edit that leaves the motion as it was redraws nothing of it; a process also keeps its latest
pictures, for the other jobs of a batch. Drawing is deterministic, so a copy holds the same bytes a
fresh drawing would.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path
from typing import Callable

import numpy as np
import shapely

from pipeline.cache import Cache, content_key
from pipeline.celltools import job_tools, main_tool
from pipeline.forked import Forked
from pipeline.job import Job, toml_value
from pipeline.jobfile import effective_values, resolved_text
from pipeline.memory import peak_resident_bytes, resident_bytes
from pipeline.planjob import write_plan_graph
from pipeline.report.figures import bead_figure, compensation_figure, joints_figure, sag_figure
from pipeline.report.maps import placement_figure, placement_files, trackwidth_figure
from pipeline.report.page import write_report
from pipeline.report.previews import layer_figure, overview_figure
from pipeline.report.program_pane import gcode_lines, move_lines
from pipeline.report.scene import CellScene, cell_figure, cell_glb, cell_scene
from pipeline.report.viewer import write_viewer
from pipeline.report.webfont import subset_font
from pipeline.settings import build
from pipeline.stages import robot_frame_stage
from pipeline.uptodate import LOG
from postproc.bead import arrival_times
from postproc.settings import MotionSettings
from robot.evaluate import PAPER_ERROR_GROUPS
from robot.trackwidth import track_widths
from robot.trajectory import MotionLimits
from slicing.raster import raster_tracks, write_contour_points
from slicing.toolpath import DEPOSIT, Toolpath, write_toolpath

#: Pictures this process drew or read lately, by key (a batch of runs of like jobs shares them).
_RECENT: OrderedDict[str, bytes] = OrderedDict()
#: How many pictures _RECENT holds at most.
RECENT_PICTURES = 64
#: A run holding more than FORK_BELOW_GB (resident: a large job) draws its pictures in as many forked
#: children as fit under the most it has held so far, CHILD_GB each (the pages a child adds: 60-130 MB a
#: picture), in its own process when none fits: its pictures never raise a large job's peak memory.
FORK_BELOW_GB = 0.6
CHILD_GB = 0.13


class Pictures:
    """Pictures drawn into out/, or copied from the cache when their inputs are unchanged. The ones to
    draw are drawn in forked children on every core (pipeline.forked) while the run writes the rest (past
    FORK_BELOW_GB in as many as fit under the run's peak so far, or in its own process); finish() waits
    for them and keeps them in the cache (the report, which holds them, comes after). As a context
    manager, leaving it kills whatever is still being drawn (an error on the way)."""

    def __init__(self, cache: Cache, progress: Callable[[int, int], None] | None = None, workers: int | None = None):
        held = (resident_bytes() or 0) / 2**30
        if workers is None and held > FORK_BELOW_GB:  # a large job: memory before speed
            room = (peak_resident_bytes() or 0) / 2**30 - held
            workers = min(os.cpu_count() or 1, max(0, int(room / CHILD_GB)))
        self.cache = cache
        self.drawn: list[str] = []
        self.reused: list[str] = []
        self.progress = progress  # (pictures done, pictures expected), after each picture
        self.done, self.expected = 0, 0
        self._forked = Forked(workers, on_done=lambda _: self._tick())
        self._pending: list[tuple[str, str, Path]] = []  # (stage, key, file) of the pictures being drawn
        # the digests of the arrays the pictures' keys are made of (the outputs stage changes none of them)
        self._digests: dict = {}

    def __enter__(self) -> Pictures:
        return self

    def __exit__(self, *exc) -> None:
        self._forked.stop()

    def _stored(self, stage: str, key: str) -> bytes | None:
        """The bytes of `stage` for this key, from the job's cache or this process's latest (None: none)."""
        entry = f"picture_{stage}"  # apart from the stages' own entries (a stage keeps its newest few)
        data = self.cache.get(entry, key, "bytes", record=False)
        if data is None and self.cache.enabled and key in _RECENT:  # made for another job of this batch
            data = _RECENT[key]
            self.cache.put(entry, key, "bytes", data, record=False)
        if data is not None:
            self._recent(key, data)
        return data

    def _keep(self, stage: str, key: str, data: bytes) -> None:
        """Keep the bytes just made of `stage` in the job's cache and this process's latest."""
        self.cache.put(f"picture_{stage}", key, "bytes", data, record=False)
        self.drawn.append(stage)
        self._recent(key, data)

    @staticmethod
    def _recent(key: str, data: bytes) -> None:
        _RECENT[key] = data
        _RECENT.move_to_end(key)
        while len(_RECENT) > RECENT_PICTURES:
            _RECENT.popitem(last=False)

    def _tick(self) -> None:
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, max(self.done, self.expected))

    def cached(self, stage: str, make: Callable[[], bytes], *inputs) -> bytes:
        """The bytes of `stage` for these inputs: from the job's cache, from this process's latest, or
        made by make() here (and kept in both)."""
        key = content_key(stage, *inputs, memo=self._digests)
        data = self._stored(stage, key)
        if data is not None:
            self.reused.append(stage)
            return data
        data = make()
        self._keep(stage, key, data)
        return data

    def draw(self, stage: str, target: Path, draw: Callable[[Path], object], *inputs) -> None:
        """Write the picture `stage` to target: the cached bytes of the same inputs, or drawn by
        draw(target) in a forked child (here, for a large job); a picture's stage name holds letters,
        digits and underscores."""
        key = content_key(stage, *inputs, memo=self._digests)
        data = self._stored(stage, key)
        if data is not None:
            self.reused.append(stage)
            if not target.exists():
                target.write_bytes(data)
            self._tick()
            return
        self._pending.append((stage, key, target))
        self._forked.start(stage, lambda: draw(target))

    def font(self, alias: str, chars: str) -> bytes:
        """The report's font subset of `chars` from font `alias` (the web fonts' subsetter, cached)."""
        return self.cached("font", lambda: subset_font(alias, chars), alias, chars)

    def finish(self) -> None:
        """Wait for the pictures being drawn (a failure raises), and keep them in the cache."""
        self._forked.wait()
        for stage, key, target in self._pending:
            self._keep(stage, key, target.read_bytes())
        self._pending.clear()


def _path_content(path: Toolpath) -> tuple:
    return (path.points, path.axis, path.kind, path.layer, path.speed, path.width, path.frame)


def _layer_content(layer) -> tuple:
    return (layer.index, layer.z, layer.top, np.frombuffer(shapely.to_wkb(layer.polygon), dtype=np.uint8))


def _robot_content(robot) -> tuple:
    return (robot.name, robot.dh, robot.joint_limits, robot.base, robot.tool, robot.joint_stiffness)


def _scene_content(scene: CellScene) -> tuple:
    meshes = [(m.name, m.vertices, m.faces, m.colour, m.opacity) for m in scene.meshes]
    parts = [scene.title, *[x for m in meshes for x in m], scene.robot_faces, scene.robot_poses]
    parts += [list(scene.robot_colours), scene.pose_index, scene.tcp, scene.drawn, scene.notes]
    parts += [scene.frames, scene.arm.local, scene.arm.frame, scene.arm.tool_from]
    parts += [*_path_content(scene.path)] if scene.path is not None else [None]
    parts += list(scene.surface) if scene.surface is not None else [None]
    return tuple(parts)


def write_outputs(
    tmp: Path,
    job: Job,
    mesh,
    layers,
    path,
    placed,
    placement,
    posted,
    robot,
    plan,
    programs: list[str],
    cell,
    surface: Callable[[], object],
    pictures: Pictures,
) -> list[str]:
    """Everything of out/ but the programs (already written: their names in `programs`); all names.
    surface: the measured surface, fitted when first asked, drawn under the compensated path."""
    names = list(programs)
    tools = job_tools(cell, job["process"], job["model"]["multi_axis"])
    previews = job["outputs"]["layer_previews"]
    # the pictures about to be drawn (or copied from the cache), for the progress count
    pictures.expected = 4 + bool(placement.maps) + any(t.mass_kg > 0 for t in tools.values())
    pictures.expected += ("compensation" in placed.meta) + (len(layers) if previews != "none" else 0)
    bead = posted.get("process", {})
    pictures.expected += "bead_curve" in bead
    formats = [f for f in ("csv", "json") if job["outputs"][f]]
    names += write_toolpath(path, tmp, "toolpath_part", formats)
    names += write_toolpath(placed, tmp, "toolpath_robot", formats)
    p = job["process"]
    write_contour_points(
        tmp / "contour_points.txt",
        layers,
        p["track_width_mm"],
        p["overlap"],
        p["angles_deg"],
        p["perimeters"],
        meta=f"track {p['track_width_mm']:g} mm; overlap {p['overlap']:g}",
    )
    names.append("contour_points.txt")
    figures = tmp / "figures"
    figures.mkdir()
    names += placement_files(placement, tmp, figures="figures", map_figure=False)
    if placement.maps:
        maps = [np.asarray(v) for _, v in sorted(placement.maps.items())]
        content = (placement.T_base_part, placement.scores, placement.how, *maps)
        pictures.draw(
            "placement_map", figures / "placement_map.png", lambda t: placement_figure(placement, t), *content
        )
        names.append("figures/placement_map.png")
    layer_content = [x for layer in layers for x in _layer_content(layer)]
    pictures.draw(
        "toolpath",
        figures / "toolpath.png",
        lambda t: overview_figure(layers, path, t, title=job.name),
        job.name,
        *_path_content(path),
        *layer_content,
    )
    q = np.asarray(posted["q"])
    title = f"{job.name}: joint angles, branch {posted['branch']}"
    pictures.draw(
        "joints",
        figures / "joints.png",
        lambda t: joints_figure(q, robot, t, title=title),
        q,
        title,
        *_robot_content(robot),
    )
    names += ["figures/toolpath.png", "figures/joints.png"]
    if any(t.mass_kg > 0 for t in tools.values()):
        compensated = job["placement"]["compensate_deflection"]
        loads = [(k, t.h, t.tcp, t.mass_kg, t.com_mm) for k, t in sorted(tools.items())]
        pictures.draw(
            "sag",
            figures / "sag.png",
            lambda t: sag_figure(robot, q, placed, tools, compensated, t, title=job.name),
            q,
            compensated,
            job.name,
            *[x for row in loads for x in row],
            *_path_content(placed),
            *_robot_content(robot),
        )
        names.append("figures/sag.png")
    if "bead_curve" in bead:
        figure = (bead["bead_curve"], bead["bead_worst"], bead["bead_worst_before"], bead["bead_edge_mm"])
        pictures.draw(
            "bead",
            figures / "bead.png",
            lambda t: bead_figure(*figure, bead["screw_response_s"], t, title=job.name),
            job.name,
            *figure[1:],
            bead["screw_response_s"],
            *(np.asarray(v) for v in bead["bead_curve"].values()),
        )
        names.append("figures/bead.png")
    if "compensation" in placed.meta:
        flat = robot_frame_stage(path, placement)
        title = f"{job.name}: surface compensation"
        pictures.draw(
            "compensation",
            figures / "compensation.png",
            lambda t: compensation_figure(flat, placed, t, title=title),
            title,
            *_path_content(flat),
            *_path_content(placed),
        )
        names.append("figures/compensation.png")
    kind = previews
    if kind != "none":
        (figures / "layers").mkdir()
        for layer in layers:
            f = f"figures/layers/layer_{layer.index:04d}.{kind}"
            mine = path.layer == layer.index
            pictures.draw(
                f"layer_{kind}_{layer.index}",
                tmp / f,
                lambda t, layer=layer: layer_figure(layer, path, t),
                *_layer_content(layer),
                path.points[mine],
                path.kind[mine],
            )
            names.append(f)
    if job["outputs"]["track_width_check"] and job["model"]["block_mm"] is not None:
        names += _track_width_check(tmp, path, placement, robot)
    if plan is not None:
        names += write_plan_graph(plan, tmp, "figures/plan.png", title=job.name)
    (tmp / "job.resolved.toml").write_text(resolved_text(job), encoding="utf-8")
    names.append("job.resolved.toml")
    # the NACHI files in execution order: the main program, then its chunks (numbered after it)
    programs = sorted(
        (f for f in (tmp / "programs").iterdir() if f.suffix[1:].isdigit()), key=lambda f: int(f.suffix[1:])
    )
    moves = move_lines(programs, placed.points)
    g = tmp / "programs" / "extruder.gcode"
    gcode = gcode_lines(g, _arrivals(placed, job, robot)) if g.exists() else []
    names += _cell_views(tmp, job, mesh, placed, placement, posted, robot, cell, surface, pictures, moves.pane(), gcode)
    pictures.finish()  # the report holds the pictures
    listed = sorted([*names, "report.html", LOG])
    settings = [(s, k, "not set" if x is None else toml_value(x), auto) for s, k, x, auto in effective_values(job)]
    write_report(
        tmp / "report.html",
        job,
        mesh,
        layers,
        path,
        placement,
        posted,
        listed,
        cell,
        tools,
        settings,
        pictures.font,
        placed=placed,
        moves=moves,
    )
    names.append("report.html")
    return names


def placed_part(mesh, placement, kind: str):
    """The part placed in the robot frame, for the pictures; None for ink work (it draws on a surface)."""
    if kind == "ink":
        return None
    part = mesh.copy()
    part.apply_transform(placement.T_base_part)
    return part


def _arrivals(placed: Toolpath, job: Job, robot) -> list[np.ndarray]:
    """Per deposit segment of the robot-frame path, the seconds from its extruder's enable edge at which
    the robot reaches each of its points: the prime dwell, then the motion model (postproc.bead)."""
    motion = build(MotionSettings, job.values)
    limits = MotionLimits.of(robot)
    zone = float(limits.blend_zone(np.array([motion.work_zone_mm]))[0])
    runs = [(max(a, 1), b) for kind, a, b in placed.segments() if kind == DEPOSIT and b > max(a, 1)]
    return [motion.prime_s + t for t in arrival_times(placed.points, placed.speed, runs, zone, limits)]


def _cell_views(
    tmp: Path, job: Job, mesh, placed, placement, posted, robot, cell, surface, pictures, pane: list, gcode: list
) -> list[str]:
    """The cell in 3D: figures/cell.png (the report's picture), viewer.html (its program pane: moves,
    gcode, pipeline.report.program_pane) and cell.glb, from one scene."""
    kind = job["process"]["kind"]
    part = placed_part(mesh, placement, kind)
    surface = surface() if "compensation" in placed.meta else None
    status = "PASSED" if posted["ok"] else "FAILED"
    scene = cell_scene(
        f"{job.name}: {status}",
        cell,
        robot,
        np.asarray(posted["q"]),
        main_tool(cell, job["process"]),
        part,
        placed,
        surface,
    )
    content = _scene_content(scene)
    note = f"robot frame, mm; {len(placed):,} path points, {kind} work."
    pictures.draw("cell", tmp / "figures" / "cell.png", lambda t: cell_figure(scene, t), *content)
    pictures.draw(
        "viewer",
        tmp / "viewer.html",
        lambda t: write_viewer(scene, t, note=note, pane=pane, gcode=gcode),
        note,
        *content,
        pane,
        gcode,
    )
    (tmp / "cell.glb").write_bytes(cell_glb(scene))
    return ["figures/cell.png", "viewer.html", "cell.glb"]


def _track_width_check(tmp: Path, path, placement, robot) -> list[str]:
    """Paper I Fig 7.7 for the job's own block path at its placement: CSV, picture, summary line."""
    tracks = raster_tracks(path)
    # the planned spacing of each gap: the tracks' own spacing (evened out over each layer), no joint error
    planned = track_widths(robot, placement.T_base_part, np.zeros(6), path, tracks)
    nominal = float(np.median(planned)) if len(planned) else 0.0
    widths = [track_widths(robot, placement.T_base_part, g, path, tracks) for g in PAPER_ERROR_GROUPS]
    rows = ["gap," + ",".join(f"group_{k + 1}_mm" for k in range(3))]
    rows += [f"{i + 1}," + ",".join(f"{w[i]:.6f}" for w in widths) for i in range(len(widths[0]))]
    (tmp / "track_widths.csv").write_text("\n".join(rows) + "\n", encoding="ascii")
    inside = [float(np.mean(np.abs(w - planned) <= 0.1 * planned)) for w in widths]
    trackwidth_figure(
        widths,
        nominal,
        tmp / "figures" / "track_widths.png",
        "track spacing with Paper I's joint-error groups: "
        + ", ".join(f"{100 * f:.0f}%" for f in inside)
        + f" within {nominal:g} mm +-10%",
    )
    return ["track_widths.csv", "figures/track_widths.png"]
