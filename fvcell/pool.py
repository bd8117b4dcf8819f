"""Where a batch of runs executes: a local pool of spawned processes with one BLAS/OpenMP thread each,
or a Dask cluster (a running scheduler, or a `distributed.LocalCluster` started here). Both are
`concurrent.futures` Executors; `fvcell.batch` uses nothing of them but `submit`.

One thread per run: a run of a few thousand cells gains nothing from threaded BLAS, and on a busy
machine OpenBLAS's level-1 threads made the transport solve 40x slower (validation/work_precision.py).
The pool sets the thread variables in its own environment before it spawns workers (they inherit
them before importing numpy); Dask's nanny sets them in its workers (`distributed.nanny.pre-spawn-environ`).
"""
from __future__ import annotations

import logging
import os
import sys

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
               "NUMEXPR_NUM_THREADS")
log = logging.getLogger("fvcell.sweep")


def single_thread() -> None:
    """Set the BLAS/OpenMP thread variables to 1 (effective if numpy is not imported yet)."""
    for v in THREAD_VARS:
        os.environ[v] = "1"


_NUMPY_AT_START = None   # was numpy imported in this worker before it set the thread variables?


def _preloaded_now() -> bool:
    """numpy is imported and the thread variables are not all 1 yet. (Variables that are 1 already
    were inherited when the process started, before any import: the pool sets them before it
    spawns, Dask's nanny too. Importing this module imports fvcell, hence numpy, before the
    initializer runs, so "numpy is imported" alone would say nothing of its threads.)"""
    return "numpy" in sys.modules and not all(os.environ.get(v) == "1" for v in THREAD_VARS)


def _init_worker():
    """Worker initializer: note whether numpy was imported with other thread settings, then set one thread."""
    global _NUMPY_AT_START
    _NUMPY_AT_START = _preloaded_now()
    single_thread()


def numpy_preloaded() -> bool:
    """Was numpy imported in this worker before its thread variables were set? (Recorded by the
    pool's initializer; a worker without one, e.g. Dask's, is checked at its first task.)"""
    global _NUMPY_AT_START
    if _NUMPY_AT_START is None:
        _NUMPY_AT_START = _preloaded_now()
    return _NUMPY_AT_START


class SingleThreadPool:
    """A local ProcessPoolExecutor (spawned workers) whose workers run one BLAS/OpenMP thread.

    The thread variables are set in this process's environment while the pool lives (workers are
    spawned on demand and inherit it before importing numpy) and restored on shutdown."""

    def __new__(cls, workers=None):
        import multiprocessing as mp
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
        n = workers or os.cpu_count() or 1
        pool = _Pool(max_workers=n, mp_context=mp.get_context("spawn"), initializer=_init_worker)
        pool._saved_env = saved
        # Start every worker now and wait for them. A spawn-context pool starts its workers one per
        # submit while its manager thread may already wait on the processes it knew: the death of a
        # worker started after that goes unnoticed until the next result comes (seen: a 60 s delay
        # in tests/test_sweep.py). Once all are up, the manager watches all of them.
        for f in [pool.submit(os.getpid) for _ in range(n)]:
            f.result()
        return pool


def load_string(when: str = "at the start") -> str:
    """The machine's load average and core count (written beside timings)."""
    try:
        l1, l5, l15 = os.getloadavg()
        return f"load average {l1:.2f} / {l5:.2f} / {l15:.2f} (1/5/15 min) on {os.cpu_count()} cores {when}"
    except OSError:
        return ""


def capacity(executor):
    """How many tasks `executor` runs at once: a process pool's workers, a Dask cluster's worker
    threads (asked now: workers may come and go), or None if it cannot tell."""
    n = getattr(executor, "_max_workers", None)
    if n:
        return int(n)
    client = getattr(executor, "_client", None)   # distributed's ClientExecutor
    if client is not None:
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception:   # the scheduler is unreachable: the next submit says why
            return None
    return None


def window(executor, n=None):
    """How many tasks to keep in `executor`: its capacity `n` (asked if not given), and for a Dask
    cluster twice that, so that each worker holds its next task when it finishes one. (A task's
    round trip through Dask's scheduler to the client and back left the worker idle ~15 ms a task:
    40 tasks of 0.2 s took 8.6 s on one worker against 8.0 s in the local pool, whose queue already
    holds the next call.)"""
    n = capacity(executor) if n is None else n
    return 2 * n if n and getattr(executor, "_client", None) is not None else n


