"""Property-based fuzzing (hypothesis) of the inputs added since tests/test_fuzz.py was written: cell
files, --set overrides, robohm init's model, toolpath .npz files, motion lists, adapt scans,
stiffness measurements, models in the wrong unit and clouds that are not one height field.

The invariants are tests/test_fuzz.py's (its `record`: a result or a RobohmError of a known exit
code, never a traceback or a hang), plus, for the kinds whose truth is known by construction, no
bad input accepted: a model drawn in inches or metres read as mm is refused or slices as a part
of two layers; a cloud of a closed object is never fitted as a surface. The counts join the
session's fuzz summary (tests/conftest.py).
"""

import numpy as np
import trimesh
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz import NACHI, ROOT, examples, record

from pipeline.calibratejob import calibrate_plane, calibrate_tcp
from pipeline.job import load_job
from pipeline.jobfile import init_job
from pipeline.stiffnessjob import COLUMNS, read_measurements
from postproc.motion_csv import motion_csv_texts, read_motion_csv
from postproc.settings import VerifySettings
from postproc.verify import verify
from robot.cell import load_cell
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath
from slicing.parts import check_part_size, load_model
from slicing.toolpath import load_toolpath
from vision.surface import fit_scan_surface

PAPER_CELL = (ROOT / "robot" / "cells" / "paper_cell.toml").read_text(encoding="utf-8")
TINY_JOB = '[model]\nblock_mm = [10, 10, 1]\n[process]\nlayer_height_mm = 0.5\ntool = "laser"\n'


