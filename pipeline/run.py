"""`robohm run JOB_DIR`: stages in order, cached, written atomically to JOB_DIR/out/.

Exit codes: 0 ok, 2 bad input, 3 planning failure (unreachable, no feasible plan),
4 verification failure. A failed or interrupted run leaves the previous out/ as it was.
"""

from __future__ import annotations

import json
import re
import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import cache
from pathlib import Path
from typing import Callable

import numpy as np
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)

from pipeline import __version__
from pipeline.cache import Cache, file_digest, stage_key
from pipeline.celltools import main_tool
from pipeline.digests import text_digest
from pipeline.inputs import read_cell, read_part, read_stereo, read_surface
from pipeline.job import Job, load_job
from pipeline.memory import out_of_memory, watched
from pipeline.outputs import atomic_dir, folder_lock, remove_written
from pipeline.report.cautions import problem_fix
from pipeline.report.page import write_failure_report
from pipeline.report.scene import blamed, cell_scene, overhang_figure, problem_figure
from pipeline.report.viewer import write_viewer
from pipeline.ship import Pictures, placed_part, write_outputs
from pipeline.stages import (
    cell_verify_settings,
    clear_stage,
    compensate_stage,
    layers_stage,
    model_stage,
    multiaxis_toolpath_stage,
    part_pieces,
    part_size_check,
    placement_check,
    placement_from_dict,
    placement_stage,
    placement_to_dict,
    plan_stage,
    post_stage,
    robot_frame_stage,
    toolpath_stage,
)
from pipeline.uptodate import LOG, MANIFEST, quick_record
from pipeline.verifyjob import verify_shipped
from robot.exceptions import InputError, NotVerifiedError, PlanningError, RobohmError, VerificationError
from robot.heap import release_free_memory
from robot.model import load_robot
from robot.placement import MAX_ACCEPT_CHECKS
from slicing.buildability import check_planar, fill_notes, steep_faces

#: Standard gravity, m/s^2 (a tool's mass as the load the placement's deflection term carries).
GRAVITY = 9.80665
CACHE_DIR = ".robohm-cache"
#: File names the post stage may write under out/programs (NACHI programs and G-code).
PROGRAM_FILE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,23}-A\.\d{3,4}|[a-z_]+\.gcode")


@dataclass
class RunResult:
    """What a run did: exit code, message, files written, stages reused/recomputed."""

    job: str
    code: int
    message: str
    files: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    computed: list[str] = field(default_factory=list)
    up_to_date: bool = False


def _relative(job: Job, section: dict) -> dict:
    """A section's values with paths made relative to the job folder (contents are hashed apart)."""
    root = job.folder.resolve()
    out = {}
    for k, v in section.items():
        if isinstance(v, Path) or (isinstance(v, str) and Path(v).is_absolute() and Path(v).exists()):
            p = Path(v).resolve()
            out[k] = p.relative_to(root).as_posix() if p.is_relative_to(root) else p.name
        else:
            out[k] = v
    return out


