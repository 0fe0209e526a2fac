"""The run's memory ceiling: an allocation beyond what the machine has (or [limits] max_memory_gb) fails
as MemoryError inside robohm, which names the stage, instead of the kernel killing the process.

The ceiling is the process's data limit (RLIMIT_DATA: its heap and private mappings, which is where
numpy's arrays live). Sizes in bytes unless a name says GB.
"""

from __future__ import annotations

import resource
from contextlib import contextmanager
from pathlib import Path

from robot.exceptions import RobohmError

#: Resident memory per path point of a whole `robohm run` beyond what its libraries take (bytes): the
#: 1280 mm block of bench/large_job.py, (peak - start) / points at 2.4 M points.
BYTES_PER_POINT = 1800
#: What robohm's libraries take before a job starts (GB, resident).
BASE_GB = 0.4
GB = 2**30


class OutOfMemoryError(RobohmError):
    """The job needs more memory than the machine has (or than [limits] max_memory_gb allows)."""

    exit_code = 2


def _status(field: str, path: str = "/proc/self/status") -> int | None:
    """A kB field of /proc/self/status or /proc/meminfo, in bytes (None where there is none)."""
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def available() -> int | None:
    """The memory this process may still take (bytes): what the machine has free, and what it uses."""
    free = _status("MemAvailable", "/proc/meminfo")
    used = _status("VmData")
    return None if free is None or used is None else free + used


@contextmanager
def ceiling(max_gb: float | None):
    """Inside: the process's data limit at max_gb (GB), or at what the machine has free; the limit
    before is restored after. No-op where the platform has no such limit."""
    try:
        before = resource.getrlimit(resource.RLIMIT_DATA)
    except (AttributeError, ValueError, OSError):
        yield
        return
    cap = int(max_gb * GB) if max_gb is not None else available()
    if cap is None:
        yield
        return
    if before[1] != resource.RLIM_INFINITY:
        cap = min(cap, before[1])
    try:
        resource.setrlimit(resource.RLIMIT_DATA, (cap, before[1]))
    except (ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_DATA, before)


def out_of_memory(stage: str, points: int | None, max_gb: float | None) -> OutOfMemoryError:
    """The error of a stage that ran out of memory, with robohm's estimate of what the job needs."""
    cap = (max_gb * GB) if max_gb is not None else available()
    limit = f"[limits] max_memory_gb = {max_gb:g}" if max_gb is not None else f"{(cap or 0) / GB:.1f} GB free"
    need = ""
    if points:
        need = (
            f", with a path of {points:,} points: it needs about {BASE_GB + points * BYTES_PER_POINT / GB:.1f} GB "
            f"by robohm's estimate ({BASE_GB:g} GB for its libraries and {BYTES_PER_POINT} bytes per point)"
        )
    return OutOfMemoryError(
        f"the job needs more memory than this machine has ({limit}): it stopped in {stage}{need}; use wider "
        "tracks or thicker layers, split the part, or run it on a larger machine"
    )
