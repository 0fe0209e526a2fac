"""`robohm slice` end to end: the files it writes, bad input, and atomic output."""

import subprocess
import sys

import numpy as np

from slicing.raster import read_contour_points
from slicing.toolpath import INK, load_toolpath


def test_slice_text_writes_everything(tmp_path, robohm):
    out = tmp_path / "out"
    r = robohm(
        "slice",
        "BOE\n激光",
        "--font",
        "noto-sans-cjk-sc",
        "--height",
        "30",
        "--depth",
        "0.5",
        "--layer",
        "0.5",
        "--kind",
        "ink",
        "--track",
        "1.5",
        "--preview",
        "svg",
        "-o",
        str(out),
        "--quiet",
        "--csv",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    for name in (
        "toolpath.npz",
        "toolpath.json",
        "toolpath.csv",
        "contour_points.txt",
        "layers.json",
        "overview.png",
        "model.stl",
        "layers/layer_0000.svg",
    ):
        assert (out / name).is_file(), name
    path = load_toolpath(out / "toolpath.npz")
    assert (path.kind == INK).any()
    for other in ("toolpath.json", "toolpath.csv"):  # the three formats hold the same path (to 1e-6 mm)
        q = load_toolpath(out / other)
        assert np.abs(q.points - path.points).max() <= 1e-6 and (q.kind == path.kind).all()
        assert (q.layer == path.layer).all() and np.allclose(q.speed, path.speed, atol=1e-3)
    layers = read_contour_points(out / "contour_points.txt")
    assert len(layers) == 1 and len(layers[0][3]) > 50
    # every contour segment is a track of the path: ink moves cover the same length, plus links
    seg_len = np.linalg.norm(layers[0][3][:, 1] - layers[0][3][:, 0], axis=1).sum()
    ink = path.length_by_kind()["ink"]
    assert seg_len <= ink + 1e-3 and ink < 1.5 * seg_len


def test_slice_is_byte_identical(tmp_path, robohm):
    """The same slice twice, in this process and in a fresh one (its own hash seed, no caches): the same bytes."""
    args = ("slice", "Hi", "--layer", "1", "--quiet", "--csv", "-o")
    outs = [tmp_path / "a", tmp_path / "b"]
    assert robohm(*args, outs[0]).returncode == 0
    fresh = subprocess.run([sys.executable, "-m", "pipeline.cli", *args, str(outs[1])], capture_output=True, text=True)
    assert fresh.returncode == 0, fresh.stderr
    for f in ("toolpath.npz", "toolpath.csv", "contour_points.txt", "overview.png"):
        assert (outs[0] / f).read_bytes() == (outs[1] / f).read_bytes(), f


def test_missing_model_file_is_one_line_exit_2(tmp_path, robohm):
    r = robohm("slice", str(tmp_path / "part.stl"), "-o", str(tmp_path / "out"))
    assert r.returncode == 2 and "part.stl: no such file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_failed_run_keeps_previous_output(tmp_path, robohm):
    out = tmp_path / "out"
    assert robohm("slice", "Hi", "--layer", "1", "-o", str(out), "--quiet").returncode == 0
    before = (out / "toolpath.npz").read_bytes()
    r = robohm("slice", "Hi", "--layer", "1", "--overlap", "1.5", "-o", str(out), "--quiet")
    assert r.returncode == 2 and "overlap" in r.stderr
    assert (out / "toolpath.npz").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folders left behind