def _keys(job: Job, cell) -> tuple[dict[str, str], list[Path]]:
    """Each stage's cache key, and every input file the keys hash (for the manifest's quick record)."""
    m = job["model"]
    files = [m["file"]] if m["file"] is not None else []
    font = m["font"].split("#")[0]
    if m["text"] is not None and Path(font).is_file():
        files.append(Path(font))
    robot = job["robot"]["model"]
    robot_files = [Path(robot)] if Path(robot).is_file() else []
    robot_files += list(cell.files)  # the cell (its tools' TCPs, table, fixtures) shapes placement and programs
    k = {}
    k["model"] = stage_key("model", None, _relative(job, m), files)
    k["layers"] = stage_key("layers", k["model"], [job["process"]["layer_height_mm"], job["limits"]])
    k["toolpath"] = stage_key("toolpath", k["layers"], [job["process"], job["limits"]])
    meas = job["measurement"]
    meas_files = [
        meas[f] for f in ("stereo_left", "stereo_right", "stereo_calibration", "marker_layout") if meas[f] is not None
    ]
    k["placement"] = stage_key(
        "placement",
        k["toolpath"],
        {
            "placement": job["placement"],
            "accuracy": job["accuracy"],
            "robot": _relative(job, {"r": robot})["r"],
            "stereo": [meas["marker_dictionary"], meas["max_marker_residual_mm"]],
            "limits": job["limits"],
            "verify": job["verify"],  # the candidates are checked with the verifier's limits and collisions
        },
        robot_files + meas_files,
    )
    surface_files = [meas[f] for f in ("probe_csv", "scan") if meas[f] is not None]
    k["place"] = stage_key(
        "place",
        k["placement"],
        {
            k_: meas[k_]
            for k_ in (
                "surface_margin_mm",
                "tilt_to_normal",
                "max_probe_deviation_mm",
                "probe_outliers",
                "max_scan_outlier_fraction",
                "units",
            )
        },
        surface_files,
    )
    k["post"] = stage_key(
        "post",
        k["place"],
        {
            "post": job["post"],
            "process": job["process"],
            "verify": job["verify"],
            "extruder": job["extruder"],
            "cnc": job["cnc"],
            "robot": _relative(job, {"r": robot})["r"],
            "name": job.name,
        },
        robot_files,
    )
    k["outputs"] = stage_key(
        "outputs", k["post"], {"outputs": job["outputs"], "description": job["job"]["description"]}
    )
    return k, [*files, *robot_files, *meas_files, *surface_files]


def run_job(
    folder: str | Path,
    console: Console | None = None,
    use_cache: bool = True,
    verbose: bool = False,
    overrides: tuple[str, ...] = (),
) -> RunResult:
    """Run one job folder (or its job.toml), with --set overrides SECTION.KEY=VALUE over job.toml;
    never raises a RobohmError (it becomes the result's code and message)."""
    folder = Path(folder)
    try:
        job = load_job(folder, overrides)
        folder = job.folder
        for sub in (CACHE_DIR, "out"):
            if (folder / sub).is_symlink():
                raise InputError(f"{folder / sub}: is a symbolic link; robohm does not write through links (remove it)")
        with folder_lock(folder):  # one run of a folder at a time: its cache and out/ are shared
            try:
                return _run(job, console, use_cache, verbose)
            except (PlanningError, VerificationError, NotVerifiedError) as exc:
                _write_failed(job, exc)
                raise
    except RobohmError as exc:
        fix = problem_fix(str(exc)) if isinstance(exc, VerificationError) else ""  # the verifier names no key
        change = f"; change: {fix}" if fix and "change:" not in str(exc) else ""
        return RunResult(str(folder), exc.exit_code, f"{exc}{change}")
    except OSError as exc:
        return RunResult(str(folder), 2, f"{exc.filename or folder}: {exc.strerror or exc}")


