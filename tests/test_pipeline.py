"""`robohm run` end to end: the samples, the cache, atomic output, malformed jobs, batches."""

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import cli, copy_sample, ran_copy, tiny_job
from dask.distributed import LocalCluster
from scipy.spatial import cKDTree

from pipeline import run as run_module
from pipeline.job import reference_markdown
from pipeline.run import run_job
from postproc.nachi_parse import FRAMES, parse_program, scan_moves
from robot.poses import pose_matrix
from slicing.toolpath import load_toolpath
from vision.surface import fit_probe_surface, read_points
from vision.synthetic import marker_patches, render, stereo_rig

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


def fixed_copy(name, tmp_path, transform="[0, -1600, 735, 0, 0, 0]"):
    """A sample with a fixed placement instead of the search (for tests about other stages)."""
    job = copy_sample(name, tmp_path)
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("[placement]\n", f"[placement]\ntransform = {transform}\n"))
    return job


def test_zigzag_laser_sample(sample_run):
    out = sample_run("zigzag-laser") / "out"
    progs = sorted((out / "programs").glob("SC300F-01-A.*"))
    assert [p.name for p in progs] == ["SC300F-01-A.010"]
    placement = __import__("json").loads((out / "placement.json").read_text())
    assert "search" in placement["how"] and placement["scores"]["margin_deg"] > 0
    assert (out / "figures" / "placement_map.png").is_file() and (out / "placement_candidates.csv").is_file()
    widths = np.loadtxt(out / "track_widths.csv", delimiter=",", skiprows=1)[:, 1:]
    assert widths.shape[1] == 3 and np.all(np.abs(widths - 1.4) < 0.14)  # Paper I Fig 7.7: within +-10%
    prog = parse_program(progs[0])
    on = [i for i in prog.instructions if i.kind == "set_output" and i.value == 1]
    assert on and all(i.port == 13 for i in on)  # the laser output, not the extruder's
    assert not (out / "programs" / "extruder.gcode").exists()
    html = (out / "report.html").read_text()
    assert "PASSED" in html and "data:image/png;base64," in html


def test_fpm_large_sample(sample_run):
    job = sample_run("fpm-large")
    out = job / "out" / "programs"
    names = sorted(p.name for p in out.iterdir())
    assert "extruder.gcode" in names and "screw_machining.gcode" in names
    main = parse_program(out / "SC300F-01-A.100")
    calls = [i.target for i in main.instructions if i.kind == "call"]
    assert calls == list(range(101, 101 + len(calls))) and len(calls) >= 2
    enables = sum(
        1
        for n in names
        if n.startswith("SC300F")
        for i in parse_program(out / n).instructions
        if i.kind == "set_output" and i.port == 11 and i.value == 1
    )
    waits = sum(1 for line in (out / "extruder.gcode").read_text().splitlines() if line.startswith("M226 P11 S1"))
    assert enables == waits > 0
    # the 227 kg extruder's sag is reported, not compensated (compensate_deflection defaults to false)
    log = (job / "out" / "robohm.log").read_text()
    assert re.search(r"the tool's weight sags it up to [4-7]\.\d\d mm, RMS \d\.\d\d \(not compensated\)", log)


def test_fpm_large_compensated_sample_lands_the_loaded_arm_on_the_plan(sample_run):
    """The sample with compensate_deflection: the programmed targets lie above the plan by the sag
    (up to ~5.6 mm, never below it), the header says so, verification re-simulates the loaded arm
    and finds it on the plan, and the report shows the sag figure. Its uncompensated twin reports
    the sag it leaves."""
    out = sample_run("fpm-large-compensated") / "out"
    text = (out / "robohm.log").read_text()
    m = re.search(r"loaded TCP within (\d+\.\d+) mm, RMS [\d.]+ of the plan .* sag it up to (\d+\.\d+) mm", text)
    assert m and float(m.group(1)) <= 0.1 and 4.0 < float(m.group(2)) < 8.0, text
    chunk = (out / "programs" / "SC300F-01-A.101").read_text()
    assert "PRE-COMPENSATED" in chunk
    moves = scan_moves(chunk, "SC300F-01-A.101")
    cartesian = np.array([FRAMES[f] != "joint" for f in moves.frame])
    targets = moves.values[cartesian, :3]
    plan = load_toolpath(out / "toolpath_robot.npz").points
    gap = cKDTree(plan).query(targets)[0]
    assert 2.0 < np.median(gap) < 8.0
    assert "figures/sag.png" in json.loads((out / "manifest.json").read_text())["files"]
    assert "Sag under the tool" in (out / "report.html").read_text()


