"""Output folders: switched in whole (atomic exchange or two renames), owned, never losing a foreign file."""

import os

import pytest

from pipeline import outputs
from pipeline.outputs import MARKER, atomic_dir
from robot.exceptions import InputError


def write(target, files):
    with atomic_dir(target) as tmp:
        for name, text in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(text)


@pytest.mark.parametrize("exchange", [True, False])
def test_replaces_whole_and_lists_its_files(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    write(out, {"a.txt": "1", "sub/b.txt": "2"})
    inode = os.stat(out).st_ino
    write(out, {"c.txt": "3"})
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == [MARKER, "c.txt"]
    assert os.stat(out).st_ino != inode  # a new folder, switched in
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing left beside it


def test_failure_inside_leaves_the_old_folder(tmp_path):
    out = tmp_path / "out"
    write(out, {"a.txt": "1"})
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as tmp:
            (tmp / "a.txt").write_text("half")
            raise RuntimeError("stop")
    assert (out / "a.txt").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_files_that_appear_during_the_switch_are_kept(tmp_path, monkeypatch):
    out = tmp_path / "out"
    write(out, {"a.txt": "1"})
    real = outputs._switch

    def late_file(new, target):  # someone drops a file into the old out/ while the new one is written
        (target / "late.txt").write_text("mine")
        real(new, target)

    monkeypatch.setattr(outputs, "_switch", late_file)
    write(out, {"b.txt": "2"})
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("out.kept-")]
    assert len(kept) == 1 and (kept[0] / "late.txt").read_text() == "mine"


def test_refuses_a_plain_file_and_a_foreign_folder(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        write(tmp_path / "f", {"a": "1"})
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "mine.txt").write_text("x")
    with pytest.raises(InputError, match="not written by robohm"):
        write(tmp_path / "d", {"a": "1"})
    assert (tmp_path / "d" / "mine.txt").read_text() == "x"