def _write_failed(job: Job, exc: RobohmError) -> None:
    """out.failed/: problems.txt (every problem found, each with its program line) and report.html,
    for a run that planned or verified nothing it may ship; out/ keeps the last good run."""
    problems = [str(p) for p in getattr(exc, "problems", [])] or [str(exc)]
    kind = {3: "planning failed", 4: "verification FAILED", 5: "NOT VERIFIED"}[exc.exit_code]
    with atomic_dir(job.folder / "out.failed", lock=False) as tmp:
        lines = [f"robohm {__version__} job {job.name}: {kind} (exit {exc.exit_code})", str(exc), ""]
        lines += [f"problem {k + 1}: {p}" for k, p in enumerate(problems)]
        (tmp / "problems.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
        try:
            picture = _problem_picture(tmp, job, exc)
        except Exception:  # noqa: BLE001 (a picture that cannot be drawn must not hide the failure it shows)
            picture = None
        write_failure_report(tmp / "report.html", job, kind, str(exc), problems, picture)


def _problem_picture(tmp: Path, job: Job, exc: RobohmError) -> str | None:
    """problem.png and viewer.html in tmp: the cell with the robot at the first problem's step (what
    fails in red) and what it meets, when the verifier found the joints there; its caption, else None."""
    if getattr(exc, "overhang", None) is not None:
        mesh, steep = exc.overhang
        overhang_figure(mesh, steep, tmp / "problem.png", f"{job.name}: faces that would be printed on air, in red")
        return "the part in its frame, the downward faces steeper than [process] max_overhang_deg in red"
    first = next((p for p in getattr(exc, "problems", []) if getattr(p, "q", None) is not None), None)
    if first is None or getattr(exc, "scene", None) is None:
        return None
    cell, robot, tool, part, placed = exc.scene
    scene = cell_scene(f"{job.name}: {first.program} line {first.line}", cell, robot, [first.q], tool, part, placed)
    problem_figure(scene, first.reason, tmp / "problem.png")
    caption = f"{first.program} line {first.line}: {first.reason}"
    note = f"the robot stands where the programs fail: {caption} (red: what fails; pink: what it meets)"
    write_viewer(blamed(scene, first.reason), tmp / "viewer.html", note=note)
    return caption


def _up_to_date(out: Path, key: str) -> list[str] | None:
    """The files of out/ if its manifest has this key and every file still has the digest it lists."""
    try:
        old = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        files = old["files"]
        if old.get("key") != key or not isinstance(files, dict):
            return None
        if all(
            (out / f).is_file() and not (out / f).is_symlink() and file_digest(out / f) == h for f, h in files.items()
        ):
            return sorted(files)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return None


def _run(job: Job, console: Console | None, use_cache: bool, verbose: bool) -> RunResult:
    cell = read_cell(job.values)
    keys, inputs = _keys(job, cell)
    out = job.folder / "out"
    if use_cache and (same := _up_to_date(out, keys["outputs"])) is not None:
        msg = f"{job.name}: up to date (nothing changed since the last run)"
        return RunResult(job.name, 0, msg, files=[str(out / f) for f in [*same, LOG]], up_to_date=True)
    steps = _Steps(Cache(job.folder / CACHE_DIR, enabled=use_cache), keys, console)
    steps.note(f"robohm {__version__} job {job.name}" + (f" --set {' '.join(job.overrides)}" if job.overrides else ""))
    robot = load_robot(job["robot"]["model"])
    max_gb = job["limits"]["max_memory_gb"]
    try:
        with watched(max_gb), steps.bar if steps.bar is not None else nullcontext():
            done = _compute(job, robot, cell, steps)
            with atomic_dir(out, lock=False) as tmp:
                names = _ship(tmp, job, robot, cell, done, steps, keys["outputs"], inputs)
    except MemoryError as exc:  # robohm's stop, not the kernel's kill: say which stage and what the job needs
        raise out_of_memory(steps.current, steps.points, str(exc) or "an allocation failed") from None
    if (job.folder / "out.failed").is_dir():
        remove_written(job.folder / "out.failed")  # a failure report older than this good run
    msg = f"{job.name}: {done.posted['report'].splitlines()[0]}"
    return RunResult(
        job.name, 0, msg, files=[str(out / n) for n in names], reused=steps.cache.hits, computed=steps.cache.misses
    )


#: What each stage does, as its progress line says it.
STAGE_LABELS = {
    "model": "loading the model",
    "layers": "slicing",
    "toolpath": "toolpath",
    "placement": "placement search",
    "place": "placing (and compensating) the path",
    "post": "IK, programs and verification",
}


class _Steps:
    """The run's stages through the cache, with a timestamped log line each (and its time); on a
    terminal a progress line each, counting the work where it can; off one (a log, CI) one line a
    stage with its time, on stderr."""

    def __init__(self, cache: Cache, keys: dict[str, str], console: Console | None):
        self.cache, self.keys = cache, keys
        self.log: list[str] = []
        self.current = "the model stage"  # the work under way (named when memory runs out)
        self.points: int | None = None  # the path's points, once it has them
        self.bar = None
        self.plain = None
        if console is not None:
            err = Console(stderr=True, highlight=False, soft_wrap=True)
            if err.is_terminal:
                columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
                self.bar = Progress(*columns, console=err, transient=True)
            else:
                self.plain = err

    def note(self, text: str) -> None:
        """A log line with the wall-clock time (UTC)."""
        self.log.append(f"{datetime.now(timezone.utc):%Y-%m-%dT%H:%M:%SZ} {text}")

    def say(self, text: str) -> None:
        """A line on stderr off a terminal (nothing on one: the progress bars say it)."""
        if self.plain is not None:
            self.plain.print(f"robohm: {text}", markup=False)

    @contextmanager
    def busy(self, label: str, logged: bool = True, counted: bool = False):
        """A progress line while the work inside runs (with counted, the work counts itself through the
        (done, total) callback this yields); its time goes to the log (if logged) and off a terminal to stderr."""
        task = None if self.bar is None else self.bar.add_task(label, total=None)
        self.current = f"{label!r}"
        seen = [0, 0]

        def tick(k: int, n: int) -> None:
            seen[:] = [k, n]
            if task is not None:
                self.bar.update(task, completed=k, total=n)

        t0 = time.perf_counter()
        yield tick if counted else None
        if task is not None:
            self.bar.update(task, total=max(seen[1], 1), completed=max(seen[1], 1))
        dt = time.perf_counter() - t0
        self.say(f"{label}{f' ({seen[0]} of {seen[1]})' if counted and seen[1] else ''}: {dt:.1f} s")
        if logged:
            self.note(f"{label}: {dt:.2f} s")

    def __call__(self, stage: str, kind: str, compute):
        """The stage's value from the cache, else computed (and stored)."""
        key = self.keys[stage]
        self.current = f"the {stage} stage ({STAGE_LABELS[stage]})"
        value = self.cache.get(stage, key, kind)
        if value is None:
            t0 = time.perf_counter()
            if stage in ("layers", "toolpath"):  # these two show their own count of layers
                value = compute()
            else:
                with self.busy(STAGE_LABELS[stage], logged=False):
                    value = compute()
            self.cache.put(stage, key, kind, value)
            release_free_memory(self.points or 0)  # what the stage freed, given back before the next
            damaged = " (its cache entry did not match its digest)" if stage in self.cache.damaged else ""
            self.note(f"{stage}: computed in {time.perf_counter() - t0:.2f} s ({key}){damaged}")
        else:
            self.note(f"{stage}: reused from the cache ({key})")
            self.say(f"{STAGE_LABELS.get(stage, stage)}: from the cache")
        return value

    def progress(self, label: str):
        """A (done, total) callback that drives a progress bar (on a terminal), or says the count and the
        time when the work is done (off one); None without a console."""
        if self.bar is None and self.plain is None:
            return None
        if self.bar is not None:
            task = self.bar.add_task(label, total=None)
            return lambda k, n: self.bar.update(task, completed=k, total=n)
        t0 = time.perf_counter()

        def tick(k: int, n: int) -> None:
            if n and k >= n:
                self.say(f"{label}: {k} of {n}, {time.perf_counter() - t0:.1f} s")

        return tick


@dataclass
class _Computed:
    """What the stages made: the part, its plan (multi-axis jobs), layers, paths, placement and the posted programs."""

    mesh: object
    plan: object
    layers: list
    path: object
    placement: object
    placed: object
    posted: dict
    verify: object
    notes: list  # buildability warnings, for the report
    surface: Callable[[], object]  # the measured surface (None without one), fitted when first asked
    verified_here: dict  # program name -> SHA-256 of the text this process verified (empty: posted from the cache)


def _compute(job: Job, robot, cell, step: _Steps) -> _Computed:
    """Every stage of the job in order (each from the cache when its key is unchanged), in the cell:
    placed with the job's tool (its TCP and its mass as the load), programmed with each operation's
    tool, verified against the cell and the part."""
    model, process, limits, meas = job["model"], job["process"], job["limits"], job["measurement"]
    surface = cache(lambda: read_surface(meas))  # fitted once: for the place stage and for the viewer
    mesh = step("model", "mesh", lambda: model_stage(model, read_part(model)))
    part_size_check(mesh, process)
    plan, notes = None, []
    if model["multi_axis"]:
        plan, mesh = plan_stage(mesh)  # quick on the parts it serves; not cached (plain arrays only)
        path = step("toolpath", "toolpath", lambda: multiaxis_toolpath_stage(plan, process))
        layers = layers_stage(mesh, process, limits)  # the report's previews of the whole part
    else:
        layers = step("layers", "layers", lambda: layers_stage(mesh, process, limits, step.progress("slicing")))
        try:
            notes = check_planar(
                mesh, layers, process["track_width_mm"], process["max_overhang_deg"], process["allow_overhang"]
            )
        except PlanningError as exc:  # what the failure report draws: the faces that would print on air
            exc.overhang = (mesh, steep_faces(mesh, process["max_overhang_deg"]))
            raise
        step.log += [f"buildability: {n}" for n in notes]
        path = step("toolpath", "toolpath", lambda: toolpath_stage(layers, process, limits, step.progress("toolpath")))
        fill = fill_notes(layers, path)
        notes += fill
        step.log += [f"buildability: {n}" for n in fill]
    path, short = path.without_short_work()
    step.points = len(path)
    notes += short
    step.log += [f"buildability: {n}" for n in short]
    tool = main_tool(cell, process)
    held = robot.with_tool(tool.tcp)

    def choose():
        load = tool.mass_kg * GRAVITY
        check = placement_check(path, robot, cell, job.values, mesh, plan, surface())
        tick, checked = step.progress("placement: the best candidates' motion checked in the cell"), [0]

        def accept(T):  # counted: each check plans and verifies a candidate's motion
            fault = check(T)
            checked[0] += 1
            if tick is not None:
                tick(checked[0], checked[0] if fault is None else MAX_ACCEPT_CHECKS)
            return fault

        return placement_stage(
            path, held, job["placement"], meas, limits, read_stereo(meas), cell, load, job["accuracy"]["metric"], accept
        )

    placement = placement_from_dict(step("placement", "json", lambda: placement_to_dict(choose())))
    pieces, operations = part_pieces(mesh, plan, placement, process["kind"])
    vs = cell_verify_settings(job.values, cell, robot, pieces, operations)

    def place():
        bent = compensate_stage(robot_frame_stage(path, placement), surface(), meas)
        return clear_stage(bent, cell, job.values, pieces, vs.collisions)

    placed = step("place", "toolpath", place)

    verified_here: dict[str, str] = {}

    def post():
        files, report, jp, summary = post_stage(
            placed, robot, job.values, job.name, vs, cell, placement.T_base_part, step.keys["post"], job.folder
        )
        verified_here.update({n: text_digest(t) for n, t in files.items() if not n.endswith(".gcode")})
        extra = {"branch": jp.label, "flags": jp.describe_flags(), "q": np.round(jp.q, 4), "process": summary}
        if report.point_seconds is not None:  # each layer's moves as the motion model runs them
            layers, at = np.unique(placed.layer, return_inverse=True)
            secs = np.bincount(at, weights=report.point_seconds, minlength=len(layers))
            extra["layer_s"] = {str(int(v)): round(float(t), 6) for v, t in zip(layers, secs)}
        return {"files": files, **_report_fields(report), **extra}

    try:
        posted = step("post", "record", post)
    except VerificationError as exc:  # what the failure report draws: the cell, the part, the path
        exc.scene = (cell, robot, main_tool(cell, process), placed_part(mesh, placement, process["kind"]), placed)
        raise
    return _Computed(mesh, plan, layers, path, placement, placed, posted, vs, notes, surface, verified_here)


def _report_fields(report) -> dict:
    """A verification report's figures as stored with the posted programs."""
    return {
        "report": report.summary(),
        "ok": report.ok,
        "duration_s": report.duration_s,
        "programmed_s": report.cycle.programmed_total_s,
        "cycle_parts": "; ".join(p for p in (report.cycle.parts(), report.cycle.changes_text()) if p),
        "margin_deg": report.min_margin_deg,
        "speed_ratio": report.max_speed_ratio,
        "path_error_mm": report.path_error_mm,
        "warnings": report.warnings,
        "clearance_mm": float(report.min_clearance_mm) if np.isfinite(report.min_clearance_mm) else None,
        "clearance_where": report.clearance_where,
        "sag_mm": list(report.sag_mm) if report.sag_mm is not None else None,
        "compensated": report.compensated,
    }


def _ship(tmp: Path, job: Job, robot, cell, done: _Computed, steps: _Steps, key: str, inputs: list[Path]) -> list[str]:
    """Programs, their verification on the written bytes, every other output and the manifest, into tmp; the names.
    The manifest lists every file's digest but the log's (its lines carry the time of the run)."""
    names = _write_programs(tmp, done.posted)
    # what is shipped is what was verified: the exact bytes about to move into out/, read back from disk
    nachi = [tmp / n for n in names if not n.endswith(".gcode")]
    on_disk = {p.name: file_digest(p) for p in nachi}
    if on_disk and on_disk == done.verified_here:
        # the post stage verified these very bytes in this process (same programs, cell, plan and settings)
        steps.note("the programs as written: the bytes this run verified (SHA-256 of each file read back)")
    else:  # from the cache, or bytes that differ from what was verified: verify them as they are on disk
        with steps.busy("verifying the programs as written"):
            report = verify_shipped(
                nachi, robot, done.placed, done.verify, f"{job.name}: the programs written for out/"
            )
        done.posted = {**done.posted, **_report_fields(report)}
    done.posted["warnings"] = [*done.notes, *done.posted["warnings"]]
    steps.log += [f"  {line}" for line in done.posted["report"].splitlines()]
    with (
        steps.busy("writing the outputs: pictures, viewer and report", counted=True) as tick,
        Pictures(steps.cache, tick) as pictures,
    ):
        names = write_outputs(
            tmp,
            job,
            done.mesh,
            done.layers,
            done.path,
            done.placed,
            done.placement,
            done.posted,
            robot,
            done.plan,
            names,
            cell,
            done.surface,
            pictures,
        )
    if pictures.reused:
        steps.note(f"pictures reused from the cache (unchanged inputs): {', '.join(pictures.reused)}")
    steps.note("done")
    (tmp / LOG).write_text("\n".join(steps.log) + "\n", encoding="utf-8")
    names = sorted([*names, LOG])
    digests = {n: file_digest(tmp / n) for n in names if n != LOG}
    manifest = {"key": key, "files": digests, "log": LOG, "robohm": __version__, "job": job.name}
    manifest["quick"] = quick_record(job.folder, job.overrides, inputs)
    (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True), encoding="utf-8")
    return names


def _write_programs(tmp: Path, posted: dict) -> list[str]:
    """The post stage's files under tmp/programs (ASCII, bytes as generated); their names relative to tmp."""
    programs = tmp / "programs"
    programs.mkdir()
    names = []
    for name, text in posted["files"].items():
        if not PROGRAM_FILE.fullmatch(name):
            raise InputError(f"refusing to write a program file named {name!r}")
        (programs / name).write_bytes(text.encode("ascii"))
        names.append(f"programs/{name}")
    return names
