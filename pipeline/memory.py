"""The run's memory watch: a run that would exhaust the machine's memory (or pass [limits] max_memory_gb)
is stopped by robohm, naming the stage, before the kernel kills it.

A daemon thread reads the process's resident memory and the machine's available memory every 50 ms;
when the run passes its limit, or the machine has less than RESERVE_FRACTION of its memory left, the
thread interrupts the main thread, which stops with OutOfMemoryError (exit 2). Nothing caps the
allocator itself: a process limit (RLIMIT_DATA) makes a thread pool's worker die on a failed
allocation and its caller wait for ever. Sizes in bytes unless a name says GB.
"""

from __future__ import annotations

import _thread
import threading
from contextlib import contextmanager
from pathlib import Path

from robot.exceptions import RobohmError

#: Resident memory per path point of a whole `robohm run` beyond what its libraries take (bytes): the
#: 1280 mm block of bench/large_job.py, (peak - start) / points at 2.4 M points.
BYTES_PER_POINT = 1800
#: What robohm's libraries take before a job starts (GB, resident).
BASE_GB = 0.4
#: The share of the machine's memory a run leaves to everything else: below it the run is stopped.
RESERVE_FRACTION = 0.03
#: How often the watch looks (s).
POLL_S = 0.05
GB = 2**30


class OutOfMemoryError(RobohmError):
    """The job needs more memory than the machine has (or than [limits] max_memory_gb allows)."""

    exit_code = 2


def _field(path: str, name: str) -> int | None:
    """A kB field of a /proc status file, in bytes (None where there is none)."""
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith(name + ":"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def resident_bytes() -> int | None:
    """This process's resident memory now (bytes; None where /proc does not tell)."""
    return _field("/proc/self/status", "VmRSS")


def peak_resident_bytes() -> int | None:
    """The most resident memory this process has held so far (bytes; None where /proc does not tell)."""
    return _field("/proc/self/status", "VmHWM")


class Watch:
    """What the watch saw: tripped once the run passed its limit (then `why` says how)."""

    def __init__(self, max_gb: float | None):
        self.max_gb = max_gb
        self.tripped = False
        self.why = ""
        self.peak = 0
        total = _field("/proc/meminfo", "MemTotal")
        self.reserve = int(total * RESERVE_FRACTION) if total else None
        self._stop = threading.Event()

    def look(self) -> bool:
        """One look; True when the run is to stop."""
        rss = resident_bytes()
        free = _field("/proc/meminfo", "MemAvailable")
        if rss is not None:
            self.peak = max(self.peak, rss)
        if self.max_gb is not None and rss is not None and rss > self.max_gb * GB:
            self.why = f"[limits] max_memory_gb = {self.max_gb:g}; it used {rss / GB:.2f} GB"
            return True
        if self.reserve is not None and free is not None and free < self.reserve:
            self.why = f"{free / GB:.2f} GB left on the machine, at {rss / GB if rss else 0:.2f} GB used"
            return True
        return False

    def _run(self) -> None:
        while not self._stop.wait(POLL_S):
            if self.look():
                self.tripped = True
                _thread.interrupt_main()  # the main thread raises KeyboardInterrupt at its next step
                return


@contextmanager
def watched(max_gb: float | None):
    """Inside: the memory watch on (yields the Watch); the interrupt of a tripped watch surfaces as
    MemoryError(why), wherever in the block or its exit the main thread takes it."""
    w = Watch(max_gb)
    thread = threading.Thread(target=w._run, name="robohm-memory-watch", daemon=True)
    thread.start()
    try:
        yield w
    except KeyboardInterrupt:
        if not w.tripped:
            raise
        raise MemoryError(w.why) from None
    finally:
        w._stop.set()
        try:
            thread.join()
        except KeyboardInterrupt:
            if not w.tripped:
                raise
            raise MemoryError(w.why) from None


def out_of_memory(stage: str, points: int | None, why: str) -> OutOfMemoryError:
    """The error of a stage that ran out of memory (why: what the watch or the allocator said), with
    robohm's estimate of what the job needs."""
    need = ""
    if points:
        need = (
            f", with a path of {points:,} points: it needs about {BASE_GB + points * BYTES_PER_POINT / GB:.1f} GB "
            f"by robohm's estimate ({BASE_GB:g} GB for its libraries and {BYTES_PER_POINT} bytes per point)"
        )
    return OutOfMemoryError(
        f"the job needs more memory than this machine has ({why}): it stopped in {stage}{need}; use wider "
        "tracks or thicker layers, split the part, or run it on a larger machine"
    )