class Workers:
    """The executor a batch runs on, and how to replace it when it breaks.

    - `executor` given: used as it is (not shut down here, not replaced when broken);
    - `dask="local"`: a `distributed.LocalCluster` of `workers` processes with one thread each;
    - `dask=ADDRESS`: a client of the running scheduler at ADDRESS (its workers, its configuration);
    - otherwise a `SingleThreadPool(workers)` (workers default: the CPU count), replaced by a new
      one if a worker dies (a dead process breaks a ProcessPoolExecutor for good).

    A LocalCluster started here runs without the workers' statistical profiler (it samples the task
    thread every 10 ms for a dashboard this cluster does not have) and without the nanny's
    MALLOC_TRIM_THRESHOLD_ (5-6 % slower runs), and gets
    `distributed.scheduler.allowed-failures = 0`, so that a task
    whose worker dies comes back at once as KilledWorker and `fvcell.batch.Runner` retries it once,
    alone, as for the local pool; a remote scheduler keeps its own setting (Dask's default, 3 more
    tries). Dask tasks are submitted with pure=False: a retried point is a new task, not the
    remembered failure."""

    def __init__(self, workers=None, dask=None, executor=None):
        self.workers, self.dask, self._given = workers, dask, executor
        self.executor, self._cluster, self._client, self._config = executor, None, None, None
        self.description = "the given executor" if executor is not None else None

    def __enter__(self):
        if self._given is not None:
            return self
        if self.dask is None:
            self.executor = SingleThreadPool(self.workers)
            self.description = f"local pool of {self.executor._max_workers} single-thread processes"
            return self
        try:
            import dask
            import distributed
        except ImportError:
            raise ValueError("--dask needs the distributed package: pip install 'fvcell[dask]'") from None
        if self.dask == "local":
            # the worker's statistical profiler samples the task thread's stack every 10 ms, for a
            # dashboard this cluster does not have; measured: a 300-cell run took 5.9 s in a worker
            # with it against 3.5 s in the local pool (benchmarks/sweep_throughput.py). The nanny's
            # MALLOC_TRIM_THRESHOLD_=65536 (returning freed memory to the OS at once) made the same
            # runs 5-6 % slower in one process (0.857-0.875 s against 0.815-0.824 s); None unsets it.
            # The event loops' periodic work (the 20 ms tick, the 0.5 s system monitor, the 0.1 s
            # memory monitor, the scheduler's 0.1 s work stealing) shares the two cores with the
            # runs; at 1 s (stealing off: each worker holds its own next task already) the same 40
            # runs on 2 workers took 13.52-13.54 s against 13.83-13.85 s (the local pool: 12.86 s).
            self._config = dask.config.set({"distributed.scheduler.allowed-failures": 0,
                                            "distributed.worker.profile.enabled": False,
                                            "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                                            "distributed.admin.tick.interval": "1s",
                                            "distributed.admin.system-monitor.interval": "1s",
                                            "distributed.worker.memory.monitor-interval": "1s",
                                            "distributed.scheduler.work-stealing": False})
            self._config.__enter__()
            n = self.workers or os.cpu_count() or 1
            self._cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                     dashboard_address=None)
            self._client = distributed.Client(self._cluster)
            self.description = f"Dask LocalCluster of {n} single-thread worker processes"
        else:
            try:
                self._client = distributed.Client(self.dask, timeout="20s")
            except (OSError, TimeoutError) as err:
                raise ValueError(f"--dask {self.dask}: cannot reach the Dask scheduler: {err}") from None
            n = sum(self._client.nthreads().values())
            self.description = f"Dask scheduler {self.dask} ({len(self._client.nthreads())} workers, {n} threads)"
        self.executor = self._client.get_executor(pure=False)
        return self

    def restart(self):
        """A new executor in place of a broken local pool (None if this one cannot be replaced)."""
        if self._given is not None or self.dask is not None:
            return None
        self.executor.shutdown(wait=True)
        self.executor = SingleThreadPool(self.workers)
        log.warning("fvcell: a worker process died; started a new local pool")
        return self.executor

    def __exit__(self, *exc):
        if self._given is not None:
            return False
        if self._client is not None:
            self._client.close()
            if self._cluster is not None:
                self._cluster.close()
            if self._config is not None:
                self._config.__exit__(None, None, None)
        elif self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=True)
        return False
