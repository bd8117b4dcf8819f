"""Per-step cost of the moving-mesh transport at ~1k, 5k, 20k cells: geometry rebuild (fvcell's
arrays + operators; FiPy's own `_setGeometry` for comparison, and `FVMesh.set_geometry`, which the
loop uses), matrix build and the solve through FiPy (`transport.solve`: the equation of fvcell's
terms, Term.solve, Jacobi-BiCGSTAB) for the two species. Writes results/benchmarks/transport.json. Run on an otherwise idle machine:

    OMP_NUM_THREADS=1 python benchmarks/transport.py
"""
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from fvcell import transport
from fvcell.fvmesh import FVMesh
from fvcell.geometry import Topology, geometry
from fvcell.kinetics import myosin_diffusivity
from fvcell.mesh import disk_mesh
from fvcell.schemes import SBDF2


def best(f, repeat=7):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * min(ts)


def main():
    rows = []
    for cells in (1000, 5000, 20000):
        d = disk_mesh(cells)
        topo = Topology.from_triangles(d.triangles)
        pts = d.points * 1.001
        g = geometry(topo, pts)
        fv = FVMesh(d.points, d.triangles)
        ra = 1 + 0.1 * np.sin(3 * g.centres[:, 0])
        gam = transport.face_average(topo, myosin_diffusivity(ra, __import__("fvcell").Model()))
        b = g.volumes * ra / 1e-3
        build = lambda: (sp.diags(1.5 * g.volumes / 1e-3) - transport.diffusion_matrix(g, gam)).tocsr()  # noqa: E731
        row = {"cells": int(topo.n_cells),
               "geometry_ms": best(lambda: geometry(topo, pts)),
               "fipy_setGeometry_ms": best(lambda: fv.move(pts)),
               "set_geometry_ms": best(lambda: fv.set_geometry(pts, g)),
               "matrix_build_ms": best(build),
               "solve_ms_per_species": best(lambda: transport.solve(SBDF2, 1e-3, g, gam, b)) - best(build)}
        row["transport_ms_two_species"] = 2 * (row["matrix_build_ms"] + row["solve_ms_per_species"])
        rows.append(row)
        print(row)
    out = Path("results/benchmarks/transport.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    print("written to", out)


if __name__ == "__main__":
    main()
