"""Work in forked children (pipeline.forked, the pictures of out/): results, failures, time bounds."""

import os
import time
from collections import OrderedDict

import numpy as np
import pytest
from conftest import tiny_job

from pipeline import forked, ship
from pipeline.cache import Cache
from pipeline.forked import ChildFailed, Forked
from pipeline.run import run_job
from robot.parallel import CHUNK, chunked


def _children() -> set[int]:
    """The pids of this process's living children now (from /proc; other tests may have left some)."""
    me = str(os.getpid())
    out = set()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                with open(f"/proc/{pid}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me and fields[0] != "Z":
                out.add(int(pid))
    return out


def test_children_write_what_the_parent_would_and_run_side_by_side(tmp_path):
    """Four pieces of work that each write a file and the times they ran: in one child at a time and in
    two the files are the ones written in the parent (workers=0), as many at a time run side by side
    as there are workers (never more), and each name is reported done."""

    def work(k: int, root):
        def run():
            t = time.time()
            time.sleep(0.3)
            (root / f"{k}.txt").write_text(f"{k}: " + ",".join(str(i * i) for i in range(100 * k)))
            (root / f"{k}.time").write_text(f"{t!r} {time.time()!r}")

        return run

    def most_at_once(root) -> int:
        spans = [tuple(map(float, (root / f"{k}.time").read_text().split())) for k in range(4)]
        return max(sum(a <= t < b for a, b in spans) for t, _ in spans)

    before = _children()
    for workers in (0, 1, 2):
        root = tmp_path / str(workers)
        root.mkdir()
        done = []
        f = Forked(workers, on_done=done.append)
        for k in range(4):
            f.start(f"w{k}", work(k, root))
        assert sorted(f.wait()) == sorted(done) == [f"w{k}" for k in range(4)]
        assert most_at_once(root) == max(workers, 1)
    for k in range(4):
        here = (tmp_path / "0" / f"{k}.txt").read_bytes()
        assert here == (tmp_path / "1" / f"{k}.txt").read_bytes() == (tmp_path / "2" / f"{k}.txt").read_bytes()
    assert not _children() - before


def test_a_failing_child_fails_the_parent_with_its_message():
    before = _children()
    f = Forked(2)
    f.start("fine", lambda: None)
    f.start("broken picture", lambda: 1 / 0)
    with pytest.raises(ChildFailed, match=r"drawing broken picture failed: ZeroDivisionError: division by zero"):
        f.wait()
    f = Forked(2)

    def greedy():
        raise MemoryError("cannot allocate 9 GB")

    f.start("big", greedy)
    with pytest.raises(MemoryError, match="drawing big: cannot allocate 9 GB"):
        f.wait()
    assert not _children() - before


def test_a_child_killed_or_hung_is_reported_in_bounded_time(monkeypatch):
    """A child the kernel kills (SIGKILL, as out of memory) is a MemoryError; one that hangs is killed
    after CHILD_TIMEOUT_S and named; none is left running."""
    before = _children()
    f = Forked(2)
    f.start("killed", lambda: os.kill(os.getpid(), 9))
    with pytest.raises(MemoryError, match="killed by signal SIGKILL"):
        f.wait()
    monkeypatch.setattr(forked, "CHILD_TIMEOUT_S", 1.0)
    f = Forked(2)
    f.start("hung", lambda: time.sleep(60))
    t = time.perf_counter()
    with pytest.raises(ChildFailed, match="drawing hung failed: TimeoutError: still running after 1 s"):
        f.wait()
    assert time.perf_counter() - t < 10 and not _children() - before


def test_an_error_in_the_parent_kills_the_children():
    before = _children()
    f = Forked(2)
    f.start("slow", lambda: time.sleep(60))
    assert len(_children() - before) == 1
    f.stop()
    assert not _children() - before


def test_a_child_uses_the_thread_pool_of_batched_numpy(tmp_path, monkeypatch):
    """The parent's worker threads do not exist in a child: its batched numpy (robot.parallel) makes a new
    pool there, and gets what the parent gets (without that it would wait for threads that are gone)."""
    n = 5 * CHUNK
    x = np.arange(n, dtype=float)

    def squares(out):
        chunked(n, lambda a, b: np.multiply(x[a:b], x[a:b], out=out[a:b]))
        return out

    here = squares(np.empty(n))  # the pool exists, with its threads, before the fork
    monkeypatch.setattr(forked, "CHILD_TIMEOUT_S", 30.0)
    f = Forked(2)
    f.start("pool", lambda: np.save(tmp_path / "child.npy", squares(np.empty(n))))
    f.wait()
    assert np.array_equal(np.load(tmp_path / "child.npy"), here)


@pytest.mark.parametrize("error", [ValueError, MemoryError])
def test_a_picture_that_fails_in_its_child_fails_the_run_and_writes_nothing(tmp_path, monkeypatch, error):
    """The joints picture raising in its child: the run stops (an internal error naming the picture; a
    child out of memory: exit 2 naming the outputs stage), out/ is not written, nothing is left in the
    job folder but its cache, and no child is left running."""
    job = tiny_job(tmp_path / "job")

    def broken(*args, **kwargs):
        raise error("the joints picture cannot be drawn")

    monkeypatch.setattr(ship, "joints_figure", broken)
    monkeypatch.setattr(ship, "_RECENT", OrderedDict())  # not the pictures this process drew for other tests
    monkeypatch.setattr(ship, "FORK_BELOW_GB", 1e6)  # drawn in children, however much this test process holds
    before = _children()
    if error is ValueError:
        with pytest.raises(ChildFailed, match="drawing joints failed: ValueError: the joints picture cannot"):
            run_job(job)
    else:
        r = run_job(job)
        assert r.code == 2 and "needs more memory" in r.message and "writing the outputs" in r.message, r.message
    assert sorted(p.name for p in job.iterdir()) == [".robohm-cache", "job.toml"]
    assert not _children() - before


def test_a_large_job_draws_its_pictures_in_its_own_process(tmp_path, monkeypatch):
    """Below FORK_BELOW_GB of resident memory the pictures are drawn in forked children on several cores;
    past it in as many children as fit under the run's peak so far (CHILD_GB each), else one at a time
    in the run's process: the pictures of a large job never raise its peak."""
    cores = os.cpu_count() or 1
    gb = 2**30
    # (resident, peak so far) GB -> children at a time; a small run: the machine's cores (none on one)
    cases = (((0.3, 0.4), cores if cores > 1 else 0), ((1.0, 1.0), 0), ((1.0, 1.2), 1), ((1.0, 3.0), cores))
    for (held, peak), workers in cases:
        monkeypatch.setattr(ship, "resident_bytes", lambda held=held: int(held * gb))
        monkeypatch.setattr(ship, "peak_resident_bytes", lambda peak=peak: int(peak * gb))
        target = tmp_path / f"{held}-{peak}.txt"
        with ship.Pictures(Cache(tmp_path / "cache", enabled=False)) as pictures:
            pictures.draw("probe", target, lambda t: t.write_text(str(os.getpid())), "inputs")
            pictures.finish()
        assert pictures._forked.workers == workers and pictures.drawn == ["probe"]
        assert (int(target.read_text()) != os.getpid()) == (workers > 0)
