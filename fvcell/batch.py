"""Many independent tasks through one `concurrent.futures` Executor with nothing lost: each task
ends as one `Outcome` (its value, or the error it raised, or the death of its worker), finished
results go to a JSON-lines file as they arrive, and a worker that dies is retried once before its
task counts as failed. What `fvcell.sweep` and the studies in validation/ (claims, work precision)
run their points through.

    runner = Runner(executor, restart=workers.restart)
    runner.submit("point-1", fn, spec)        # fn(spec) runs in a worker; spec travels there
    for outcome in runner.results():          # in the order they finish; submit() may be called here
        ...

The runner keeps at most as many tasks in the executor as it has workers (`pool.window`; on Dask one
more per worker, queued there) and the rest in its own queue, so it knows which tasks were in the
executor when a worker died: only those are suspects, and each is run again alone, so that a second
death is its own.
"""
from __future__ import annotations

import itertools
import json
import logging
import math
from collections import deque
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path

from .pool import capacity, window

log = logging.getLogger("fvcell.sweep")


@dataclass(frozen=True)
class Outcome:
    """How one task ended. `error` is None when `fn` returned `value`; otherwise the message of the
    exception it raised ("TypeName: message"), or with `died` the death of its worker on every one
    of its `attempts`."""

    key: str
    spec: object
    value: object = None
    error: str | None = None
    died: bool = False
    attempts: int = 1

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class _Task:
    key: str
    fn: object
    spec: object
    seq: int          # submission order: tasks finishing together are handled (and retried) in this order
    attempts: int = 1


def worker_died(exc: BaseException) -> bool:
    """Did this exception come from the death of the worker process rather than from the task? A
    local pool breaks (BrokenExecutor); Dask gives up on the task (distributed's KilledWorker, known
    by name so that the core does not import distributed)."""
    return isinstance(exc, BrokenExecutor) or type(exc).__name__ == "KilledWorker"


def _message(exc: BaseException) -> str:
    return f"{type(exc).__name__}: " + str(exc).replace("\n", " ")


class Runner:
    """Submit tasks (`submit`), collect their outcomes (`results`). `retries`: how many times a task
    whose worker died is run again (alone). `restart()`: returns a new executor when the current
    one is broken (a local process pool), or None if it cannot be replaced (then the tasks left are
    failed outcomes). `window`: the most tasks in the executor at once (default: `pool.window`)."""

    def __init__(self, executor, *, retries: int = 1, restart=None, window=None):
        self.executor, self.retries, self._restart, self._window = executor, retries, restart, window
        self._queue, self._solo, self._ready = deque(), deque(), deque()
        self._running = {}   # future -> _Task
        self._seq = itertools.count()
        self._alone = False   # the task running is a suspect, alone: nothing else starts beside it
        self._broken = False  # the executor broke: replace it once its last futures are back
        self._cap = math.inf  # tasks the executor runs at once (known at the first _fill)

    def submit(self, key, fn, spec) -> None:
        self._queue.append(_Task(key, fn, spec, next(self._seq)))

    @property
    def running(self) -> int:
        """Tasks running: those in the executor, up to its capacity (a Dask worker holds its next one)."""
        return min(len(self._running), self._cap)

    @property
    def waiting(self) -> int:
        return len(self._queue) + len(self._solo) + len(self._running) - self.running

    def _start(self, task: _Task) -> None:
        try:
            self._running[self.executor.submit(task.fn, task.spec)] = task
        except BrokenExecutor as err:   # broken and not replaced
            self._ready.append(Outcome(task.key, task.spec, error=_message(err), died=True, attempts=task.attempts))

    def _fill(self) -> None:
        if self._broken:
            if self._running:
                return
            self._broken = False
            new = self._restart() if self._restart is not None else None
            self.executor = new if new is not None else self.executor
        if self._running and (self._solo or self._alone):
            return   # the others finish first, then each suspect of a worker's death runs alone
        if self._solo:
            self._alone = True
            self._start(self._solo.popleft())
            return
        self._alone = False
        n = capacity(self.executor)   # asked once: on Dask it is a call to the scheduler
        cap = self._window or window(self.executor, n) or math.inf
        self._cap = n or cap
        while self._queue and len(self._running) < cap:
            self._start(self._queue.popleft())

    def _collect(self, fut, task: _Task):
        """The outcome of a finished future, or None when its task goes back to be retried alone."""
        try:
            return Outcome(task.key, task.spec, value=fut.result(), attempts=task.attempts)
        except Exception as exc:
            if not worker_died(exc):
                return Outcome(task.key, task.spec, error=_message(exc), attempts=task.attempts)
            if task.attempts <= self.retries:
                log.warning(f"fvcell: the worker running {task.key} died ({_message(exc)}); running it again, alone")
                self._solo.append(replace(task, attempts=task.attempts + 1))
                return None
            return Outcome(task.key, task.spec, died=True, attempts=task.attempts,
                           error=f"the worker running it died, {task.attempts} times (last: {_message(exc)})")

    def results(self, tick=None):
        """Yield each task's Outcome as it finishes (and None every `tick` seconds without one),
        until no task is left; tasks submitted meanwhile are run too."""
        while self._queue or self._solo or self._running or self._ready:
            self._fill()
            while self._ready:
                yield self._ready.popleft()
            if not self._running:
                continue
            done, _ = wait(list(self._running), timeout=tick, return_when=FIRST_COMPLETED)
            if not done:
                yield None
            finished = []
            for fut in sorted(done, key=lambda f: self._running[f].seq):
                task = self._running.pop(fut)
                self._broken |= not fut.cancelled() and isinstance(fut.exception(), BrokenExecutor)
                finished.append(self._collect(fut, task))
            self._fill()   # the next tasks start before the caller handles these (and counts `running`)
            yield from (out for out in finished if out is not None)

    def cancel(self) -> None:
        """Cancel what has not finished (on an interrupt): queued tasks are dropped."""
        self._queue.clear()
        self._solo.clear()
        for fut in self._running:
            fut.cancel()


class JsonLines:
    """A JSON-lines file of finished results, one object a line, keyed by its `field`: read at the
    start (`entries`; `transform` applied to each), appended and flushed as results arrive, so a
    killed batch keeps everything it finished. A half-written last line (the kill came mid-write)
    is skipped. `path` None: kept in memory only."""

    def __init__(self, path=None, field: str = "key", transform=None, append: bool = True):
        self.path, self.field = (Path(path) if path else None), field
        self.entries = {}
        if self.path is not None and self.path.exists():
            for line in self.path.read_text().splitlines():
                try:
                    e = json.loads(line)
                except json.JSONDecodeError:
                    continue
                e = transform(e) if transform else e
                self.entries[e[field]] = e
        self._f = None
        if self.path is not None and append:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "a")

    def __contains__(self, key) -> bool:
        return key in self.entries

    def add(self, entry: dict) -> bool:
        """Store `entry` unless its key is there already; returns whether it was new."""
        k = entry[self.field]
        if k in self.entries:
            return False
        self.entries[k] = entry
        if self._f is not None:
            self._f.write(json.dumps(entry) + "\n")
            self._f.flush()
        return True

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
