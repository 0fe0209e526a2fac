"""Issue 13's case classes, each with its own small input under tests/data/bad/: a clear one-line
refusal with the right exit code, no traceback, no false PASS, no file lost or written outside."""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import TINY, cli, copy_sample

from pipeline.cache import file_digest
from pipeline.job import load_job
from pipeline.outputs import atomic_dir, folder_lock
from pipeline.run import run_job
from robot.exceptions import InputError, PlanningError
from slicing import parts, sequence
from slicing.bead import void_density
from slicing.npz import write_npz
from slicing.parametric import block_toolpath
from slicing.parts import load_model

ROOT = Path(__file__).resolve().parents[1]
BAD = ROOT / "tests" / "data" / "bad"
SAMPLES = ROOT / "samples"


def refused(capsys, code: int, text: str, *args) -> str:
    """Assert one clear line on stderr (warnings aside) with `text`, exit `code`, no internal error; returns stderr."""
    got, _, err = cli(capsys, *args)
    assert got == code, err
    assert text.lower() in err.lower(), err
    lines = [ln for ln in err.strip().splitlines() if ": warning: " not in ln]
    assert len(lines) == 1 and "internal error" not in err and "Traceback" not in err
    return err


def tiny_job(tmp_path: Path, extra: str = "", name: str = "tiny") -> Path:
    job = tmp_path / name
    job.mkdir()
    (job / "job.toml").write_text(TINY + extra, encoding="utf-8")
    return job


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# ---- the verifier fails closed ------------------------------------------------------------------

PROGRAMS = {
    "ok": (0, "PASSED"),
    "lowercase-movex": (4, "upper case"),
    "five-values": (4, "has 5 values"),
    "work-frame": (5, "work frame"),
    "cr-only": (4, "bare CR"),
    "empty": (4, "no END"),
    "garbage": (4, "not a NACHI instruction"),
    "end-only": (5, "no motion"),
    "speed-zero": (4, "S=0 must be above 0"),
    "speed-negative": (4, "S=-10.0 must be above 0"),
    "accuracy-9": (4, "A=9 outside 1..8"),
    "tool-9999": (4, "H=9999 is not a tool of the cell"),
    "unknown-instruction": (4, "'SPLASH O11' is not a NACHI instruction"),
    "flow-control": (5, "not simulated"),
    "missing-end": (4, "no END"),
    "self-callp": (4, "no main program reaches"),
    "nan": (4, "plain decimal numbers"),
    "inf": (4, "plain decimal numbers"),
    "huge-exponent": (4, "plain decimal numbers"),
    "truncated-line": (4, "not a MOVEX of the form"),
    "output-99999": (4, "O99999 outside"),
    "delay-1e12": (4, "DELAY 1e12"),
    "unreachable": (4, "out of reach"),
    "missing-chunk": (4, "calls program 2, which was not given"),
    "comment-glued-to-end": (4, "no END"),
    "wrist-singular": (4, "wrist singularity"),
    "shoulder-singular": (4, "shoulder singularity"),
    "wrist-crossed-by-joint-move": (4, "wrist singularity"),
    "multitask": (5, "a multitask program started beside this one"),
    "setm-spacing": (4, "is not of the form SETM O<port>,<0|1>"),
}


@pytest.mark.parametrize("case", sorted(PROGRAMS))
def test_verify_fails_closed(case, capsys):
    code, text = PROGRAMS[case]
    files = sorted((BAD / "programs" / case).iterdir())
    got, out, err = cli(capsys, "verify", *files)
    assert got == code, out + err
    assert text in out, out
    assert "Traceback" not in err and "internal error" not in err
    if code:
        assert "PASSED" not in out


def test_singularities_can_be_allowed_as_warnings(capsys):
    files = sorted((BAD / "programs" / "wrist-singular").iterdir())
    got, out, _ = cli(capsys, "verify", "--allow-singularities", *files)
    assert got == 0 and "wrist singularity" in out and "warning" in out


def test_verify_through_the_installed_entry_point_exit_codes():
    def run(case):
        return subprocess.run(
            [sys.executable, "-m", "pipeline.cli", "verify", *sorted((BAD / "programs" / case).iterdir())],
            capture_output=True,
            text=True,
        )

    assert [run(c).returncode for c in ("ok", "nan", "work-frame")] == [0, 4, 5]


