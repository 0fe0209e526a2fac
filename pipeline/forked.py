"""Independent pieces of work (the pictures of out/) run in forked child processes, on every core.

matplotlib draws under the GIL, so the pictures of one run are drawn in parallel by forked children
(each sees the run's data as it was when forked, without copying it, and writes its own file), while
the parent goes on with the rest of the outputs. A child reports failure through a pipe (its
exception's type and message); the parent raises it as RuntimeError (MemoryError for one that ran out
of memory), so a failed picture fails the run as it did when drawn in the parent. A child that takes
longer than CHILD_TIMEOUT_S is killed, and so is every child still running when the parent stops on an
error or an interrupt: nothing is left behind. Without os.fork the work runs in the parent, in order.
"""

from __future__ import annotations

import gc
import os
import select
import signal
import sys
from typing import Callable

#: A child still running after this long (s) is killed and its work fails (a picture takes seconds).
CHILD_TIMEOUT_S = 900.0
#: At most this much of a child's failure message is sent back (bytes): it fits the pipe's buffer.
MESSAGE_BYTES = 4000


class ChildFailed(RuntimeError):
    """A forked piece of work failed (its name and what it raised)."""


class Forked:
    """Work started with start(name, work) runs in a forked child, at most `workers` at a time (the
    machine's cores by default, none on one core; 0: each in the parent, in order); wait() returns once
    every child is done, in the order started, and
    raises the first failure; on_done(name) as each ends well. The parent's objects are frozen for the
    garbage collector while children run (a child's collection then copies none of the parent's pages)."""

    def __init__(self, workers: int | None = None, on_done: Callable[[str], None] | None = None):
        self.on_done = on_done  # called with a work's name when it has finished well
        cores = os.cpu_count() or 1
        self.workers = max(0, workers if workers is not None else (cores if cores > 1 else 0))
        self.forking = hasattr(os, "fork") and self.workers >= 1
        self._running: dict[int, tuple[str, int]] = {}  # pid -> (name, read end of its pipe)
        self._failed: list[tuple[str, str, str]] = []  # (name, exception type, message)
        self.finished: list[str] = []  # names in the order their children ended

    def start(self, name: str, work: Callable[[], object]) -> None:
        """Run work() in a child (or here, without fork): what it writes to disk is its result."""
        if not self.forking:
            work()
            self._finished(name)
            return
        while len(self._running) >= self.workers:
            self._reap(next(iter(self._running)))
        if not self._running:
            gc.freeze()
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: do the work, say how it went, and leave without the parent's exit handlers
            os.close(read)
            code = 0
            try:
                sys.stdout = sys.stderr = open(os.devnull, "w")  # fresh streams: no lock held at the fork
                work()
            except BaseException as exc:  # everything goes back to the parent, which raises it
                os.write(write, f"{type(exc).__name__}\n{exc}".encode(errors="replace")[:MESSAGE_BYTES])
                code = 1
            finally:
                os._exit(code)
        os.close(write)
        self._running[pid] = (name, read)

    def wait(self) -> list[str]:
        """Wait for every child (in the order started); the names finished, or ChildFailed (MemoryError
        when a child ran out of memory) for the first that failed. On any error, or an interrupt, the
        children still running are killed."""
        try:
            while self._running:
                self._reap(next(iter(self._running)))
        finally:
            self.stop()
        if self._failed:
            name, kind, message = self._failed[0]
            if kind == "MemoryError":
                raise MemoryError(f"drawing {name}: {message}")
            raise ChildFailed(f"drawing {name} failed: {kind}: {message}")
        return self.finished

    def stop(self) -> None:
        """Kill and reap every child still running (an error or an interrupt in the parent)."""
        for pid, (_, read) in list(self._running.items()):
            _kill(pid)
            os.close(read)
        self._running.clear()
        gc.unfreeze()

    def _reap(self, pid: int) -> None:
        """Wait for child pid (at most CHILD_TIMEOUT_S), read what it said and collect it."""
        name, read = self._running[pid]
        ready, _, _ = select.select([read], [], [], CHILD_TIMEOUT_S)  # the pipe closes when the child ends
        if not ready:
            _kill(pid)
            said = f"TimeoutError\nstill running after {CHILD_TIMEOUT_S:g} s"
        else:
            said = os.read(read, MESSAGE_BYTES + 1).decode(errors="replace")
            _, status = os.waitpid(pid, 0)
            if not said and os.WIFSIGNALED(status):  # killed (by the kernel, out of memory, or a signal)
                sig = os.WTERMSIG(status)
                kind = "MemoryError" if sig == signal.SIGKILL else "RuntimeError"
                said = f"{kind}\nkilled by signal {signal.Signals(sig).name}"
            elif not said and os.WEXITSTATUS(status):
                said = f"RuntimeError\nexited with code {os.WEXITSTATUS(status)}"
        os.close(read)
        del self._running[pid]
        if said:
            kind, _, message = said.partition("\n")
            self._failed.append((name, kind, message))
        else:
            self._finished(name)

    def _finished(self, name: str) -> None:
        self.finished.append(name)
        if self.on_done is not None:
            self.on_done(name)


def _kill(pid: int) -> None:
    """Kill child pid and reap it."""
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass
