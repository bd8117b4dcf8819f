"""Observers the run loop calls at every level (py-pde's trackers): they own all I/O.

Each has `on_level(level, flow, row)` and `finish(result, error)`. A run with no observers but
`Memory` does no I/O. Files are written incrementally: series.csv is flushed every row, each field
frame is a complete VTU and the .pvd collection is rewritten after each frame, so a killed run
keeps everything up to its last step.
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from .diagnostics import COLUMNS


class Memory:
    """Keeps the series in memory (the Python API's return value)."""

    def __init__(self):
        self.rows = []

    def on_level(self, level, flow, row):
        self.rows.append([row[c] for c in COLUMNS])

    def series(self) -> dict:
        a = np.array(self.rows, float).reshape(-1, len(COLUMNS))
        return {c: a[:, i] for i, c in enumerate(COLUMNS)}

    def finish(self, result, error):
        pass


class SeriesCSV:
    """series.csv: one row per step, the columns of `diagnostics.COLUMNS`, flushed as it goes.
    `resume_from=n`: keep the existing rows of steps < n and continue after them."""

    def __init__(self, out: Path, name="series.csv", resume_from=None):
        out.mkdir(parents=True, exist_ok=True)
        self.path = out / name
        self._kept = []
        if resume_from is not None and self.path.exists():
            lines = self.path.read_text().splitlines()[1:]
            rows = [[float(v) for v in ln.split(",")] for ln in lines if ln.count(",") == len(COLUMNS) - 1]
            self._kept = rows[:resume_from]  # row k is step k
        self.f = open(self.path, "w", buffering=1)
        self.f.write(",".join(COLUMNS) + "\n")
        for r in self._kept:
            self.f.write(",".join(repr(v) for v in r) + "\n")
        self.f.flush()

    def kept_rows(self):
        return [list(r) for r in self._kept]

    def on_level(self, level, flow, row):
        self.f.write(",".join(repr(float(row[c])) for c in COLUMNS) + "\n")
        self.f.flush()

    def finish(self, result, error):
        self.f.close()


def versions() -> dict:
    import fipy
    import matplotlib
    import meshio
    import scipy

    from . import __version__

    return {"fvcell": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "fipy": fipy.__version__, "meshio": meshio.__version__,
            "matplotlib": matplotlib.__version__}


class RunInfo:
    """run.json: scene, every parameter, the seed, versions, command line, mesh facts, and at the
    end the status (completed or the error), wall time and per-part timings.

    `segments` is the run's history: one entry per start or resume with its command, start time,
    step and time range, wall time, status and (for a resume) the numerics it changed. A resume
    appends a segment; the model, initial state, mesh and scheme cannot change (see
    `simulation.check_resume`), so the top-level parameters hold for the whole run."""

    def __init__(self, out: Path, setup, command=None, resumed_from=None, changed=None, t_from=None):
        from .mesh import quality

        out.mkdir(parents=True, exist_ok=True)
        self.path = out / "run.json"
        command = command if command is not None else " ".join(sys.argv)
        now = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        if resumed_from is not None and self.path.exists():
            self.info = json.loads(self.path.read_text())
            segs = self.info.setdefault("segments", [])
            if not segs:   # a run.json written before segments existed
                segs.append({"command": self.info.get("command"), "started": self.info.get("started"),
                             "from_step": 0, "t_from": 0.0, "to_step": self.info.get("steps_done"),
                             "t_to": self.info.get("t_final"), "wall_seconds": self.info.get("wall_seconds"),
                             "status": self.info.get("status")})
            for sg in segs:
                if sg.get("status") == "running":   # killed: it never finished
                    sg["status"] = "interrupted"
            t0 = float(resumed_from * setup.params.numerics.dt if t_from is None else t_from)
            segs.append({"command": command, "started": now, "from_step": int(resumed_from),
                         "t_from": t0, "status": "running", "changed": changed or {}})
            self.info["parameters"] = setup.params.to_dict()
            self.info["status"] = "running"
            self._write()
            return
        q = quality(setup.disk.points, setup.disk.triangles)
        self.info = {
            "scene": setup.scene.name, "description": setup.scene.description,
            "parameters": setup.params.to_dict(), "seed": setup.params.initial.seed,
            "stepping_mode": setup.params.numerics.stepping,
            "command": command, "versions": versions(), "started": now,
            "mesh": {"cells": int(setup.disk.n_cells), "vertices": int(len(setup.disk.points)),
                     "min_angle_deg": q.min_angle_deg, "max_angle_deg": q.max_angle_deg,
                     "min_quality": q.min_quality, "generation_seconds": setup.disk.seconds},
            "status": "running",
            "segments": [{"command": command, "started": now, "from_step": 0, "t_from": 0.0, "status": "running"}],
        }
        self._write()

    def _write(self):
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.info, indent=2))
        tmp.replace(self.path)

    def on_level(self, level, flow, row):
        pass

    def _stepping_total(self) -> dict:
        """The whole run's stepping: the last segment's controller numbers (they are cumulative,
        carried by the checkpoint) and the steps summed over the segments."""
        segs = [sg.get("stepping") or {} for sg in self.info["segments"]]
        total = dict(segs[-1])
        total["steps"] = int(sum(sg.get("steps", 0) for sg in segs))
        return total

    def finish(self, result, error):
        seg = self.info["segments"][-1]
        n = max(int(result.final.n) - int(seg["from_step"]), 1)
        seg.update({"to_step": int(result.final.n), "t_to": float(result.final.t),
                    "wall_seconds": result.wall_time, "status": "completed" if error is None else "failed"})
        if error is not None:
            seg["error"] = str(error)
        self.info.update({
            "status": "completed" if error is None else "failed",
            "error": None if error is None else str(error),
            "steps_done": int(result.final.n), "t_final": float(result.final.t),
            "wall_seconds": float(sum(sg.get("wall_seconds") or 0.0 for sg in self.info["segments"])),
            "ms_per_step": {k: 1e3 * v / n for k, v in sorted(result.timings.items())},
        })
        seg["stepping"] = result.stepping
        self.info["stepping"] = self._stepping_total()
        self._write()


class Fields:
    """fields/frame_NNNNN.vtu (NNNNN the step) every `every` steps, or at the given `times`, and at
    t = 0 and the end; cells written as real triangles, cell data rho_a, rho_m, beta (3-vector for
    ParaView), delta; point data velocity; fields.pvd lists the frames with their times."""

    def __init__(self, out: Path, setup, every: int, resume_from=None, times=()):
        self.dir = out / "fields"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.pvd = out / "fields.pvd"
        self.every, self.frames = every, []
        if resume_from is not None and self.pvd.exists():
            import re

            for t, f in re.findall(r'timestep="([^"]+)" part="0" file="([^"]+)"', self.pvd.read_text()):
                if int(re.search(r"frame_(\d+)", f).group(1)) < resume_from:
                    self.frames.append((float(t), f))
        if resume_from is not None:   # frames at or after the restart step are rewritten: no stale ones
            for f in self.dir.glob("frame_*.vtu"):
                if int(f.stem.split("_")[1]) >= resume_from:
                    f.unlink()
        self.tri, self.delta0 = setup.topo.triangles, setup.delta0
        self.t_end, self.times = setup.params.numerics.t_end, list(times)

    def on_level(self, level, flow, row):
        t = level.t
        last = t >= self.t_end * (1 - 1e-12)
        if self.times:
            due = level.n == 0 or any(abs(t - s) <= 1e-12 * max(1.0, s) for s in self.times)
        else:
            due = level.n % self.every == 0
        if due or last:
            self.write(level, flow)

    def write(self, level, flow):
        from .mesh import to_meshio

        z = np.zeros(len(level.rho_a))
        beta = flow.beta if flow.beta is not None else np.zeros((len(z), 2))
        name = f"frame_{level.n:06d}.vtu"
        m = to_meshio(level.points, self.tri,
                      cell_data={"rho_a": level.rho_a, "rho_m": level.rho_m,
                                 "beta": np.column_stack([beta, z]), "delta": self.delta0},
                      point_data={"velocity": np.column_stack([flow.vertex, np.zeros(len(flow.vertex))])})
        m.write(self.dir / name)
        self.frames.append((level.t, f"fields/{name}"))
        items = "\n".join(f'    <DataSet timestep="{t!r}" part="0" file="{f}"/>' for t, f in self.frames)
        tmp = self.pvd.with_suffix(".pvd.tmp")
        tmp.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                       f"  <Collection>\n{items}\n  </Collection>\n</VTKFile>\n")
        tmp.replace(self.pvd)

    def finish(self, result, error):
        pass