def test_second_run_does_no_work_and_one_setting_reruns_what_follows(tmp_path):
    job = fixed_copy("zigzag-laser", tmp_path)
    first = run_job(job)
    assert first.code == 0 and set(first.computed) == {"model", "layers", "toolpath", "placement", "place", "post"}
    report = (job / "out" / "report.html").stat().st_mtime_ns
    again = run_job(job)
    assert again.up_to_date and again.computed == []
    assert (job / "out" / "report.html").stat().st_mtime_ns == report
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("program_number = 10", "program_number = 11"))
    third = run_job(job)
    assert third.computed == ["post"] and set(third.reused) == {"model", "layers", "toolpath", "placement", "place"}
    assert (job / "out" / "programs" / "SC300F-01-A.011").is_file()
    toml.write_text(toml.read_text().replace("speed_mm_s = 5", "speed_mm_s = 6"))
    fourth = run_job(job)
    assert fourth.computed == ["toolpath", "placement", "place", "post"] and set(fourth.reused) == {"model", "layers"}
    toml.write_text(
        toml.read_text().replace("transform = [0, -1600, 735, 0, 0, 0]", "transform = [0, -1500, 735, 0, 0, 0]")
    )
    fifth = run_job(job)
    assert fifth.computed == ["placement", "place", "post"]


def test_programs_are_verified_as_written_unless_they_are_the_bytes_just_verified(tmp_path, monkeypatch):
    """The programs in out/ are the verified bytes: a run that verified them in this process checks the
    written files' SHA-256 against those texts; programs posted from the cache, or bytes that differ from
    what was verified, are verified again as they are on disk."""
    job = tiny_job(tmp_path / "tiny")
    assert run_job(job).code == 0
    log = (job / "out" / "robohm.log").read_text()
    assert "the bytes this run verified" in log and "verifying the programs as written" not in log
    (job / "out" / "manifest.json").unlink()  # not up to date: the post stage comes from the cache
    again = run_job(job)
    assert again.code == 0 and "post" in again.reused
    assert "verifying the programs as written" in (job / "out" / "robohm.log").read_text()
    real = run_module._write_programs
    seen = []

    def tampered(tmp, posted):  # one written program gains a comment line: other bytes than were verified
        names = real(tmp, posted)
        f = tmp / names[0]
        f.write_bytes(f.read_bytes().replace(b"\r\nEND\r\n", b"\r\n' changed\r\nEND\r\n"))
        seen.append(f.name)
        return names

    monkeypatch.setattr(run_module, "_write_programs", tampered)
    third = run_job(job, use_cache=False)
    assert third.code == 0 and seen
    assert "verifying the programs as written" in (job / "out" / "robohm.log").read_text()
    assert b"' changed" in (job / "out" / "programs" / seen[0]).read_bytes()


@pytest.mark.parametrize("name", ["zigzag-laser", "bearing-seat"])
def test_outputs_are_byte_identical(tmp_path, sample_run, name):
    """The same job, in two folders, one run reusing nothing: the same bytes (keys included), but for
    the log's times (its lines without their timestamps and times are the same too)."""
    a, b = sample_run(name), copy_sample(name, tmp_path / "b")
    assert run_job(b, use_cache=False).code == 0
    files = sorted(p.relative_to(a / "out") for p in (a / "out").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b / "out") for p in (b / "out").rglob("*") if p.is_file())
    for f in files:
        if f.name != "robohm.log":
            assert (a / "out" / f).read_bytes() == (b / "out" / f).read_bytes(), f

    def untimed(job):  # the log without its timestamps, stage times and reused/computed words
        text = (job / "out" / "robohm.log").read_text()
        text = re.sub(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ ", "", text, flags=re.M)
        text = re.sub(r"^pictures reused from the cache.*\n", "", text, flags=re.M)  # what the cache held
        return re.sub(r"(computed in \d+\.\d\d s|reused from the cache|: \d+\.\d\d s)", "", text)

    assert untimed(a) == untimed(b)
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ robohm ", (a / "out" / "robohm.log").read_text())


def test_killed_run_leaves_previous_output_intact(tmp_path, sample_run):
    job = ran_copy(sample_run("fpm-large"), tmp_path)
    before = {p: p.read_bytes() for p in (job / "out").rglob("*") if p.is_file()}
    old_paths = set((job / ".robohm-cache").glob("toolpath-*"))
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("speed_mm_s = 20", "speed_mm_s = 19"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipeline.cli", "run", str(job), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # mid-way: the new toolpath is cached, placement and post still to come
        if set((job / ".robohm-cache").glob("toolpath-*.npz")) - old_paths:
            break
        assert proc.poll() is None, "the run ended before it could be killed"
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    after = {p: p.read_bytes() for p in (job / "out").rglob("*") if p.is_file()}
    assert after == before
    # and the next run completes, reusing the stages the killed run had finished
    r = run_job(job)
    assert r.code == 0 and "toolpath" in r.reused


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace("[process]", "[process]\nlayer_hieght_mm = 0.1"), "unknown key [process] layer_hieght_mm"),
        (
            lambda s: s.replace("track_width_mm = 2.0", 'track_width_mm = "wide"'),
            "[process] track_width_mm = 'wide': expected a number",
        ),
        (lambda s: s.replace("block_mm = [10, 10, 1]", 'file = "../../etc/passwd.stl"'), "leaves the job folder"),
        (lambda s: s.replace("block_mm = [10, 10, 1]", 'file = "/etc/part.stl"'), "not an absolute path"),
        (lambda s: s.replace("block_mm = [10, 10, 1]", 'file = "missing.stl"'), "missing.stl': no such file"),
        (lambda s: s.replace("overlap = 0.3", "overlap = 1.5"), "[process] overlap = 1.5: expected a value in 0..0.9"),
        (lambda s: s + "\n[extras]\nx = 1\n", "unknown section [extras]"),
        (lambda s: s.replace("region = [-500, 500, -1800, -1200, 800, 1400]", "region = [0, 1]"), "expected 6 numbers"),
        (
            lambda s: s.replace(
                "region = [-500, 500, -1800, -1200, 800, 1400]", "region = [500, -500, -1800, -1200, 800, 1400]"
            ),
            "with min <= max",
        ),
    ],
)
def test_malformed_job_one_line_exit_2(tmp_path, capsys, edit, message):
    job = copy_sample("zigzag-laser", tmp_path)  # bad input is refused before any stage runs
    toml = job / "job.toml"
    toml.write_text(edit(toml.read_text()))
    code, _, err = cli(capsys, "run", job, "--quiet")
    assert code == 2, err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (job / "out").exists()


