"""Running the studies: local single-thread process pools (or any concurrent.futures.Executor), one
BLAS/OpenMP thread per run, and the command line and machine load written beside the results.
Shared by `validation.work_precision` and `validation.stability`."""
from __future__ import annotations

import os
import shlex
import sys
from contextlib import contextmanager

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
               "NUMEXPR_NUM_THREADS")


def single_thread() -> None:
    """Set the BLAS/OpenMP thread variables to 1 (effective if numpy is not imported yet)."""
    for v in THREAD_VARS:
        os.environ[v] = "1"


_NUMPY_AT_START = None   # was numpy imported in this worker before it set the thread variables?


def _init_worker():
    """Worker initializer: note whether numpy is already imported, then set one thread."""
    global _NUMPY_AT_START
    _NUMPY_AT_START = "numpy" in sys.modules
    single_thread()


def _spawn_context():
    import multiprocessing as mp

    return mp.get_context("spawn")


class SingleThreadPool:
    """A local ProcessPoolExecutor (spawned workers) whose workers run one BLAS/OpenMP thread.

    The thread variables are set in this process's environment while the pool lives (workers are
    spawned on demand and inherit it before importing numpy) and restored on shutdown."""

    def __new__(cls, workers=None):
        from concurrent.futures import ProcessPoolExecutor

        class _Pool(ProcessPoolExecutor):
            def shutdown(self, *a, **k):
                try:
                    super().shutdown(*a, **k)
                finally:
                    for v, old in self._saved_env.items():
                        if old is None:
                            os.environ.pop(v, None)
                        else:
                            os.environ[v] = old

        saved = {v: os.environ.get(v) for v in THREAD_VARS}
        single_thread()
        pool = _Pool(max_workers=workers or os.cpu_count() or 1, mp_context=_spawn_context(),
                     initializer=_init_worker)
        pool._saved_env = saved
        return pool


def default_executor(workers=None):
    """The default Executor: `SingleThreadPool(workers)` (workers default: the CPU count)."""
    return SingleThreadPool(workers)


@contextmanager
def executor_or_default(executor=None):
    """Yield `executor`, or a default pool that is shut down afterwards."""
    if executor is not None:
        yield executor
        return
    ex = default_executor()
    try:
        yield ex
    finally:
        ex.shutdown()


def numpy_preloaded() -> bool:
    """Was numpy imported in this worker before its thread variables were set? (Recorded by the
    pool's initializer; a worker without one, e.g. Dask's, is checked at its first task.)"""
    global _NUMPY_AT_START
    if _NUMPY_AT_START is None:
        _NUMPY_AT_START = "numpy" in sys.modules
    return _NUMPY_AT_START


def command_line(sub, argv):
    args = [] if argv is None else [a for a in argv if a != sub]
    return "python -m validation " + " ".join([sub] + [shlex.quote(a) for a in args])


def load_string() -> str:
    try:
        l1, l5, l15 = os.getloadavg()
        return f"load average {l1:.2f} / {l5:.2f} / {l15:.2f} (1/5/15 min) on {os.cpu_count()} cores at the start"
    except OSError:
        return ""