class Progress:
    """One line on stderr every `seconds`: steps done (of `steps`; None for an adaptive run),
    simulated time, elapsed, ETA (from the steps, or from the simulated time when adaptive; "-"
    before the first step); first the `header` line (the scene, the mesh and the stepping the run
    takes)."""

    def __init__(self, steps, seconds: float = 2.0, stream=None, start: int = 0, t_end=None, t_start=0.0, header=None):
        self.steps, self.seconds, self.stream, self.start = steps, seconds, stream or sys.stderr, start
        self.t_end, self.t_start = t_end, t_start
        self.t0 = self.last = time.perf_counter()
        if header:   # what the run is: scene, mesh, stepping
            self.stream.write(f"fvcell: {header}\n")
            self.stream.flush()

    def on_level(self, level, flow, row):
        now = time.perf_counter()
        end = level.n == self.steps if self.steps is not None else level.t >= self.t_end * (1 - 1e-12)
        if now - self.last < self.seconds and not end:
            return
        self.last = now
        el = now - self.t0
        # the ETA extrapolates the run so far; before its first step there is nothing to extrapolate
        if self.steps is not None:
            eta = el / (level.n - self.start) * (self.steps - level.n) if level.n > self.start else None
            done = f"step {level.n}/{self.steps}"
        else:
            eta = el / (level.t - self.t_start) * (self.t_end - level.t) if level.t > self.t_start else None
            done = f"step {level.n} (adaptive)"
        self.stream.write(f"{done}  t = {level.t:.4f}  area = {row['area']:.5f}  "
                          f"elapsed {el:.0f} s  ETA {'-' if eta is None else f'{eta:.0f} s'}\n")
        self.stream.flush()

    def finish(self, result, error):
        pass


class Snapshots:
    """The levels at the figure times t = 0, T/4, …, T (`control.figure_times`; `policy.at` says which
    level is that of a time): {t: (points, ρa, ρm, |β| per cell)}, for the figures; `keep(level)` adds
    the last good level of a failed run (no flow: |β| None)."""

    def __init__(self, times, policy):
        self.times, self.policy, self.snaps = list(times), policy, {}

    def on_level(self, level, flow, row):
        if any(self.policy.at(level, t) for t in self.times):
            speed = np.hypot(flow.beta[:, 0], flow.beta[:, 1]) if flow.beta is not None else None
            self.snaps[level.t] = (level.points.copy(), level.rho_a.copy(), level.rho_m.copy(), speed)

    def keep(self, level):
        self.snaps.setdefault(level.t, (level.points.copy(), level.rho_a.copy(), level.rho_m.copy(), None))

    def finish(self, result, error):
        pass


class Checkpoints:
    """checkpoint.npz (`fvcell.checkpoint`) every `every` steps after the first level `n0`, then the
    stepper's solvers reset (`Stepper.reset_solvers`: a resumed run takes the same steps), at the
    end, and for a run that failed a step, of its last good level. every = 0: only on failure. An
    interrupted run (Ctrl-C, a bug) keeps its last periodic checkpoint, from which a resume takes
    the steps the run would have taken."""

    def __init__(self, out, stepper, setup, policy, every, n0):
        self.out, self.stepper, self.setup, self.policy, self.every = out, stepper, setup, policy, every
        self.saved = n0

    def _save(self):
        from . import checkpoint

        checkpoint.save(self.out, self.stepper, self.setup, self.policy)
        self.saved = self.stepper.level.n

    def on_level(self, level, flow, row):
        if self.every and level.n % self.every == 0 and level.n > self.saved:
            self._save()
            self.stepper.reset_solvers()

    def finish(self, result, error):
        from .stepper import StepFailure

        if error is None and self.every and result.final.n != self.saved or isinstance(error, StepFailure):
            self._save()


