"""Several job folders at once: in order, in a process pool, or on a Dask cluster."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from rich.console import Console

from pipeline.job import job_toml
from pipeline.run import RunResult, run_job
from robot.exceptions import InputError


class DaskExecutor:
    """concurrent.futures-style map on a Dask cluster (dask.distributed, an optional extra)."""

    def __init__(self, scheduler: str):
        try:
            from dask.distributed import Client  # noqa: PLC0415 (an optional extra)
        except ImportError:
            raise InputError("--executor dask needs dask.distributed (pip install 'robohm[dask]')") from None
        if not scheduler:
            raise InputError("--executor dask needs --scheduler ADDR (the Dask scheduler's address)")
        try:
            self.client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from None

    def map(self, fn, *iterables, **kwargs):
        return self.client.gather(self.client.map(fn, *iterables, pure=False, **kwargs))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.client.close()
        return False


def executor_for(kind: str, scheduler: str | None = None, workers: int = 2):
    """An executor by name: "serial" (None), "process" (a spawn ProcessPoolExecutor) or "dask"."""
    if kind == "serial":
        if scheduler:
            raise InputError("--scheduler goes with --executor dask")
        return None
    if kind == "process":
        if scheduler:
            raise InputError("--scheduler goes with --executor dask")
        return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    return DaskExecutor(scheduler)


def _quiet_run(folder: str, use_cache: bool, overrides: tuple[str, ...] = ()) -> RunResult:
    return run_job(folder, console=None, use_cache=use_cache, overrides=overrides)


def run_jobs(
    folders: list[str],
    workers: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    use_cache: bool = True,
    console: Console | None = None,
    overrides: tuple[str, ...] = (),
) -> list[RunResult]:
    """Run job folders (or their job.toml files), each with the --set overrides; results in the order
    given. Duplicate folders are an error."""
    resolved = [job_toml(f)[0].resolve() for f in folders]
    if len(set(resolved)) != len(resolved):
        twice = next(f for f, r in zip(folders, resolved) if resolved.count(r) > 1)
        raise InputError(f"{twice}: the same job folder is given twice")
    if workers < 1:
        raise InputError(f"--jobs must be at least 1, got {workers}")
    if executor == "dask":
        with DaskExecutor(scheduler) as ex:
            return ex.map(_quiet_run, folders, use_cache=use_cache, overrides=overrides)
    if scheduler:
        raise InputError("--scheduler goes with --executor dask")
    if workers == 1 or len(folders) == 1:
        return [run_job(f, console=console, use_cache=use_cache, overrides=overrides) for f in folders]
    # spawn: a clean interpreter per worker (the parent may hold thread pools)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        return list(pool.map(_quiet_run, folders, [use_cache] * len(folders), [overrides] * len(folders)))
