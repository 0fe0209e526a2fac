"""The CLI as an engineer meets it: help with examples, one set of defaults, `init`, `--set`,
"did you mean", font hints, JOB/job.toml, -o on every writing command, file modes, .npz toolpaths."""

import os
import stat
import zipfile

import numpy as np
import pytest
from conftest import tiny_job

from pipeline.cli import main
from pipeline.cli.parser import build_parser
from pipeline.job import SCHEMA, load_job
from pipeline.run import run_job
from pipeline.slicejob import SliceSettings
from robot.exceptions import InputError
from slicing import toolpath as toolpath_module
from slicing.parametric import block_toolpath
from slicing.toolpath import load_toolpath

#: The subcommands that write files: each takes -o OUT.
WRITERS = ("slice", "post", "map", "place", "surface", "compensate", "plan", "screw", "job-reference")


def subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices


@pytest.mark.parametrize("command", sorted(subcommands()) + [None])
def test_every_help_exits_0_with_an_example(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"] if command else ["--help"])
    out = capsys.readouterr()
    assert done.value.code == 0 and "Traceback" not in out.err
    assert "example:\n  robohm " in out.out or "example:\n  cd " in out.out
    assert "(default {" not in out.out  # every job.toml default is filled in


def test_writing_commands_take_o_and_quiet():
    for name, p in subcommands().items():
        flags = {s for a in p._actions for s in a.option_strings}
        assert "--quiet" in flags, name
        if name in WRITERS:
            assert {"-o", "--output"} <= flags, name


def test_slice_defaults_are_job_toml_defaults(capsys):
    """One set of defaults: robohm slice's are job.toml's, in its help and in what it does."""
    s = SliceSettings()
    p = SCHEMA["process"]
    assert (s.layer, s.track, s.overlap, s.speed) == tuple(
        p[k].default for k in ("layer_height_mm", "track_width_mm", "overlap", "speed_mm_s")
    )
    assert (s.height, s.depth) == (SCHEMA["model"]["height_mm"].default, SCHEMA["model"]["depth_mm"].default)
    with pytest.raises(SystemExit):
        main(["slice", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"layer height, mm (default {p['layer_height_mm'].default:g})" in text
    assert f"text extrusion depth, mm (default {SCHEMA['model']['depth_mm'].default:g})" in text


def test_init_writes_every_key_at_its_default(tmp_path, capsys):
    assert main(["init", str(tmp_path / "job"), "--quiet"]) == 0
    text = (tmp_path / "job" / "job.toml").read_text()
    job = load_job(tmp_path / "job")
    for section, keys in SCHEMA.items():
        assert f"[{section}]" in text
        for k, key in keys.items():
            assert f"\n{k} =" in text or f"\n# {k} =" in text, (section, k)
            if (section, k) != ("model", "block_mm"):
                assert job[section][k] == key.default, (section, k)
    ran = run_job(tmp_path / "job")  # the job init writes runs as it is
    assert ran.code == 0, ran.message
    # a second init does not overwrite the job; --force does
    assert main(["init", str(tmp_path / "job")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["init", str(tmp_path / "job"), "--text", "Hi", "--force"]) == 0
    assert load_job(tmp_path / "job")["model"]["text"] == "Hi"


def test_init_with_a_model_copies_it_and_the_job_runs(tmp_path):
    stl = tmp_path / "part.stl"
    __import__("trimesh").creation.box((40, 30, 4)).export(stl)
    assert main(["init", str(tmp_path / "job"), "--model", str(stl), "--quiet"]) == 0
    assert (tmp_path / "job" / "part.stl").read_bytes() == stl.read_bytes()
    r = run_job(tmp_path / "job" / "job.toml")  # JOB/job.toml is taken as its folder
    assert r.code == 0, r.message
    assert (tmp_path / "job" / "out" / "report.html").is_file()


def test_set_overrides_a_key_and_is_cached_as_its_own_key(tmp_path):
    job = tiny_job(tmp_path / "job")
    first = run_job(job)
    assert first.code == 0, first.message
    faster = run_job(job, overrides=("process.speed_mm_s=12",))
    assert faster.code == 0 and "toolpath" in faster.computed and "model" in faster.reused
    resolved = (job / "out" / "job.resolved.toml").read_text()
    assert "speed_mm_s = 12.0" in resolved and "--set process.speed_mm_s=12" in resolved
    (tmp_path / "again").mkdir()  # the effective job is itself a job.toml: the same values again
    (tmp_path / "again" / "job.toml").write_text(resolved)
    assert load_job(tmp_path / "again").values == load_job(job, ("process.speed_mm_s=12",)).values
    assert load_toolpath(job / "out" / "toolpath_part.npz").speed.max() == pytest.approx(50.0)  # travel
    again = run_job(job, overrides=("process.speed_mm_s=12",))
    assert again.up_to_date
    back = run_job(job)  # the first run's stages are still cached under their own keys
    assert not back.up_to_date and "toolpath" in back.reused
    assert "speed_mm_s = 10.0" in (job / "out" / "job.resolved.toml").read_text()


@pytest.mark.parametrize(
    "toml_line, override, message",
    [
        ("track_widht_mm = 2", "process.track_widht_mm=2", "unknown key [process] track_widht_mm (did you mean "),
        ("overlap = 2.0", "process.overlap=2.0", "[process] overlap = 2.0: expected a value in 0..0.9"),
        ("kind = 'paint'", "process.kind=paint", "[process] kind = 'paint': expected one of 'deposit', 'ink'"),
        ("track_width = 2", "process.track_width=2", "(did you mean 'track_width_mm'?)"),
    ],
)
def test_set_errors_are_job_toml_errors(tmp_path, toml_line, override, message):
    job = tmp_path / "job"
    assert main(["init", str(job), "--quiet"]) == 0
    with pytest.raises(InputError) as by_set:
        load_job(job, (override,))
    toml = job / "job.toml"
    toml.write_text(f"[model]\nblock_mm = [100, 50, 10]\n[process]\n{toml_line}\n")
    with pytest.raises(InputError) as by_file:
        load_job(job)
    assert message in str(by_set.value) and message in str(by_file.value)
    assert str(by_set.value).startswith("--set: ") and str(by_file.value).startswith(f"{toml}: ")
    assert str(by_set.value).removeprefix("--set: ") == str(by_file.value).removeprefix(f"{toml}: ")


def test_set_needs_section_key_value(tmp_path, capsys):
    job = tmp_path / "job"
    assert main(["init", str(job), "--quiet"]) == 0
    assert main(["run", str(job), "--set", "overlap", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "expected SECTION.KEY=VALUE" in err and len(err.strip().splitlines()) == 1
    assert main(["run", str(job), "--set", "proces.overlap=0.2", "--quiet"]) == 2
    assert "unknown section [proces] (did you mean 'process'?)" in capsys.readouterr().err
    assert not (job / "out").exists()


def test_missing_glyph_suggests_a_font_that_has_it(tmp_path):
    job = tmp_path / "job"
    assert main(["init", str(job), "--text", "机器人", "--quiet"]) == 0
    r = run_job(job)
    assert r.code == 2 and "is not in font dejavu-sans" in r.message
    assert 'font = "noto-sans-cjk-sc"' in r.message


def test_job_argument_that_is_another_file_is_refused(tmp_path):
    job = tmp_path / "job"
    assert main(["init", str(job), "--quiet"]) == 0
    (job / "other.toml").write_text("")
    r = run_job(job / "other.toml")
    assert r.code == 2 and "expected a job folder or its job.toml" in r.message


def test_outputs_get_the_usual_modes(tmp_path):
    job = tmp_path / "job"
    old = os.umask(0o022)
    try:
        assert main(["init", str(job), "--quiet"]) == 0
        assert run_job(job).code == 0
    finally:
        os.umask(old)
    out = job / "out"
    for p in [out, *out.rglob("*")]:
        mode = stat.S_IMODE(p.stat().st_mode)
        assert mode == (0o755 if p.is_dir() else 0o644), (p, oct(mode))


def test_toolpath_npz_round_trip_and_bad_files(tmp_path, robohm):
    path = block_toolpath()
    path.to_npz(tmp_path / "t.npz")
    back = load_toolpath(tmp_path / "t.npz")
    for name in ("points", "axis", "kind", "layer", "speed"):
        assert np.array_equal(getattr(back, name), getattr(path, name)), name
    assert np.array_equal(back.width, path.width, equal_nan=True) and back.meta == path.meta
    (tmp_path / "bad.npz").write_bytes(b"not a zip file")
    with pytest.raises(InputError, match="bad.npz: not a readable .npz file"):
        load_toolpath(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(InputError, match="other.npz: not a robohm toolpath"):
        load_toolpath(tmp_path / "other.npz")
    r = robohm("post", tmp_path / "bad.npz", "-o", tmp_path / "p")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "bad.npz" in r.stderr


def test_toolpath_npz_is_compressed_deterministic_and_bounded_unpacked(tmp_path, monkeypatch):
    """The .npz is deflated (smaller than numpy's plain savez of the same arrays, which np.load reads the
    same), the same path gives the same bytes, and a small file whose arrays would unpack beyond the
    limit is refused from its zip directory before anything is inflated."""
    path = block_toolpath()
    path.to_npz(tmp_path / "a.npz")
    path.to_npz(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with np.load(tmp_path / "a.npz") as z:
        np.savez(tmp_path / "plain.npz", **{k: z[k] for k in z.files})
        assert np.array_equal(z["points"], path.points)
    assert (tmp_path / "a.npz").stat().st_size < 0.5 * (tmp_path / "plain.npz").stat().st_size
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_DEFLATED}
    unpacked = sum(i.file_size for i in zipfile.ZipFile(tmp_path / "a.npz").infolist())
    monkeypatch.setattr(toolpath_module, "_MAX_BYTES", unpacked - 1)
    with pytest.raises(InputError, match=r"a.npz: its arrays unpack to more than"):
        load_toolpath(tmp_path / "a.npz")