def mutated(text: str, draw, junk) -> str:
    """text with one to four edits: a line dropped, doubled or cut, a span replaced by junk."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.integers(0, max(len(lines) - 1, 0)))
        what = draw(st.sampled_from(["drop", "double", "cut", "junk"]))
        if not lines:
            break
        if what == "drop":
            lines.pop(k)
        elif what == "double":
            lines.insert(k, lines[k])
        elif what == "cut":
            lines[k] = lines[k][: draw(st.integers(0, len(lines[k])))]
        else:
            a = draw(st.integers(0, len(lines[k])))
            lines[k] = lines[k][:a] + draw(junk) + lines[k][a + draw(st.integers(0, 8)) :]
    return "\n".join(lines)


TOML_JUNK = st.one_of(
    st.text(alphabet=st.sampled_from(list("0123456789.-+e[]{}=\",' abcxyz_\n\t#")), max_size=10),
    st.sampled_from(["nan", "inf", "-1e308", "[]", "{}", '""']),
)


# ---- cell files ---------------------------------------------------------------------------------


@examples(25)
@given(st.data())
def test_fuzz_cell_files(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("cell")
    (folder / "cell.toml").write_text(mutated(PAPER_CELL, data.draw, TOML_JUNK), encoding="utf-8")
    record("cell.toml", lambda: load_cell(folder / "cell.toml"))


# ---- --set overrides ----------------------------------------------------------------------------

SET_KEYS = [
    "process.layer_height_mm",
    "model.text",
    "placement.x_ref",
    "process.angles_deg",
    "job.name",
    "post.nope",
    "extruder.response_s",
    "extruder.step_s",
]


@examples(40)
@given(
    st.sampled_from(SET_KEYS),
    st.one_of(TOML_JUNK, st.text(max_size=20), st.sampled_from(["[[[[1]]]]", '"a\\nb"', "1e400", '"', "[0,0,0]"])),
)
def test_fuzz_set_overrides(tmp_path_factory, key, value):
    folder = tmp_path_factory.mktemp("set")
    (folder / "job.toml").write_text(TINY_JOB, encoding="utf-8")
    outcome, job = record("--set", lambda: load_job(folder, [f"{key}={value}"]))
    if outcome == "ok":
        assert "\n" not in str(job["job"]["name"] or "") and all(
            ord(c) >= 32 for c in str(job["model"]["text"] or "") if c != "\n"
        )


# ---- robohm init's model ------------------------------------------------------------------------

GOOD_STL = trimesh.creation.box((40.0, 30.0, 20.0))


@examples(30)
@given(st.sampled_from(["stl", "obj", "ply", "txt", ""]), st.binary(max_size=600), st.booleans())
def test_fuzz_init_models(tmp_path_factory, suffix, noise, real):
    folder = tmp_path_factory.mktemp("init")
    model = folder / (f"part.{suffix}" if suffix else "part")
    if real and suffix in ("stl", "obj", "ply"):
        GOOD_STL.export(model)
        raw = model.read_bytes()
        model.write_bytes(raw[: len(raw) // 2] + noise)
    else:
        model.write_bytes(noise)
    job = folder / "job"

    def work():
        check_part_size(load_model(model), 1.0, 2.0)  # what robohm init checks before it copies
        return init_job(job, model=str(model))

    outcome, _ = record("init --model", work)
    if outcome == "error":
        assert not (job / model.name).exists()


# ---- toolpath .npz files ------------------------------------------------------------------------


@examples(25)
@given(st.data())
def test_fuzz_toolpath_npz(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("npz")
    good = folder / "good.npz"
    block_toolpath().to_npz(good)
    raw = bytearray(good.read_bytes())
    for _ in range(data.draw(st.integers(1, 6))):
        k = data.draw(st.integers(0, len(raw) - 1))
        raw[k] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    bad = folder / "bad.npz"
    bad.write_bytes(bytes(raw[:cut]) if data.draw(st.booleans()) else bytes(raw))
    outcome, path = record("toolpath .npz", lambda: load_toolpath(bad))
    if outcome == "ok":
        assert np.all(np.isfinite(path.points)) and np.all(np.abs(path.points) <= 1e5)


# ---- motion lists -------------------------------------------------------------------------------

_PLACED = block_toolpath((10, 10, 1), 0.5, 2.0, 0.3).transformed(pose_matrix([0, -1600, 1000, 0, 0, 0])[0], "base")
MOTION_TEXT = next(iter(motion_csv_texts(NACHI, _PLACED, verify_settings=VerifySettings(tools=(1,)))[0].values()))
CSV_JUNK = st.text(alphabet=st.sampled_from(list("0123456789.,-+eE nainfPLJXend#\n")), max_size=10)


@examples(40)
@given(st.data())
def test_fuzz_motion_lists(data):
    text = mutated(MOTION_TEXT, data.draw, CSV_JUNK)
    outcome, report = record("motion lists", lambda: verify([read_motion_csv(text, "fuzzed.csv")], NACHI))
    if outcome == "ok" and report.ok:
        assert report.moves >= 1


# ---- adapt scans and clouds ---------------------------------------------------------------------


@examples(40)
@given(
    st.integers(0, 400),
    st.floats(0.0, 2.0),
    st.sampled_from(["plane", "wave", "spikes", "flat-line", "duplicates"]),
    st.integers(0, 2**31 - 1),
)
def test_fuzz_scan_clouds(n, noise, shape, seed):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-100, 100, n), rng.uniform(-80, 80, n)
    if shape == "flat-line":
        y = np.zeros(n)
    z = 740 + 0.01 * x + (3 * np.sin(x / 30) if shape == "wave" else 0.0) + rng.normal(0, noise, n)
    if shape == "spikes" and n:
        z[rng.choice(n, max(1, n // 5))] += 50.0
    p = np.column_stack([x, y, z])
    if shape == "duplicates":
        p = np.vstack([p, p])
    outcome, s = record("adapt scans", lambda: fit_scan_surface(p))
    if outcome == "ok":
        assert np.all(np.isfinite(s.height(np.array([x.mean()]), np.array([y.mean()]))))


@examples(15)
@given(
    st.floats(20.0, 300.0), st.floats(20.0, 300.0), st.floats(20.0, 200.0), st.integers(300, 3000), st.integers(0, 99)
)
def test_fuzz_clouds_that_are_not_one_height_field(a, b, c, n, seed):
    """Points all round a closed box: never fitted as one surface (0 bad inputs accepted)."""
    pts, _ = trimesh.sample.sample_surface(trimesh.creation.box((a, b, c)), n, seed=seed)
    outcome, _ = record("clouds, not a height field", lambda: fit_scan_surface(pts))
    assert outcome == "error", f"a closed {a:.0f} x {b:.0f} x {c:.0f} mm box was fitted as a surface"


# ---- stiffness measurements ---------------------------------------------------------------------

_rng = np.random.default_rng(5)
STIFF_ROWS = np.column_stack(
    [
        _rng.uniform(-60, 60, (12, 6)),
        np.tile([1500.0, 1500.0, -2000.0, 400.0, 400.0, 400.0], (12, 1)),
        _rng.normal(0, 0.3, (12, 3)),
    ]
)
STIFF_TEXT = ",".join(COLUMNS) + "\n" + "\n".join(",".join(f"{v:.4f}" for v in r) for r in STIFF_ROWS) + "\n"


@examples(40)
@given(st.data())
def test_fuzz_stiffness_csvs(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("stiff") / "m.csv"
    path.write_text(mutated(STIFF_TEXT, data.draw, CSV_JUNK), encoding="utf-8")
    outcome, value = record("stiffness CSVs", lambda: read_measurements(path))
    if outcome == "ok":
        q, wrench, disp = value
        assert np.all(np.isfinite(q)) and np.all(np.abs(wrench) <= 1e9) and np.any(disp)


# ---- models in the wrong unit -------------------------------------------------------------------


@examples(30)
@given(st.floats(20.0, 800.0), st.floats(20.0, 800.0), st.floats(5.0, 500.0), st.sampled_from([25.4, 1000.0]))
def test_fuzz_models_in_the_wrong_unit(tmp_path_factory, a, b, c, per_unit):
    """A part a x b x c mm written in inches or metres and read as mm: refused naming the unit, or (a
    big part in inches) still two layers thick, never an internal error."""
    path = tmp_path_factory.mktemp("unit") / "part.stl"
    trimesh.creation.box(np.array([a, b, c]) / per_unit).export(path)
    outcome, err = record("models in the wrong unit", lambda: check_part_size(load_model(path), 1.0, 2.0))
    if c / per_unit < 2.0:
        assert outcome == "error" and "units = " in str(err), "a part thinner than two layers was accepted"


# ---- calibration measurements and calibrated cells ----------------------------------------------

CALIBRATED = ROOT / "samples" / "calibrated-cell"


@examples(25)
@given(st.data(), st.sampled_from(["tcp", "plate", "cell"]))
def test_fuzz_calibration_inputs(tmp_path_factory, data, what):
    folder = tmp_path_factory.mktemp("calibrate")
    out = folder / "out"
    if what == "cell":  # a calibrated cell: its [[measured]] records against the values it holds
        text = (CALIBRATED / "calibration" / "cell" / "cell.toml").read_text(encoding="utf-8")
        (folder / "cell.toml").write_text(mutated(text, data.draw, TOML_JUNK), encoding="utf-8")
        record("calibrated cells", lambda: load_cell(folder / "cell.toml"))
        return
    path = folder / f"{what}.csv"
    path.write_text(mutated((CALIBRATED / f"{what}.csv").read_text(), data.draw, CSV_JUNK), encoding="utf-8")
    if what == "tcp":
        work = lambda: calibrate_tcp(NACHI, "paper_cell", "extruder", str(path), str(out), 1.0)  # noqa: E731
    else:
        work = lambda: calibrate_plane(NACHI, "paper_cell", "extruder", str(path), str(out), 1.0)  # noqa: E731
    outcome, value = record("calibration CSVs", work)
    if outcome == "error":
        assert not out.exists()  # nothing half-written
    else:
        cell = load_cell(out / "cell.toml")  # what calibrate writes loads, with its values measured
        assert cell.measured and not any(m.key in p for m in cell.measured for p in cell.provisional)
