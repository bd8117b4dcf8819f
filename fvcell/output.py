"""Observers the run loop calls at every level (py-pde's trackers): they own all I/O.

Each has `on_level(level, flow, row)` and `finish(result, error)`. A run with no observers but
`Memory` does no I/O. Files are written incrementally: series.csv is flushed every row, each field
frame is a complete VTU and the .pvd collection is rewritten after each frame, so a killed run
keeps everything up to its last step.
"""
from __future__ import annotations

import json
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
    end the status (completed or the error), wall time and per-part timings."""

    def __init__(self, out: Path, setup, command=None, resumed_from=None):
        from .mesh import quality

        out.mkdir(parents=True, exist_ok=True)
        self.path = out / "run.json"
        if resumed_from is not None and self.path.exists():
            self.info = json.loads(self.path.read_text())
            self.info.setdefault("resumed", []).append(
                {"from_step": int(resumed_from), "command": command if command is not None else " ".join(sys.argv),
                 "at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "parameters": setup.params.to_dict()})
            self.info["parameters"] = setup.params.to_dict()
            self.info["status"] = "running"
            self._write()
            return
        q = quality(setup.disk.points, setup.disk.triangles)
        self.info = {
            "scene": setup.scene.name, "description": setup.scene.description,
            "parameters": setup.params.to_dict(), "seed": setup.params.initial.seed,
            "command": command if command is not None else " ".join(sys.argv),
            "versions": versions(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "mesh": {"cells": int(setup.disk.n_cells), "vertices": int(len(setup.disk.points)),
                     "min_angle_deg": q.min_angle_deg, "max_angle_deg": q.max_angle_deg,
                     "min_quality": q.min_quality, "generation_seconds": setup.disk.seconds},
            "status": "running",
        }
        self._write()

    def _write(self):
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.info, indent=2))
        tmp.replace(self.path)

    def on_level(self, level, flow, row):
        pass

    def finish(self, result, error):
        n = max(len(result.series["t"]) - 1, 1)
        self.info.update({
            "status": "completed" if error is None else "failed",
            "error": None if error is None else str(error),
            "steps_done": int(result.final.n), "t_final": float(result.final.t),
            "wall_seconds": result.wall_time,
            "ms_per_step": {k: 1e3 * v / n for k, v in sorted(result.timings.items())},
        })
        self._write()


class Fields:
    """fields/frame_NNNNN.vtu every `every` steps (and the last), cells written as real triangles,
    cell data rho_a, rho_m, beta (3-vector for ParaView), delta; point data velocity;
    fields.pvd lists the frames with their times."""

    def __init__(self, out: Path, setup, every: int, resume_from=None):
        self.dir = out / "fields"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.pvd = out / "fields.pvd"
        self.every, self.frames = every, []
        if resume_from is not None and self.pvd.exists():
            import re

            for t, f in re.findall(r'timestep="([^"]+)" part="0" file="([^"]+)"', self.pvd.read_text()):
                if int(re.search(r"frame_(\d+)", f).group(1)) < resume_from:
                    self.frames.append((float(t), f))
        self.tri, self.delta0 = setup.topo.triangles, setup.delta0
        self.last_n = setup.params.numerics.steps

    def on_level(self, level, flow, row):
        if level.n % self.every and level.n != self.last_n:
            return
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
    """One line on stderr every `seconds`: steps done, simulated time, elapsed, ETA."""

    def __init__(self, steps: int, seconds: float = 2.0, stream=None, start: int = 0):
        self.steps, self.seconds, self.stream, self.start = steps, seconds, stream or sys.stderr, start
        self.t0 = self.last = time.perf_counter()

    def on_level(self, level, flow, row):
        now = time.perf_counter()
        if now - self.last < self.seconds and level.n != self.steps:
            return
        self.last = now
        el = now - self.t0
        eta = el / max(level.n - self.start, 1) * (self.steps - level.n)
        self.stream.write(f"step {level.n}/{self.steps}  t = {level.t:.4f}  area = {row['area']:.5f}  "
                          f"elapsed {el:.0f} s  ETA {eta:.0f} s\n")
        self.stream.flush()

    def finish(self, result, error):
        pass