def test_a_job_beyond_its_memory_stops_in_a_stage_exit_2_and_writes_nothing(tmp_path):
    """Memory exhausted is robohm's stop, not the kernel's kill: a run past [limits] max_memory_gb (here
    below what robohm's libraries alone take) ends within moments with exit 2, one line naming the stage
    at work and the limit, and no out/; the same job without the limit runs."""
    job = tiny_job(tmp_path / "tiny")
    toml = job / "job.toml"
    plain = toml.read_text()
    toml.write_text(plain + "\n[limits]\nmax_memory_gb = 0.1\n")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pipeline.cli", "run", str(job)], capture_output=True, text=True)
    assert r.returncode == 2 and time.perf_counter() - t0 < 60, r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if not ln.startswith("robohm: ")]  # the progress lines aside
    assert "the job needs more memory than this machine has ([limits] max_memory_gb = 0.1; it used" in line
    assert "it stopped in " in line and not (job / "out").exists()
    toml.write_text(plain)
    assert run_job(job).code == 0


def test_unreachable_placement_exit_3(tmp_path, capsys):
    """Off the build plate, out of reach when placed freely, and a search region with no reachable
    placement: each a planning failure (exit 3) in one line, with its reason."""
    job = fixed_copy("zigzag-laser", tmp_path, transform="[0, -5000, 735, 0, 0, 0]")
    code, _, err = cli(capsys, "run", job, "--quiet")
    assert code == 3 and "off the build plate" in err
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("[placement]\n", '[placement]\non = "free"\n'))
    code, _, err = cli(capsys, "run", job, "--quiet")
    assert code == 3 and "out of the robot's reach" in err
    job = copy_sample("zigzag-laser", tmp_path / "search")
    toml = job / "job.toml"
    toml.write_text(
        toml.read_text().replace(
            "region = [-500, 500, -1800, -1200, 800, 1400]", 'region = [0, 0, -4000, -4000, 900, 900]\non = "free"'
        )
    )
    code, _, err = cli(capsys, "run", job, "--quiet")
    assert code == 3 and "no placement in the region" in err and len(err.strip().splitlines()) == 1
    # a failed run shows every problem in out.failed/ and writes no out/
    failed = job / "out.failed"
    assert not (job / "out").exists() and "no placement in the region" in (failed / "problems.txt").read_text()
    assert "planning failed" in (failed / "report.html").read_text()


def test_parallel_batch(tmp_path, capsys):
    jobs = [tiny_job(tmp_path / "a"), tiny_job(tmp_path / "b")]
    code, out, err = cli(capsys, "run", *jobs, "--jobs", "2", "--quiet")
    assert code == 0, err
    assert out.count("verification PASSED") == 2 and all((j / "out" / "report.html").is_file() for j in jobs)


def test_dask_executor_runs_jobs_and_refuses_without_a_scheduler(tmp_path, capsys):
    code, _, err = cli(capsys, "run", tiny_job(tmp_path / "x"), "--executor", "dask")
    assert code == 2 and "--scheduler" in err
    jobs = [tiny_job(tmp_path / "a"), tiny_job(tmp_path / "b")]
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        code, out, err = cli(capsys, "run", *jobs, "--executor", "dask", "--scheduler", address, "--quiet")
    assert code == 0, err
    assert out.count("verification PASSED") == 2 and all((j / "out" / "report.html").is_file() for j in jobs)