# ---- measured inputs are checked before use -----------------------------------------------------


@pytest.mark.parametrize(
    "name, text",
    [
        ("scan-truncated.ply", "truncated"),
        ("scan-truncated.pcd", "truncated"),
        ("probe-last-value-cut.csv", "from the surface its neighbours give"),
        ("probe-short-row.csv", "expected three"),
    ],
)
def test_measurement_files_refused(name, text, capsys, tmp_path):
    refused(capsys, 2, text, "surface", BAD / name, "-o", tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_scan_whose_points_leave_too_few_on_one_surface(capsys, tmp_path):
    # found by the fuzz suite: the spline fit raised a ValueError once outlier rejection left < 16 points
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 100, (20, 2))
    z = np.where(np.arange(20) < 10, 0.0, 500.0) + rng.normal(0, 0.01, 20)
    np.savetxt(tmp_path / "scan.xyz", np.column_stack([xy, z]))
    refused(capsys, 2, "scan surface", "surface", tmp_path / "scan.xyz", "-o", tmp_path / "s")


def test_probe_cut_in_a_job_is_refused_and_leaves_out_alone(capsys, tmp_path):
    job = copy_sample("boeing-board", tmp_path)
    shutil.copy(BAD / "probe-last-value-cut.csv", job / "probe.csv")
    err = refused(capsys, 2, "point 36", "run", job)
    assert "mistyped or cut" in err and not (job / "out").exists()


def test_scan_truncated_in_a_job_is_refused(capsys, tmp_path):
    job = tiny_job(tmp_path, '[measurement]\nscan = "scan.ply"\n')
    shutil.copy(BAD / "scan-truncated.ply", job / "scan.ply")
    refused(capsys, 2, "truncated", "run", job)


@pytest.fixture(scope="module")
def stereo_pair():
    seat = SAMPLES / "bearing-seat"
    return (
        cv2.imread(str(seat / "left.png"), cv2.IMREAD_GRAYSCALE),
        cv2.imread(str(seat / "right.png"), cv2.IMREAD_GRAYSCALE),
        seat / "stereo.json",
        seat / "markers.csv",
    )


def test_stereo_location_accepts_the_sample(stereo_pair, capsys):
    left, right, calib, layout = stereo_pair
    code, out, err = cli(
        capsys, "locate", SAMPLES / "bearing-seat" / "left.png", SAMPLES / "bearing-seat" / "right.png", calib, layout
    )
    assert code == 0, err


