"""The robohm CLI: ik/fk through the installed entry point, bad input as one line and exit 2."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.cli.dispatch import guarded
from robot.exceptions import InputError
from robot.kinematics import fk
from robot.poses import pose_vector
from slicing.parametric import block_toolpath
from vision.surface import SurfaceWarning


def run(*args):
    """robohm in a fresh process, through its `python -m` entry."""
    return subprocess.run([sys.executable, "-m", "pipeline.cli", *args], capture_output=True, text=True)


def test_version_and_help():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("robohm ")
    r = run("--help")
    assert r.returncode == 0 and "ik" in r.stdout and "fk" in r.stdout


def test_fk_prints_nachi_pose(nachi, capsys):
    q = [-90, 70, -20, 0, -50, 90]
    assert main(["fk", "--joints", *map(str, q)]) == 0
    out = capsys.readouterr().out
    want = pose_vector(fk(nachi, q))[0]
    printed = [float(v) for v in out.split("= (")[1].split(")")[0].split(",")]
    assert np.allclose(printed, want, atol=1e-3)


def test_ik_lists_branches_that_reproduce_the_pose(nachi, capsys):
    pose = [0, -1600, 1000, 0, 0, 180]
    assert main(["ik", "--pose", *map(str, pose)]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if "/" in line and "│" in line]
    assert rows
    for line in rows:
        cells = [c.strip() for c in line.split("│")[1:-1]]
        q = np.array([float(c) for c in cells[2:8]])
        assert np.allclose(pose_vector(fk(nachi, q))[0][:3], pose[:3], atol=1e-2)


@pytest.mark.parametrize(
    "args, text",
    [
        (["ik", "--pose", "0", "0", "x", "0", "0", "0"], "'x' is not a number"),
        (["ik", "--pose", "0", "0", "0"], "expected 6 arguments"),
        (["fk", "--robot", "nachi_sc999", "--joints", "0", "0", "0", "0", "0", "0"], "unknown robot 'nachi_sc999'"),
        (["fk", "--joints", "0", "0", "0", "0", "0", "nan"], "not a finite number"),
    ],
)
def test_bad_input_one_line_exit_2(args, text, robohm):
    r = robohm(*args)
    assert r.returncode == 2
    assert text in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr


def test_unreachable_pose_exit_3(robohm):
    r = robohm("ik", "--pose", "9000", "0", "0", "0", "0", "0")
    assert r.returncode == 3 and "out of reach" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_post_and_verify_a_motion_list(tmp_path, robohm):
    """robohm post --controller csv writes a verified motion list; robohm verify reads it back (PASSED,
    exit 0) and refuses a copy cut short (FAILED, exit 4)."""
    path = block_toolpath()
    path.to_json(tmp_path / "block.json")
    r = robohm(
        "post",
        str(tmp_path / "block.json"),
        "--at",
        "0",
        "-1500",
        "1000",
        "0",
        "0",
        "0",
        "-o",
        str(tmp_path / "out"),
        "--controller",
        "csv",
    )
    assert r.returncode == 0, r.stderr
    assert {"extruder.gcode", "motion.csv", "verification.txt"} <= {p.name for p in (tmp_path / "out").iterdir()}
    r = robohm("verify", str(tmp_path / "out" / "motion.csv"))
    assert r.returncode == 0 and "PASSED" in r.stdout, r.stdout + r.stderr
    text = (tmp_path / "out" / "motion.csv").read_text()
    (tmp_path / "cut.csv").write_text(text[: len(text) // 2])
    r = robohm("verify", str(tmp_path / "cut.csv"))
    assert r.returncode == 4 and "FAILED" in r.stdout, r.stdout + r.stderr


def test_surface_units_option(tmp_path, robohm):
    """`robohm surface --units`: the fail-closed sample's scan in metres is refused as mm (exit 2,
    one line naming the unit that fits, nothing written) and fitted as metres."""
    scan = str(Path(__file__).resolve().parents[1] / "samples" / "fail-closed" / "scan-in-metres.xyz")
    r = robohm("surface", scan, "-o", str(tmp_path / "mm"))
    assert r.returncode == 2 and '"m" (it would span' in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "mm").exists()
    r = robohm("surface", scan, "--units", "m", "-o", str(tmp_path / "m"))
    assert r.returncode == 0 and "z 749" in r.stdout and (tmp_path / "m" / "surface_grid.csv").exists()


def test_a_failure_is_one_line_without_the_libraries_warnings(capsys):
    """numpy's warning on the way to a refusal is dropped; robohm's own warning stays; on success both
    are printed once the command ends."""

    def failing():
        np.array([1e308]) * 10.0  # numpy: overflow encountered in multiply
        warnings.warn("scan surface: 3 of 90 points rejected as outliers", SurfaceWarning, stacklevel=1)
        raise InputError("the refusal")

    assert guarded("x", failing) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["robohm x: warning: scan surface: 3 of 90 points rejected as outliers", "robohm x: the refusal"]

    def working():
        np.array([1e308]) * 10.0
        return 0

    assert guarded("x", working) == 0
    assert capsys.readouterr().err.strip() == "robohm x: warning: overflow encountered in multiply"
