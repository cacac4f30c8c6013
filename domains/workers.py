"""The project's local worker pool: spawned processes that exit with their parent.

Every package that runs work in parallel (the table protocols, the demo, the HMM model
selection) uses this pool, so all of them behave alike: spawn (open3d and MuJoCo keep threads
that do not survive fork), workers that end when the parent dies, BLAS threads capped.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
import types
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.context import SpawnContext, SpawnProcess
from typing import Any


def worker_pool(workers: int, *, blas_threads: int | None = None, import_main: bool = True) -> ProcessPoolExecutor:
    """Local worker processes that exit when this process dies.

    spawn: open3d and MuJoCo keep threads that do not survive fork. A pool's workers outlive a
    parent killed by a signal and go on burning the cores; each watches its parent and exits.
    blas_threads: cap each worker's BLAS thread pool (one per core is enough when the workers
    fill the cores; more only wait on each other).
    import_main: a spawned worker normally imports the parent's main script first (to find
    functions defined there). A library that submits only its own functions passes False: the
    workers then skip the script, so a plain script without an ``if __name__ == "__main__"``
    guard does not run again, recursively, in every worker.
    """
    ctx: Any = multiprocessing.get_context("spawn") if import_main else _NoMainContext()
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx,
        initializer=_exit_with_parent, initargs=(os.getpid(), blas_threads),
    )


def default_workers(limit: int = 2) -> int:
    """Workers to use when the caller does not say: the cores this process may use, at most `limit`."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(limit, cores))


def in_worker() -> bool:
    """True inside a process started by a pool (nested pools would oversubscribe the cores)."""
    return multiprocessing.parent_process() is not None


class _NoMainProcess(SpawnProcess):
    """A spawned process told nothing of the parent's __main__ (see worker_pool)."""

    @staticmethod
    def _Popen(process_obj: Any) -> Any:
        from multiprocessing.popen_spawn_posix import Popen

        # The preparation data sent to the child names sys.modules["__main__"]'s file; a bare
        # module in its place for the launch means the child imports no script.
        real = sys.modules["__main__"]
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            return Popen(process_obj)
        finally:
            sys.modules["__main__"] = real


class _NoMainContext(SpawnContext):
    Process = _NoMainProcess


def _exit_with_parent(parent: int, blas_threads: int | None = None) -> None:
    """Worker initializer: a daemon thread ends the worker once `parent` is gone; BLAS threads capped."""
    if blas_threads is not None:
        import scipy.linalg  # noqa: F401 - load scipy's BLAS too, so the cap reaches it
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=blas_threads, user_api="blas")

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(3)

    threading.Thread(target=watch, name="pad-exit-with-parent", daemon=True).start()