@pytest.mark.parametrize(
    "fault, text",
    [
        ("half-size right", "the calibration is for"),
        ("same image twice", "locate"),
        ("swapped", "locate"),
        ("zero baseline", "baseline"),
        ("mirrored layout", "from where the fitted part frame puts it"),
    ],
)
def test_stereo_location_fails_closed(fault, text, stereo_pair, capsys, tmp_path):
    left, right, calib, layout = stereo_pair
    lf, rf = tmp_path / "l.png", tmp_path / "r.png"
    if fault == "half-size right":
        right = cv2.resize(right, (right.shape[1] // 2, right.shape[0] // 2))
    elif fault == "same image twice":
        right = left
    elif fault == "swapped":
        left, right = right, left
    elif fault == "zero baseline":
        calib = BAD / "stereo-zero-baseline.json"
    elif fault == "mirrored layout":
        layout = BAD / "markers-mirrored.csv"
    cv2.imwrite(str(lf), left)
    cv2.imwrite(str(rf), right)
    err = refused(capsys, 3, text, "locate", lf, rf, calib, layout)
    assert "T_base_part" not in err


def test_stereo_files_that_used_to_crash(stereo_pair, capsys):
    _, _, calib, layout = stereo_pair
    seat = SAMPLES / "bearing-seat"
    refused(
        capsys, 2, "not a text file", "locate", seat / "left.png", seat / "right.png", calib, BAD / "markers-binary.csv"
    )
    code, _, err = cli(capsys, "locate", seat / "left.png", seat / "right.png", BAD / "stereo-null-rms.json", layout)
    assert code == 0, err


# ---- models, fonts, tomls and toolpaths ---------------------------------------------------------


@pytest.mark.parametrize(
    "name, text",
    [
        ("nan-vertex.stl", "not finite"),
        ("face-index-zero.obj", "face index 0"),
        ("huge-1e9mm.stl", "larger than any cell"),
    ],
)
def test_damaged_models_refused(name, text, capsys, tmp_path):
    refused(capsys, 2, text, "slice", BAD / name, "-o", tmp_path / "s")
    refused(capsys, 2, text, "plan", BAD / name, "-o", tmp_path / "p")


def test_plan_of_touching_boxes_is_refused_at_once(capsys, tmp_path):
    # it used to run for hours: 160 slab subparts, an exponential order search; the seam is split now, and
    # the plan's subpart limit refuses it at once
    refused(capsys, 3, "subparts (limit", "plan", BAD / "two-boxes-sharing-an-edge.stl", "-o", tmp_path / "p")


def test_plan_search_is_bounded(monkeypatch):

    seat = load_model(SAMPLES / "bearing-seat" / "bearing_seat.step")
    monkeypatch.setattr(sequence, "MAX_SUBPARTS", 2)
    with pytest.raises(PlanningError, match="subparts \\(limit 2\\)"):
        sequence.build_plan(seat)
    monkeypatch.setattr(sequence, "MAX_SUBPARTS", 40)
    monkeypatch.setattr(sequence, "MAX_PLAN_STATES", 3)
    with pytest.raises(PlanningError, match="passed 3 states"):
        sequence.build_plan(seat)


@pytest.mark.parametrize(
    "extra, text",
    [
        ("[post]\nchunk_steps = 5\n", "chunk_steps = 5: expected a value in 10..100000"),
        ("[post]\nprime_s = 1e12\n", "prime_s"),
        ("[post]\nextruder_output = 99999\n", "extruder_output"),
        ("[post]\ntool_number = -1\n", "tool_number"),
        ("[process2]\n", "unknown section"),
        ("[limits]\nmax_layers = 1\n", "limit 1"),
        ('[robot]\nmodel = "../../etc/passwd"\n', "leaves the job folder"),
        ('[robot]\nmodel = "nachi"\n', "no such file"),
    ],
)
def test_job_values_refused(extra, text, capsys, tmp_path):
    job = tiny_job(tmp_path, extra)
    refused(capsys, 2, text, "run", job)
    assert not (job / "out").exists() and not [p for p in job.iterdir() if "robohm-tmp" in p.name]


@pytest.mark.parametrize(
    "edit, text",
    [
        (("layer_height_mm = 0.5", "layer_height_mm = 1e-6"), "layer_height_mm"),
        (("[placement]\ntransform = [0, -1600, 735, 0, 0, 0]", "[placement]\nstep_mm = 0.01"), "step_mm"),
        (("layer_height_mm = 0.5", "layer_height_mm = 0.5\nclearance_mm = 1e9"), "clearance_mm"),
        (('name = "tiny"', 'name = "a\\nM104 S999 T0"'), "no newline or control character"),
        (("[model]\nblock_mm = [10, 10, 1]", '[model]\ntext = "Hi"\nfont = "../font.ttf"'), "leaves the job folder"),
        (("[model]\nblock_mm = [10, 10, 1]", '[model]\ntext = "Hi"\nheight_mm = 1e6'), "height_mm"),
    ],
)
def test_job_edits_refused(edit, text, capsys, tmp_path):
    job = tiny_job(tmp_path)
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace(*edit))
    assert edit[1] in toml.read_text()
    refused(capsys, 2, text, "run", job)


def test_files_refused_in_a_job(capsys, tmp_path):
    job = tiny_job(tmp_path, '[robot]\nmodel = "robot.toml"\n')
    for name, text in (
        ("robot-prefix-traversal.toml", "program_prefix"),
        ("robot-prefix-long.toml", "program_prefix"),
        ("deep.toml", "nested too deeply"),
    ):
        shutil.copy(BAD / name, job / "robot.toml")
        refused(capsys, 2, text, "run", job)
    shutil.copy(BAD / "deep.toml", job / "job.toml")
    refused(capsys, 2, "nested too deeply", "run", job)
    assert not (tmp_path / "x").exists() and not (job / "out").exists()


def test_truncated_font_and_nan_toolpath(capsys, tmp_path):
    refused(capsys, 2, "cannot read the font", "slice", "Hi", "--font", BAD / "truncated.ttf", "-o", tmp_path / "s")
    job = tiny_job(tmp_path)
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("block_mm = [10, 10, 1]", 'text = "Hi"\nfont = "truncated.ttf"'))
    shutil.copy(BAD / "truncated.ttf", job)
    refused(capsys, 2, "cannot read the font", "run", job)
    refused(capsys, 2, "not finite", "post", BAD / "toolpath-nan.json", "-o", tmp_path / "p")


