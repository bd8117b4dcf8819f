"""What-if: the periphery ring's vertices moved out from r = l (issue 33); not a test.

    python benchmarks/ring_radius.py [--cells 5000 10000] [--scan 0 0.5 0.8 1 1.1 1.2 1.5 2]
        [--out results/benchmarks/ring_radius.json]

`disk_mesh` puts the ring's vertices on r = l, so δ jumps on chords inside the circle. With them at
l (1 + c (√(θ/sin θ) − 1)), θ = 2π/n_ring (c = 1: the ring polygon's area is π l²;
`validation.error_budget.ring_moved`), this measures for paper-uniform with the total-stress load:

- at t = 0, at the first size, for each c of --scan: the velocity error against the exact radial
  solution and dA/dt(0) (`validation.error_budget.ring_at_area_radius`);
- through whole runs at each size, c = 0 (the meshes runs use) and c = 1: the largest area error
  A(t)/A(0) over t ≤ 1 at τ = 1e-3 against the FEM reference's finest level and its Richardson
  extrapolation (`validation.error_budget.reference_errors`, FEM runs kept in
  results/validation/runs), fvcell run on the mesh written to a file (`fvcell.run(mesh=...)`, which
  gives the generated mesh's run bit for bit).

Writes the numbers to --out (with the code version) and prints them.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from stamped import write_json

OUT = Path(__file__).resolve().parents[1] / "results" / "benchmarks" / "ring_radius.json"
SCENE, LOAD = "paper-uniform", "total-stress"


def t0_scan(cells, cs):
    from fvcell.geometry import Topology
    from fvcell.mesh import disk_mesh
    from fvcell.parameters import Model
    from validation.error_budget import exact_velocity, ring_at_area_radius

    d = disk_mesh(cells, l=0.8)
    topo = Topology.from_triangles(d.triangles)
    m = Model(load=LOAD, l=0.8)
    return [{"cells": int(topo.n_cells), "c": c, **ring_at_area_radius(d, topo, m, exact_velocity(m), c)} for c in cs]


def whole_runs(sizes):
    import fvcell
    from fvcell.mesh import disk_mesh, write_mesh
    from validation.compare import scene_params
    from validation.error_budget import reference_errors, ring_moved

    errors, fem5, own = reference_errors(SCENE, LOAD, 1.0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            for c in (0.0, 1.0):
                path = Path(tmp) / f"disk-{n}-{c}.vtu"
                write_mesh(path, ring_moved(disk_mesh(n, l=0.8), c))
                p = scene_params(SCENE, overrides=dict(load=LOAD, cells=n, dt=1e-3, t_end=1.0))
                r = fvcell.run(SCENE, p, mesh=path, figures=False)
                e = errors(np.asarray(r.series["t"]), np.asarray(r.series["area"]))
                rows.append({"cells": len(r.triangles), "c": c, "vs_fem16k": e[0], "vs_richardson": e[1]})
                print(f"{len(r.triangles)} cells, c = {c:g}: area error over t <= 1 {e[0]:.2e} (FEM 16k) / "
                      f"{e[1]:.2e} (Richardson)", flush=True)
    return {"rows": rows, "fem_5k": fem5, "reference_own_error": own}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[5000, 10000])
    ap.add_argument("--scan", type=float, nargs="+", default=[0, 0.5, 0.8, 1, 1.1, 1.2, 1.5, 2])
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    scan = t0_scan(a.cells[0], a.scan)
    for s in scan:
        print(f"t = 0, {s['cells']} cells, c = {s['c']:g}: velocity L2 {s['ring_moved_velocity_l2']:.2e}, "
              f"dA/dt(0) {s['ring_moved_area_rate']:+.2e}", flush=True)
    runs = whole_runs(a.cells)
    write_json({"command": "python benchmarks/ring_radius.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                "scene": SCENE, "load": LOAD, "t0_scan": scan, "whole_runs": runs}, a.out)
    print(f"written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