def test_machine_job_writes_cnc_gcode(tmp_path):
    job = fixed_copy("zigzag-laser", tmp_path)
    toml = job / "job.toml"
    toml.write_text(
        toml.read_text().replace('kind = "deposit"', 'kind = "machine"').replace('tool = "laser"', 'tool = "spindle"')
    )
    assert run_job(job).code == 0
    g = (job / "out" / "programs" / "machining.gcode").read_text()
    assert "M3" in g and g.count("G1 ") > 100


def test_job_reference_page_is_current():
    assert (ROOT / "docs" / "job-reference.md").read_text() == reference_markdown() + "\n"


def test_boeing_board_sample(sample_run):
    job = sample_run("boeing-board")
    out = job / "out"
    placed = __import__("slicing.toolpath", fromlist=["load_toolpath"]).load_toolpath(out / "toolpath_robot.npz")
    c = placed.meta["compensation"]
    assert 10.0 < c["min_mm"] < c["max_mm"] < 25.0  # the board rises 737.5 .. 758.7 mm under the text
    # the pen follows the probed surface: every ink point sits on it (plus the text's depth offset of 0)

    s = fit_probe_surface(read_points(job / "probe.csv"))
    ink = placed.kind == 3
    assert np.allclose(placed.points[ink, 2], s.height(placed.points[ink, 0], placed.points[ink, 1]), atol=1e-6)
    assert (out / "figures" / "compensation.png").is_file()
    assert "Surface compensation" in (out / "report.html").read_text()


def test_job_located_by_stereo_markers(tmp_path):

    job = copy_sample("zigzag-laser", tmp_path)
    layout = {1: (-150.0, -100.0, 0.0), 2: (150.0, -100.0, 0.0), 3: (150.0, 100.0, 60.0), 4: (-150.0, 100.0, 30.0)}
    T_true = pose_matrix([20, -1480, 735, 15, 0, 0])[0]  # on the build plate of paper_cell
    calib, T1, T2 = stereo_rig(centre=(0.0, -1500.0, 795.0))
    patches = marker_patches({k: np.asarray(v) for k, v in layout.items()}, T_true)
    cv2.imwrite(str(job / "left.png"), render(calib.K1, T1, calib.image_size, patches, seed=1))
    cv2.imwrite(str(job / "right.png"), render(calib.K2, T2, calib.image_size, patches, seed=2))
    calib.to_json(job / "stereo.json")
    (job / "markers.csv").write_text("id,x,y,z\n" + "".join(f"{k},{x},{y},{z}\n" for k, (x, y, z) in layout.items()))
    toml = job / "job.toml"
    toml.write_text(
        toml.read_text() + '\n[measurement]\nstereo_left = "left.png"\nstereo_right = "right.png"\n'
        'stereo_calibration = "stereo.json"\nmarker_layout = "markers.csv"\n'
    )
    r = run_job(job)
    assert r.code == 0, r.message
    placement = __import__("json").loads((job / "out" / "placement.json").read_text())
    assert "stereo markers" in placement["how"]
    assert np.abs(np.asarray(placement["T_base_part"]) - T_true).max() < 0.5


def test_bearing_seat_sample(tmp_path):
    job = copy_sample("bearing-seat", tmp_path)
    subprocess.run([sys.executable, str(job / "make_inputs.py")], check=True, capture_output=True)
    for f in ("bearing_seat.step", "left.png", "right.png"):  # the committed inputs are what the script makes
        if f.endswith(".step"):
            assert (job / f).read_bytes() == (SAMPLES / "bearing-seat" / f).read_bytes()
    r = run_job(job)
    assert r.code == 0, r.message
    out = job / "out"
    plan = __import__("json").loads((out / "plan.json").read_text())
    assert len(plan["subparts"]) == 3 and plan["switches"] == 3
    assert any(abs(s["direction"][2]) < 0.5 for s in plan["subparts"])  # the boss grows sideways
    placement = __import__("json").loads((out / "placement.json").read_text())
    assert "stereo markers" in placement["how"]

    true = pose_matrix([30.0, -1450.0, 935.0, 90.0, 0.0, 0.0])[0]
    assert np.abs(np.asarray(placement["T_base_part"])[:3, 3] - true[:3, 3]).max() < 1.0
    prog = [parse_program(p) for p in sorted((out / "programs").glob("SC300F-01-A.*"))]
    ports = {i.port for p in prog for i in p.instructions if i.kind == "set_output" and i.value == 1}
    assert ports == {13, 14}  # the laser for deposition, the spindle for machining
    assert "Build plan" in (out / "report.html").read_text()
