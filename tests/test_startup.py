"""Start-up follows from the layout: a command loads only what it needs (each in a fresh process,
through the console script's entry), and an up-to-date run answers from its manifest alone."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ran_copy, tiny_job

from pipeline.run import run_job

HEAVY = (
    "numpy",
    "scipy",
    "trimesh",
    "matplotlib",
    "open3d",
    "cascadio",
    "cv2",
    "plotly",
    "fcl",
    "shapely",
    "pipeline.run",
)
SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def loaded(*argv: str) -> tuple[set[str], str]:
    """The HEAVY modules `robohm ARGV...` has loaded (run: a module only named for loading on first use,
    as vision.open3d_lazy names open3d, is not) when it finishes, and its stdout."""
    code = (
        f"import sys\nsys.argv = ['robohm', *{list(argv)!r}]\nfrom pipeline.cli import entry\n"
        "try:\n    code = entry.main()\nexcept SystemExit as exc:\n    code = exc.code\n"
        "ran = [m for m, v in sys.modules.items() if v is not None and type(v).__name__ != '_LazyModule']\n"
        f"print('loaded:', ','.join(m for m in {HEAVY!r} if m in ran))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    last = r.stdout.strip().splitlines()[-1]
    assert last.startswith("loaded:"), r.stdout + r.stderr
    return {m for m in last.split(":", 1)[1].strip().split(",") if m}, r.stdout


@pytest.mark.parametrize(
    "argv, allowed",
    [
        (("--help",), set()),
        (("--version",), set()),
        (("fk", "--joints", "0", "90", "0", "0", "-90", "0"), {"numpy"}),
        (("slice", "--help"), {"numpy", "scipy", "trimesh", "fcl", "shapely", "matplotlib"}),  # trimesh loads fcl
        (("init", "--help"), {"numpy"}),
        (("verify", "--help"), {"numpy", "scipy", "trimesh", "fcl", "shapely"}),  # the cell's bodies: trimesh
    ],
)
def test_a_command_loads_only_what_it_needs(argv, allowed):
    modules, out = loaded(*argv)
    assert modules <= allowed, (argv, modules - allowed)
    assert out.strip()  # it did print its help, its pose, its version


def test_an_up_to_date_run_answers_from_its_manifest(tmp_path):
    job = tiny_job(tmp_path / "job")
    assert run_job(job).code == 0
    modules, out = loaded("run", str(job))
    assert "up to date" in out and not modules & {"numpy", "trimesh", "matplotlib", "pipeline.run"}
    # an edit of job.toml, an input file, or out/ itself: not up to date, the full run decides
    manifest = json.loads((job / "out" / "manifest.json").read_text())
    assert manifest["quick"]["job_toml"] and manifest["quick"]["code"]
    (job / "out" / "contour_points.txt").write_text("edited")
    modules, out = loaded("run", str(job), "--quiet")
    assert "pipeline.run" in modules and "up to date" not in out
    modules, out = loaded("run", str(job))
    assert "up to date" in out  # the run above rewrote out/
    toml = job / "job.toml"
    toml.write_text(toml.read_text() + "\n# a comment changes the bytes\n")
    modules, _ = loaded("run", str(job), "--quiet")
    assert "pipeline.run" in modules


def test_pictures_come_from_the_cache_when_what_they_show_is_unchanged(tmp_path, sample_run):
    """An edit that leaves the motion as it was (the program number) redraws no picture of it (the viewer,
    whose program pane names the program files, is redrawn), and the copies hold the bytes a fresh
    drawing gives (a run of the same edited job that reuses nothing)."""
    job = ran_copy(sample_run("zigzag-laser"), tmp_path)
    toml = job / "job.toml"
    toml.write_text(toml.read_text().replace("program_number = 10", "program_number = 12"))
    assert run_job(job).code == 0
    log = (job / "out" / "robohm.log").read_text()
    reused = re.search(r"pictures reused from the cache \(unchanged inputs\): (.*)", log).group(1).split(", ")
    assert {"toolpath", "joints", "cell"} <= set(reused) and "viewer" not in reused
    assert '"SC300F-01-A.012",' in (job / "out" / "viewer.html").read_text()  # the pane's lines
    fresh = ran_copy(job, tmp_path / "fresh")
    shutil.rmtree(fresh / "out")
    assert run_job(fresh, use_cache=False).code == 0
    for name in ("figures/toolpath.png", "figures/joints.png", "figures/cell.png", "viewer.html", "report.html"):
        assert (job / "out" / name).read_bytes() == (fresh / "out" / name).read_bytes(), name


def test_a_run_and_a_step_model_load_neither_open3d_nor_opencascade(tmp_path):
    """A job with no scan and no dense part never loads open3d (170 MB resident), and a STEP model is
    converted by OpenCASCADE in a child process: cascadio (120 MB) is not loaded in robohm's own."""
    job = tiny_job(tmp_path / "job")
    modules, out = loaded("run", str(job), "--quiet")
    assert "pipeline.run" in modules and not modules & {"open3d", "cascadio"}, modules
    step = SAMPLES / "bearing-seat" / "bearing_seat.step"
    modules, out = loaded("slice", str(step), "-o", str(tmp_path / "sliced"), "--layer", "5", "--quiet")
    assert (tmp_path / "sliced").is_dir() and "trimesh" in modules and not modules & {"open3d", "cascadio"}, out