@pytest.mark.parametrize(
    "args, text",
    [
        (["slice", "Hi", "--layer", "1e-5"], "--layer = 1e-05: expected a value in 0.01..100 mm"),
        (["slice", "Hi", "--track", "1e-9"], "track"),
        (["slice", "Hi", "--clearance", "1e9"], "clearance"),
        (["slice", "Hi", "--perimeters", "100000"], "perimeters"),
        (["screw", "--diameter", "1e9"], "diameter"),
        (["post", BAD / "toolpath-nan.json", "--chunk-steps", "5"], "not finite"),
    ],
)
def test_cli_values_refused(args, text, capsys, tmp_path):
    flag = "--gcode" if args[0] == "screw" else "-o"
    refused(capsys, 2, text, *args, flag, tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_place_step_zero(capsys, tmp_path):
    job = tiny_job(tmp_path)
    refused(capsys, 2, "grid step", "place", job, "--step", "0", "-o", tmp_path / "o")


# ---- never lose a file, never write outside ------------------------------------------------------


def test_output_folder_holding_foreign_files_is_refused(capsys, tmp_path):
    out = tmp_path / "probe"
    out.mkdir()
    shutil.copy(SAMPLES / "boeing-board" / "probe.csv", out / "probe.csv")
    refused(capsys, 2, "not written by robohm", "surface", out / "probe.csv", "-o", out)
    assert (out / "probe.csv").is_file()
    # a folder robohm wrote is replaced; a file added to it since is never deleted
    assert cli(capsys, "surface", out / "probe.csv", "-o", tmp_path / "s")[0] == 0
    (tmp_path / "s" / "notes.txt").write_text("mine")
    refused(capsys, 2, "notes.txt", "surface", out / "probe.csv", "-o", tmp_path / "s")
    assert (tmp_path / "s" / "notes.txt").read_text() == "mine"


def test_symlinked_cache_and_out_are_refused(capsys, tmp_path):
    job = tiny_job(tmp_path)
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "model-keep.npz").write_text("not robohm's")
    (job / ".robohm-cache").symlink_to(other)
    refused(capsys, 2, "symbolic link", "run", job)
    assert snapshot(other) == {"model-keep.npz": b"not robohm's"}
    (job / ".robohm-cache").unlink()
    (job / "out").symlink_to(other)
    refused(capsys, 2, "symbolic link", "run", job)
    assert snapshot(other) == {"model-keep.npz": b"not robohm's"}


def test_same_folder_twice_and_readonly_place(capsys, tmp_path):
    job = tiny_job(tmp_path)
    refused(capsys, 2, "given twice", "run", job, f"{job}/")
    refused(capsys, 2, "/proc", "slice", "Hi", "-o", "/proc/robohm-out")


def _forge(program: str) -> str:
    """A program with its first move's y changed (the header comments left alone)."""
    head, sep, body = program.partition("\r\nMOVE")
    return head + sep + body.replace("-1600.", "-9600.", 1)


def _forge_entry(post: Path) -> None:
    """Edit a posted cache entry (its members as np.load reads them) so that its first program is forged."""
    with np.load(post) as z:
        members = {k: z[k] for k in z.files}
    names = json.loads(str(members["record"]))["files"]
    k = next(k for k, n in enumerate(names) if n.startswith("SC300F"))
    text = members[f"file_{k}"].tobytes().decode("ascii")
    members[f"file_{k}"] = np.frombuffer(_forge(text).encode("ascii"), dtype=np.uint8)
    write_npz(post, **members)