class Figures:
    """The PNG figures (`fvcell.plotting.all_figures`) and the movie (`fvcell.movie.run_movie`) when
    the run ends. The movie reads the field frames on disk and the figures draw the result in
    memory, so the movie is made in a forked process beside them (`beside`): the same files, and
    the run ends when the slower of the two does, not after both."""

    def __init__(self, out):
        self.out = out

    def on_level(self, level, flow, row):
        pass

    def finish(self, result, error):
        from . import movie, plotting

        with beside(movie.run_movie, self.out):
            plotting.all_figures(result, self.out)


def can_fork() -> bool:
    """Whether `beside` runs its job in a forked process: a 'fork' start method, a second core, and
    not a daemonic process (which may not have children)."""
    import multiprocessing as mp

    return ("fork" in mp.get_all_start_methods() and (os.cpu_count() or 1) > 1
            and not mp.current_process().daemon)


class beside:
    """`with beside(job, *args): block` runs job(*args) in a forked process while the block runs and
    waits for it at the end of the block; job's exception (or the block's) is raised there. Where no
    fork is possible (`can_fork`) or it fails, or the process dies, job runs in this process after
    the block."""

    def __init__(self, job, *args):
        self.job, self.args, self.pool, self.future = job, args, None, None

    def __enter__(self):
        if can_fork():
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            try:
                self.pool = ProcessPoolExecutor(1, mp_context=mp.get_context("fork"))
                self.future = self.pool.submit(self.job, *self.args)
            except (OSError, RuntimeError, DeprecationWarning):
                # no fork after all: out of memory, or Python >= 3.12's warning on forking a process
                # with threads (the force balance's prefetch) turned into an error by a filter
                if self.pool is not None:
                    self.pool.shutdown()
                self.pool = None
        return self

    def __exit__(self, kind, err, tb):
        from concurrent.futures.process import BrokenProcessPool

        if self.pool is None:
            if kind is None:
                self.job(*self.args)
            return False
        try:
            self.future.result()
        except BrokenProcessPool:   # the child died (killed, out of memory): make it here
            if kind is None:
                self.job(*self.args)
        finally:
            self.pool.shutdown()
        return False


# ---------------------------------------------------------------------------------------------
# Output folders: what belongs to a run, refusing another run's folder, the lock, runs/latest

RUN_FILES = ("run.json", "series.csv", "fields.pvd", "checkpoint.npz", "fields.png", "mesh.png", "curves.png",
             "movie.gif", "movie.mp4", "run.json.tmp", "fields.pvd.tmp", "checkpoint.npz.tmp.npz")
FRAMES = "fields/frame_*.vtu"
LOCK = ".fvcell.lock"
_HELD: set = set()   # lock files held by this process


class OutputError(ValueError):
    """The output folder cannot be used (a bad --out): raised before any work."""


