"""The errors of runs of the paper's scene against a fine fixed-step run of it on the same mesh: the
figures the README and docs/performance.md quote; not a test.

    fvcell run --rtol 0 --dt 2.5e-4 --scheme sbdf2 --every 100000 --out runs/ref-2.5e-4   # the reference
    fvcell run --out runs/default; fvcell run --paper-stepping --out runs/paper
    python benchmarks/against_reference.py runs/ref-2.5e-4 runs/default runs/paper [--until T] [--json FILE]

Per run (its series.csv): the steps, the time loop's wall time (run.json's wall_seconds), the
largest relative deviation of the area and of the actin mass from the reference over t (the
reference interpolated linearly to the run's times), the same over t ≥ 0.01 (a fixed-step run's
first step is backward Euler, first order), and the time and value of the largest area sample (the
first area peak of the paper's scene, near t = 3.5).
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

LATE = 0.01     # t ≥ LATE: past a fixed-step run's first, backward-Euler step


def series(run_dir) -> dict:
    rows = list(csv.DictReader(open(Path(run_dir) / "series.csv")))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("t", "area", "actin_mass")}


def errors(run, ref, until=None) -> dict:
    """Largest relative deviations of `run`'s area and actin mass from `ref`'s (dicts of arrays), over
    t ≤ `until` if given."""
    if until is not None:
        run = {k: v[run["t"] <= until + 1e-12] for k, v in run.items()}
    t = run["t"]
    out = {}
    for q in ("area", "actin_mass"):
        d = np.abs(run[q] / np.interp(t, ref["t"], ref[q]) - 1)
        out[q] = float(d.max())
        out[q + "_late"] = float(d[t >= LATE].max())
    k = int(np.argmax(run["area"]))
    out["peak"] = [float(t[k]), float(run["area"][k])]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ref", help="the fine fixed-step run's folder")
    ap.add_argument("runs", nargs="+", help="run folders to compare with it")
    ap.add_argument("--until", type=float, default=None, help="only t <= UNTIL (default: the whole run)")
    ap.add_argument("--json", help="also write the rows to this file")
    a = ap.parse_args(argv)
    ref = series(a.ref)
    k = int(np.argmax(ref["area"]))
    rows = [dict(run=a.ref, reference=True, steps=len(ref["t"]) - 1, peak=[float(ref["t"][k]), float(ref["area"][k])])]
    for d in a.runs:
        info = json.loads((Path(d) / "run.json").read_text())
        s = series(d)
        rows.append(dict(run=d, steps=len(s["t"]) - 1, wall=info.get("wall_seconds"), **errors(s, ref, a.until)))
    for r in rows:
        if r.get("reference"):
            print(f"{r['run']}: reference, {r['steps']} steps, area peak at t = {r['peak'][0]:.4f}")
            continue
        print(f"{r['run']}: {r['steps']} steps; area {r['area']:.3g} ({r['area_late']:.3g} for t >= {LATE}), "
              f"actin mass {r['actin_mass']:.3g} ({r['actin_mass_late']:.3g}); area peak at t = {r['peak'][0]:.4f}; "
              f"loop {r['wall']:.1f} s")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