def test_tampered_cache_and_out_are_not_trusted(capsys, tmp_path):
    job = tiny_job(tmp_path)
    assert cli(capsys, "run", job)[0] == 0
    out, cache = job / "out", job / ".robohm-cache"
    assert "<td>SC300F-01-A.001</td>" in (out / "report.html").read_text()  # the report names what it ships
    # a truncated program in out/: the run is not "up to date", it rewrites out/
    prog = next((out / "programs").glob("SC300F-01-A.*"))
    good = prog.read_bytes()
    prog.write_bytes(good[: len(good) // 2])
    code, text, _ = cli(capsys, "run", job)
    assert code == 0 and "up to date" not in text and prog.read_bytes() == good
    # an edited cache entry (digest no longer matching) is recomputed, not shipped
    post = next(cache.glob("post-*.npz"))
    _forge_entry(post)
    (out / "report.html").unlink()
    assert cli(capsys, "run", job)[0] == 0
    assert prog.read_bytes() == good and "post: computed" in (out / "robohm.log").read_text()
    # an edit that also forges the digest still never reaches out/: the shipped bytes are verified
    post = next(cache.glob("post-*.npz"))
    _forge_entry(post)
    Path(str(post) + ".sha256").write_text(file_digest(post) + "\n")
    (out / "report.html").unlink()
    before = snapshot(out)
    refused(capsys, 4, "failed verification", "run", job)
    assert snapshot(out) == before


def test_leftovers_of_killed_runs_are_removed_and_columns_keep_their_order(capsys, tmp_path):
    job = tiny_job(tmp_path)
    toml = job / "job.toml"
    toml.write_text(
        toml.read_text().replace(
            "transform = [0, -1600, 735, 0, 0, 0]",
            "region = [-100, 100, -1700, -1500, 900, 1100]\nstep_mm = 100\nangles_deg = [0, 90]",
        )
    )
    stale = job / ".out.robohm-tmp-killed"
    stale.mkdir()
    (stale / "half.txt").write_text("x")
    assert cli(capsys, "run", job)[0] == 0
    assert not stale.exists()
    header = (job / "out" / "placement_candidates.csv").read_text().splitlines()[0]
    (job / "out" / "report.html").unlink()
    assert cli(capsys, "run", job)[0] == 0  # the placement now comes from the cache
    assert (job / "out" / "placement_candidates.csv").read_text().splitlines()[0] == header
    assert header.startswith("x,y,z,angle_deg,score")


def test_a_second_run_of_one_folder_is_refused_while_the_first_works(tmp_path):
    job = tiny_job(tmp_path)

    with folder_lock(job):
        r = run_job(job)
    assert r.code == 2 and "another robohm command" in r.message


def test_ctrl_c_mid_run_is_interrupted_exit_130_and_out_unchanged(tmp_path):
    job = copy_sample("fpm-large", tmp_path)
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("[placement]\n", "[placement]\ntransform = [0, -1600, 735, 0, 0, 0]\n"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipeline.cli", "run", str(job), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((job / ".robohm-cache").glob("toolpath-*.npz")):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not (job / "out").exists()
    assert not [p for p in job.iterdir() if "robohm-tmp" in p.name]


@pytest.mark.parametrize("after_s", [0.3, 0.8])
def test_ctrl_c_while_the_libraries_load_is_not_lost(tmp_path, after_s):
    # trimesh imports its optional parts inside `except BaseException`: a Ctrl-C there used to be
    # swallowed and the run went on to write its programs
    job = tiny_job(tmp_path)
    exe = Path(sys.executable).with_name("robohm")
    proc = subprocess.Popen(
        [str(exe), "run", str(job), "--quiet", "--no-cache"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err and not (job / "out").exists()


def test_fail_closed_sample_refuses_what_it_shows(tmp_path):
    sample = tmp_path / "fail-closed"
    shutil.copytree(SAMPLES / "fail-closed", sample)
    exe = Path(sys.executable).with_name("robohm")
    r = subprocess.run(["make", "-C", str(sample), f"ROBOHM={exe}"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("as expected") == 7, r.stdout
    # the part in the plate: the failure report draws the failing step and says what changes it
    report = (sample / "into-the-plate" / "out.failed" / "report.html").read_text()
    assert "<h2>The problem</h2>" in report and "data:image/png;base64," in report
    assert "collides with table" in report and "change: [placement] region" in report


# ---- process physics: settings the bead, the screw or its cutter cannot honour --------------------

EXTRUDED = """[job]
name = "block"
[model]
block_mm = [100, 100, 20]
[process]
layer_height_mm = 10
track_width_mm = 20
speed_mm_s = {speed}
overlap = {overlap}
[placement]
transform = [0, -1600, 735, 0, 0, 0]
[post]
screw_machining = true
screw_tool_diameter_mm = {cutter}
"""


@pytest.mark.parametrize(
    "values, code, text",
    [
        ({"overlap": -0.1}, 2, "[process] overlap = -0.1: expected a value in 0..0.9"),
        ({"overlap": 0.95}, 2, "[process] overlap = 0.95: expected a value in 0..0.9"),
        ({"cutter": 12.0}, 2, "narrower than the 12 mm cutter"),
        ({"speed": 150.0}, 3, "screw cannot deliver"),
    ],
)
def test_process_limits_are_one_clear_line(capsys, tmp_path, values, code, text):
    job = tmp_path / "block"
    job.mkdir()
    settings = {"speed": 20.0, "overlap": 0.3, "cutter": 6.0, **values}
    (job / "job.toml").write_text(EXTRUDED.format(**settings), encoding="utf-8")
    err = refused(capsys, code, text, "run", job)
    if values.get("cutter"):
        assert "screw_tool_diameter_mm" in err
    if values.get("speed"):
        assert "max_rpm" in err and "speed_mm_s" in err
    assert not (job / "out").exists()


def test_moved_extruder_key_names_its_new_place(capsys, tmp_path):
    job = tiny_job(tmp_path, "[post]\nhead_pressure_mpa = 20\n")
    refused(capsys, 2, "[post] head_pressure_mpa has moved: write it as [extruder] head_pressure_mpa", "run", job)


def test_overlap_auto_leaves_no_voids(capsys, tmp_path):
    job = tiny_job(tmp_path, "")
    text = (job / "job.toml").read_text().replace("track_width_mm = 2.0", 'track_width_mm = 2.0\noverlap = "auto"')
    (job / "job.toml").write_text(text)
    p = load_job(job)["process"]
    assert abs(p["overlap"] - (1 - np.pi / 4)) < 1e-6 and p["overlap_auto"]
    assert abs(void_density(1.0, 0.25, gap=2.0 * (1 - p["overlap"]) - 2.0)) < 1e-5


# ---- models in the wrong unit, typed names, init's inputs ---------------------------------------


def test_a_model_in_inches_is_refused_with_the_unit_that_fits(capsys, tmp_path):
    """A 60 mm part written in inches: every command that reads it names units = "inch" and the size."""
    part = BAD / "part-60mm-in-inches.stl"
    for args in (("slice", part, "-o", tmp_path / "s"), ("plan", part, "-o", tmp_path / "p")):
        err = refused(capsys, 2, 'units = "inch" makes it 60 x 60 x 40 mm', *args)
        assert "thinner than two layers" in err
    job = tmp_path / "job"
    refused(capsys, 2, 'units = "inch"', "init", job, "--model", part)
    assert not job.exists()  # nothing half-written
    job.mkdir()
    shutil.copy(part, job / "part.stl")
    (job / "job.toml").write_text('[model]\nfile = "part.stl"\n', encoding="utf-8")
    refused(capsys, 2, 'units = "inch"', "run", job)
    code, _, err = cli(capsys, "slice", part, "--units", "inch", "-o", tmp_path / "s")
    assert code == 0, err


def test_a_typed_model_name_is_no_such_file(capsys, tmp_path):
    """One letter too many: a name with a folder or a near-model suffix is a missing file, not a text."""
    for name in ("parts/part.stll", "part.stll", "part.STP"):
        refused(capsys, 2, "no such file", "slice", name, "-o", tmp_path / "s")
    refused(capsys, 2, "no such file", "plan", "parts/part.stll", "-o", tmp_path / "p")
    assert not (tmp_path / "s").exists()
    code, out, _ = cli(capsys, "slice", "part.stll", "--text", "-o", tmp_path / "s", "--quiet")
    assert code == 0 and out.startswith("part.stll: ")
    code, out, _ = cli(capsys, "slice", "Hello, world.", "-o", tmp_path / "t", "--quiet")
    assert code == 0  # cannot be a file name: a text


def test_init_checks_the_model_and_the_folder(capsys, tmp_path):
    noise = tmp_path / "noise.stl"
    noise.write_bytes(np.random.default_rng(3).bytes(3000))
    refused(capsys, 2, "noise.stl", "init", tmp_path / "a", "--model", noise)
    refused(capsys, 2, "unsupported model format", "init", tmp_path / "b", "--model", ROOT / "README.md")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "link").symlink_to(elsewhere)
    refused(capsys, 2, "symbolic link", "init", tmp_path / "link", "--text", "HI")
    assert not any(elsewhere.iterdir())


def test_messages_quote_control_characters_escaped(capsys, tmp_path):
    """A carriage return inside a quoted input shows as \\r: the message stays one line."""
    code, _, err = cli(capsys, "init", tmp_path / "job", "--model", "part\r.stl")
    assert code == 2 and "\r" not in err and "part\\r.stl: no such file" in err and len(err.splitlines()) == 1


def test_locate_without_markers_cannot_locate(capsys, tmp_path):
    """Images of the right size with no marker in them: the part cannot be located (exit 3, not 2)."""
    seat = SAMPLES / "bearing-seat"
    size = json.loads((seat / "stereo.json").read_text(encoding="utf-8"))["image_size"]
    for side in ("left", "right"):
        cv2.imwrite(str(tmp_path / f"{side}.png"), np.full((size[1], size[0]), 128, np.uint8))
    err = refused(
        capsys,
        3,
        "need at least 3",
        "locate",
        tmp_path / "left.png",
        tmp_path / "right.png",
        seat / "stereo.json",
        seat / "markers.csv",
    )
    assert "markers [] seen" in err


def test_set_values_with_control_characters_or_typos_name_the_key(capsys, tmp_path):
    job = tiny_job(tmp_path)
    for value, text in (
        ('model.text="AB\nCD"', "--set model.text: the value holds a control character"),
        ('model.text="AB', "--set model.text: '\"AB' is not a TOML value"),
        ("process.angles_deg=" + "[" * 500 + "]" * 500, "--set process.angles_deg: the value is nested too deeply"),
    ):
        refused(capsys, 2, text, "run", job, "--set", value)
    assert not (job / "out").exists()


def test_x_ref_must_turn_the_tool(capsys, tmp_path):
    job = tiny_job(tmp_path)
    refused(capsys, 2, "[placement] x_ref = [0.0, 0.0, 0.0]", "run", job, "--set", "placement.x_ref=[0,0,0]")
    refused(capsys, 2, "lies along the tool axis at every point", "run", job, "--set", "placement.x_ref=[0,0,1]")


def test_negative_margin_is_refused(capsys, tmp_path):
    path = tmp_path / "t.npz"
    block_toolpath().to_npz(path)
    code, _, err = cli(
        capsys, "compensate", path, SAMPLES / "boeing-board" / "probe.csv", "-o", tmp_path / "c", "--margin", "-10"
    )
    assert code == 2 and "'-10' is negative" in err and not (tmp_path / "c").exists()


def test_damaged_toolpath_files_are_one_line_naming_the_file(capsys, tmp_path):
    """tests/data/bad's damaged toolpaths (make_bad.real_files): in post and in verify --toolpath, one line
    naming the file, no warning and no advice to load pickled data."""
    for name, text in (
        ("toolpath-1e308.npz", "toolpath-1e308.npz: toolpath points: point 3 is at [1e+308"),
        ("toolpath-cut.npz", "toolpath-cut.npz: not a readable .npz file"),
        ("toolpath-objects.npz", "toolpath-objects.npz: holds an array of Python objects"),
        ("toolpath-column.npz", "toolpath-column.npz: array 'points' has shape"),
    ):
        at = ("--at", "0", "-1600", "900", "0", "0", "0")
        err = refused(capsys, 2, text, "post", BAD / name, *at, "-o", tmp_path / "p")
        assert "warning" not in err and "allow_pickle" not in err
        refused(capsys, 2, text, "verify", BAD / "programs" / "ok" / "SC300F-01-A.001", "--toolpath", BAD / name)
    assert not (tmp_path / "p").exists()


def test_an_image_librarys_complaint_is_part_of_the_one_line(capsys, tmp_path):
    seat = SAMPLES / "bearing-seat"
    data = bytearray((seat / "left.png").read_bytes())
    data[100] ^= 0xFF  # a damaged scanline filter byte: libpng complains on stderr, from C
    (tmp_path / "left.png").write_bytes(bytes(data))
    err = refused(
        capsys,
        2,
        "left.png: cannot read the image (libpng error",
        "locate",
        tmp_path / "left.png",
        seat / "right.png",
        seat / "stereo.json",
        seat / "markers.csv",
    )
    assert err.count("libpng") == 1


def test_an_unreadable_step_names_the_file_and_opencascades_reason(capfd, tmp_path):
    """A STEP cut short: one line naming the file and what OpenCASCADE says (not a temporary file), and
    nothing OpenCASCADE prints on its own reaches the terminal (capfd: the process's file descriptors)."""
    cut = tmp_path / "cut.step"
    cut.write_bytes((SAMPLES / "bearing-seat" / "bearing_seat.step").read_bytes()[:3000])
    code, out, err = cli(capfd, "slice", cut, "-o", tmp_path / "s")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"{cut}: cannot read the STEP file (" in err and "unexpected end of file" in err
    assert ".glb" not in err and "\x1b" not in err


def test_a_full_disk_names_the_output_folder(tmp_path):
    """A write that fails for want of space names no file: the error names the folder being written, and
    nothing of it is left."""
    target = tmp_path / "out"
    with pytest.raises(InputError, match=f"{target}: cannot write the outputs \\(No space left on device\\)"):
        with atomic_dir(target) as tmp:
            (tmp / "a.txt").write_text("partly")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert not target.exists() and list(tmp_path.iterdir()) == []


def test_a_step_conversion_that_crashes_or_hangs_is_an_error_not_the_end(monkeypatch, tmp_path):
    """OpenCASCADE runs in a child process: its crash (here an abort) or a hang past the bound is one
    InputError naming the file; robohm itself goes on."""
    step = SAMPLES / "bearing-seat" / "bearing_seat.step"
    monkeypatch.setattr(parts, "_STEP_TO_GLB", "import os; os.abort()")
    with pytest.raises(InputError, match=r"bearing_seat.step: cannot read the STEP file \(.*stopped on signal 6"):
        load_model(step)
    monkeypatch.setattr(parts, "_STEP_TO_GLB", "import time; time.sleep(30)")
    monkeypatch.setattr(parts, "STEP_TIMEOUT_S", 1.0)
    with pytest.raises(InputError, match="did not read the STEP file within 1 s"):
        load_model(step)


@pytest.mark.parametrize(
    "args, code, text",
    [
        (["surface", "scan-closed-box-in-metres.xyz", "--units", "m"], 2, "not one surface z(x, y)"),
        (["surface", "scan-exact-probe-surface.xyz"], 0, ""),
        (["slice", "ring-touching-itself.stl"], 0, ""),
        (["identify-stiffness", "stiffness-unknown-column.csv"], 2, "unknown column temp"),
    ],
)
def test_issue_31s_real_file_cases(capsys, tmp_path, args, code, text):
    """tests/data/bad's real-file cases (make_bad.real_files): each refused in one line naming the file, or,
    where the issue found a false refusal or a crash, processed."""
    command, name, *rest = args
    if code:
        refused(capsys, code, text, command, BAD / name, *rest, "-o", tmp_path / "o")
        assert not (tmp_path / "o").exists()
        return
    got, out, err = cli(capsys, command, BAD / name, *rest, "-o", tmp_path / "o")
    assert got == 0, err
    if command == "slice":
        assert "touches itself" in out