def run_files(out) -> list:
    """The files of a run (what fvcell writes) present in folder `out`; other files are not a run's."""
    out = Path(out)
    if not out.is_dir():
        return []
    found = [out / n for n in RUN_FILES if (out / n).exists()]
    return found + sorted(out.glob(FRAMES))


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out(out, *, overwrite=False, resume=False, option="--out") -> Path:
    """Refuse an output folder before any work: a file, a path through a file, a folder we cannot
    write, a folder holding another run's files (unless `overwrite`, or `resume` of that run) or a
    folder a live run is writing. Nothing is created or removed here."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {out}: is a file, not a folder (give a folder for the run's outputs)")
    base = _nearest_existing(out.absolute())
    if not base.is_dir():
        raise OutputError(f"{option} {out}: {base} is a file, so the folder cannot be created")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {out}: folder {base} is not writable")
    live = lock_owner(out)
    if live is not None:
        raise OutputError(f"{option} {out}: a live run is writing this folder (pid {live['pid']}, started "
                          f"{live.get('started', '?')}, lock file {out / LOCK}); wait for it to end, or choose "
                          f"another folder")
    if not (overwrite or resume):
        files = run_files(out)
        if files:
            names = ", ".join(sorted({f.name if f.parent == out else f"fields/{f.name}" for f in files})[:4])
            raise OutputError(f"{option} {out}: the folder holds another run's files ({len(files)} files: "
                              f"{names}{', ...' if len(files) > 4 else ''}); choose a new folder, continue that "
                              f"run with --resume {out}, or pass --overwrite to remove its files first")
    return out


def remove_run_files(out) -> int:
    """Remove the files of a previous run from `out` (only fvcell's own names); return how many."""
    files = run_files(out)
    for f in files:
        f.unlink()
    fields = Path(out) / "fields"
    if fields.is_dir() and not any(fields.iterdir()):
        fields.rmdir()
    return len(files)


def _proc_start(pid):
    """The start time of process `pid` (clock ticks since boot, Linux /proc), or None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat.rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def lock_owner(out):
    """The lock record of the live run writing `out`, or None (no lock, or a stale one left by a
    run that was killed: its pid is gone or now belongs to another process)."""
    path = Path(out) / LOCK
    try:
        info = json.loads(path.read_text())
        pid = int(info["pid"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        return None   # unreadable: a half-written lock of a killed run
    if info.get("host") not in (None, platform.node()):
        return info   # another machine's run: cannot check, so count it as live
    if pid == os.getpid():
        return info if str(path.absolute()) in _HELD else None
    if not _alive(pid):
        return None
    start = _proc_start(pid)
    if start is not None and info.get("proc_start") is not None and start != info["proc_start"]:
        return None   # the pid was reused by another process
    return info


class Lock:
    """out/.fvcell.lock holding this process's pid while a run writes `out` (released at the end;
    a killed run's lock is recognised as stale by `lock_owner`)."""

    def __init__(self, out):
        self.path = Path(out) / LOCK
        self.held = False

    def acquire(self, option="--out"):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        info = {"pid": os.getpid(), "host": platform.node(), "proc_start": _proc_start(os.getpid()),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "command": " ".join(sys.argv)}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = lock_owner(self.path.parent)
                if owner is not None:
                    raise OutputError(f"{option} {self.path.parent}: a live run is writing this folder (pid "
                                      f"{owner['pid']}, lock file {self.path}); wait for it to end, or choose "
                                      f"another folder") from None
                self.path.unlink(missing_ok=True)   # stale: left by a killed run
                continue
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(info))
            self.held = True
            _HELD.add(str(self.path.absolute()))
            return self
        raise OutputError(f"{option} {self.path.parent}: could not take the lock {self.path}")

    def release(self):
        if self.held:
            _HELD.discard(str(self.path.absolute()))
            self.path.unlink(missing_ok=True)
            self.held = False


def new_run_folder(root, scene) -> Path:
    """A folder name under `root` for a new run: <scene>-<YYYYmmdd-HHMMSS>, with -2, -3, ... if taken.
    Not created here (nothing is written before the run's input is validated)."""
    root = Path(root)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"{scene}-{stamp}"
    k = 1
    while (root / name).exists() or (root / name).is_symlink():
        k += 1
        name = f"{scene}-{stamp}-{k}"
    return root / name


def point_latest(link, target) -> str:
    """Make `link` (runs/latest) point to the run folder `target`: a relative symlink, or where
    symlinks fail a text file holding the folder's path. A real folder left at `link` by an older
    fvcell is renamed to latest-<its time> first (nothing is deleted). Returns what was done."""
    link, target = Path(link), Path(target)
    link.parent.mkdir(parents=True, exist_ok=True)
    note = ""
    if link.is_dir() and not link.is_symlink():
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(link.stat().st_mtime))
        moved = link.with_name(f"{link.name}-{stamp}")
        k = 1
        while moved.exists():
            k += 1
            moved = link.with_name(f"{link.name}-{stamp}-{k}")
        link.rename(moved)
        note = f"; the old folder {link} was renamed {moved}"
    rel = os.path.relpath(target.absolute(), link.parent.absolute())
    tmp = link.with_name(f".{link.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    try:
        os.symlink(rel, tmp, target_is_directory=True)
        tmp.replace(link)
        return f"{link} -> {rel}{note}"
    except OSError:
        tmp.unlink(missing_ok=True)
        tmp.write_text(str(target.absolute()) + "\n")
        tmp.replace(link)
        return f"{link}: text pointer to {target.absolute()}{note}"
