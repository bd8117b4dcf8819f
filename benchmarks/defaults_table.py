"""Both paper scenes, both loads, 1k to 20k cells, to T = 4 with the defaults (error-controlled
steps); the polarized runs beside the FEM reference at the same mesh size; not a test.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/defaults_table.py fvcell [--sizes ...]
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/defaults_table.py fem [--sizes ...]
    python benchmarks/defaults_table.py report [--out docs/performance/defaults.md]

`fvcell`: `fvcell.run(scene, load=load, cells=n)` with nothing else set, per scene × load × size:
completed or the failure's message, steps, wall time (the whole call), area and centroid at T.
`fem`: the FEM reference (the paper's fixed τ = 1e-3) of paper-polarized at each size and load.
Each case is appended to results/benchmarks/defaults.jsonl as it finishes (a case done is not
rerun). `report` writes the table, with the polarized runs' largest area difference (relative)
and centroid difference (absolute) from FEM's over t ∈ [0, T] (FEM interpolated to fvcell's times).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "results" / "benchmarks" / "defaults.jsonl"
SERIES = ROOT / "results" / "benchmarks" / "defaults"
SCENES = ("paper-uniform", "paper-polarized")
LOADS = ("total-stress", "paper-weak-form")
SIZES = (1000, 2000, 5000, 10000, 20000)


def done() -> dict:
    if not CACHE.exists():
        return {}
    return {r["key"]: r for r in map(json.loads, CACHE.read_text().splitlines())}


def record(row):
    CACHE.parent.mkdir(parents=True, exist_ok=True)
    with CACHE.open("a") as f:
        f.write(json.dumps(row) + "\n")


def run_fvcell(scene, load, n):
    import fvcell

    row = dict(key=f"fvcell/{scene}/{load}/{n}", method="fvcell", scene=scene, load=load, cells=n)
    t0 = time.perf_counter()
    try:
        r = fvcell.run(scene, load=load, cells=n, figures=False)
        s = r.series
        row.update(status="completed", steps=int(r.stepping["steps"]), cells_actual=int(r.final.rho_a.size),
                   area_0=float(s["area"][0]), area_T=float(s["area"][-1]), centroid_x=float(s["centroid_x"][-1]),
                   centroid_y=float(s["centroid_y"][-1]), rejected=int(r.stepping["rejected"]),
                   failed=int(r.stepping["failed"]))
        series = s
    except fvcell.RunError as err:
        row.update(status="failed", message=str(err))
        series = None
    row["wall"] = time.perf_counter() - t0
    if series is not None:
        SERIES.mkdir(parents=True, exist_ok=True)
        np.savez(SERIES / (row["key"].replace("/", "_") + ".npz"), **{k: series[k] for k in
                                                                         ("t", "area", "centroid_x", "centroid_y")})
    return row


def run_fem(scene, load, n):
    from fvcell.parameters import PAPER_STEPPING, Parameters
    from validation.reference import run as fem_run

    row = dict(key=f"fem/{scene}/{load}/{n}", method="fem", scene=scene, load=load, cells=n)
    t0 = time.perf_counter()
    r = fem_run(scene, Parameters().with_overrides({**PAPER_STEPPING, "load": load, "cells": n}))
    s = r.series
    row.update(status="completed", steps=4000, area_T=float(s["area"][-1]), centroid_x=float(s["centroid_x"][-1]),
               wall=time.perf_counter() - t0)
    SERIES.mkdir(parents=True, exist_ok=True)
    np.savez(SERIES / (row["key"].replace("/", "_") + ".npz"), **{k: np.asarray(s[k]) for k in
                                                                     ("t", "area", "centroid_x", "centroid_y")})
    return row


def versus_fem(n, load):
    """(max relative area difference, max centroid distance) of the polarized fvcell run from FEM's."""
    a = SERIES / f"fvcell_paper-polarized_{load}_{n}.npz"
    b = SERIES / f"fem_paper-polarized_{load}_{n}.npz"
    if not (a.exists() and b.exists()):
        return None
    fv, fe = np.load(a), np.load(b)
    t = fv["t"]
    area = np.max(np.abs(fv["area"] / np.interp(t, fe["t"], fe["area"]) - 1))
    cx, cy = (fv[k] - np.interp(t, fe["t"], fe[k]) for k in ("centroid_x", "centroid_y"))
    return float(area), float(np.max(np.hypot(cx, cy)))


def report(out: Path, note: str = ""):
    rows = done()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    lines = ["# The defaults on both paper scenes, both loads, 1k to 20k cells", "",
             "`fvcell.run(scene, load=..., cells=...)` to T = 4 with nothing else set (error-controlled steps, "
             "rtol 1e-3, dt_max 2e-2, sbdf2-newton). Regenerate with `python benchmarks/defaults_table.py fvcell`, "
             "`... fem` and `... report` (one BLAS thread); table written from the results of commit "
             f"{commit}. Polarized: the largest difference from the FEM reference at the same size (the paper's "
             "fixed τ = 1e-3) over t ∈ [0, 4], area relative, centroid absolute." + (f" {note}" if note else ""), "",
             "| scene | load | cells | completed | steps | wall (s) | area(0) → area(4) | centroid x at 4 | vs FEM: area, centroid |",
             "|---|---|---|---|---|---|---|---|---|"]
    for scene in SCENES:
        for load in LOADS:
            for n in SIZES:
                r = rows.get(f"fvcell/{scene}/{load}/{n}")
                if r is None:
                    continue
                vs = versus_fem(n, load) if scene == "paper-polarized" else None
                vs_s = f"{vs[0]:.1e}, {vs[1]:.1e}" if vs else ""
                if r["status"] == "completed":
                    lines.append(f"| {scene} | {load} | {r['cells_actual']} | yes | {r['steps']} | {r['wall']:.0f} | "
                                 f"{r['area_0']:.4f} → {r['area_T']:.4f} | {r['centroid_x']:+.4f} | {vs_s} |")
                else:
                    lines.append(f"| {scene} | {load} | {n} | no: {r['message'][:120]} | | {r['wall']:.0f} | | | |")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print(out.read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("fvcell", "fem", "report"))
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "performance" / "defaults.md")
    ap.add_argument("--note", default="", help="report: a sentence on how the timings were taken (the load)")
    a = ap.parse_args(argv)
    if a.mode == "report":
        report(a.out, a.note)
        return 0
    have = done()
    for n in a.sizes:
        for scene in (SCENES if a.mode == "fvcell" else ("paper-polarized",)):
            for load in LOADS:
                key = f"{a.mode}/{scene}/{load}/{n}"
                if key in have:
                    continue
                row = (run_fvcell if a.mode == "fvcell" else run_fem)(scene, load, n)
                record(row)
                print(json.dumps({k: v for k, v in row.items() if k != "message"}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
