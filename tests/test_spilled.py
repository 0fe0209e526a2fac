"""Texts kept on disk (postproc.spilled) are the texts held in memory: the programs, their verification
and the cache's and out/'s files do not change when a job's texts are spilled."""

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.nachi import program_texts
from postproc.settings import NachiSettings
from postproc.spilled import SpilledTexts
from robot.exceptions import InputError
from robot.poses import pose_matrix
from slicing.npz import npz_bytes, write_npz
from slicing.parametric import block_toolpath

ASCII = st.text(alphabet=st.characters(min_codepoint=0, max_codepoint=127), max_size=300)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["a", "b", "c", "SC300F-01-A.001", "x.gcode"]), ASCII), max_size=12))
def test_spilled_texts_behave_as_a_dict(tmp_path_factory, writes):
    folder = tmp_path_factory.mktemp("spill")
    store, reference = SpilledTexts(folder), {}
    for name, text in writes:
        store[name] = text
        reference[name] = text
    assert dict(store) == reference and list(store) == list(reference)  # the texts, in the dict's order
    assert all(store.size(n) == len(t) for n, t in reference.items())
    for name in list(reference)[::2]:
        del store[name], reference[name]
    assert dict(store.items()) == reference and len(store) == len(reference)
    assert os.listdir(folder) == []  # unlinked from the start: nothing left behind
    store.close()


def test_a_folder_the_texts_cannot_go_in_is_named():
    missing = Path("/nonexistent-robohm-folder")
    with pytest.raises(InputError, match="nonexistent-robohm-folder: cannot keep the programs' texts there"):
        SpilledTexts(missing)


def test_a_forked_child_reads_the_texts_without_moving_the_parents(tmp_path):
    store = SpilledTexts(tmp_path)
    store["one"], store["two"] = "A" * 70_000, "B\r\n" * 5
    pid = os.fork()
    if pid == 0:  # the child reads (positional reads: the shared descriptor's offset is not used)
        os._exit(0 if store["two"] == "B\r\n" * 5 and store["one"] == "A" * 70_000 else 1)
    _, status = os.waitpid(pid, 0)
    store["three"] = "C"
    assert os.waitstatus_to_exitcode(status) == 0
    assert (store["one"], store["two"], store["three"]) == ("A" * 70_000, "B\r\n" * 5, "C")


def test_spilled_programs_are_the_programs_held_in_memory(nachi, tmp_path):
    """program_texts with spill gives every file's exact text and the same verification."""
    path = block_toolpath().transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    settings_ = NachiSettings(number=10, chunk_steps=40)
    held, report, jp = program_texts(nachi, path, settings_)
    spilled, report2, jp2 = program_texts(nachi, path, settings_, spill=tmp_path)
    assert isinstance(spilled, SpilledTexts) and len(held) > 3
    assert list(spilled) == list(held) and all(spilled[n] == t for n, t in held.items())
    assert report2.summary() == report.summary() and np.array_equal(jp2.q, jp.q)
    assert os.listdir(tmp_path) == []


def test_npz_written_member_by_member_is_npz_bytes(tmp_path):
    """write_npz streams the members to the file (a member may be made as it is written): the same bytes
    as npz_bytes of the arrays, and np.load reads them back."""
    rng = np.random.default_rng(3)
    arrays = {"points": rng.normal(size=(5000, 3)), "kind": rng.integers(0, 3, 5000).astype(np.int8)}
    arrays["text"] = np.frombuffer(b"MOVEX A=1P\r\n" * 400, dtype=np.uint8)
    write_npz(tmp_path / "a.npz", **{k: (lambda v=v: v) for k, v in arrays.items()})
    assert (tmp_path / "a.npz").read_bytes() == npz_bytes(**arrays)
    with np.load(tmp_path / "a.npz") as z:
        assert sorted(z.files) == sorted(arrays) and all(np.array_equal(z[k], v) for k, v in arrays.items())
