"""Several job folders at once: in order, in a process pool, or on a Dask cluster."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from rich.console import Console

from pipeline.run import RunResult, run_job
from robot.exceptions import InputError


def _quiet_run(folder: str, use_cache: bool) -> RunResult:
    return run_job(folder, console=None, use_cache=use_cache)


def run_jobs(folders: list[str], workers: int = 1, executor: str = "local", scheduler: str | None = None,
             use_cache: bool = True, console: Console | None = None) -> list[RunResult]:
    """Run job folders; results in the order given. Duplicate folders are an error."""
    if len(set(folders)) != len(folders):
        raise InputError("the same job folder is given twice")
    if workers < 1:
        raise InputError(f"--jobs must be at least 1, got {workers}")
    if executor == "dask":
        try:
            from dask.distributed import Client
        except ImportError:
            raise InputError("--executor dask needs dask.distributed (pip install 'robohm[dask]')") from None
        if not scheduler:
            raise InputError("--executor dask needs --scheduler ADDR (the Dask scheduler's address)")
        with Client(scheduler) as client:
            futures = client.map(_quiet_run, folders, use_cache=use_cache, pure=False)
            return client.gather(futures)
    if scheduler:
        raise InputError("--scheduler goes with --executor dask")
    if workers == 1 or len(folders) == 1:
        return [run_job(f, console=console, use_cache=use_cache) for f in folders]
    # spawn: a clean interpreter per worker (the parent may hold thread pools)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        return list(pool.map(_quiet_run, folders, [use_cache] * len(folders)))
