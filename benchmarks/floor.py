"""The floor of one step: what the irreducible parts of a step cost on the run's own matrices, and the
step's cost as a multiple of it; not a test.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/floor.py [--sizes 1000 5000 20000 50000 100000]
        [--steps N] [--repeat 5] [--out results/benchmarks/floor.json]

Per size, in a fresh process (so that its peak resident memory is that size's): the paper's scene
(paper-uniform) at the paper's fixed step τ = 1e-3 with 2-SBDF, 10 warm-up steps, then `--steps`
steps timed as `benchmarks/step_split.py` times them (force balance, transport, geometry, output
row). On the level reached, the floor is the sum of, each the minimum of `--repeat` calls:

- geometry: one pass of `geometry.geometry` (all face and cell numbers, P, Gn, Gt) on the level's
  points;
- assembly: the run's own numpy kernels that compute the matrices' values on their fixed patterns:
  the viscous operator's values and the interface split (`stress.split_weights`,
  `stress.Operator.data`), the load (`stress.loads`), the two diffusion matrices
  (`geometry.laplacian`), without FiPy's term algebra around them;
- solves: for each equation (the coupled force balance with its two right-hand sides, myosin,
  actin), the matrix FiPy handed the run's solver in the last step, solved with an ideal
  preconditioner: one application of that matrix's own fresh sparse LU factor (the run's ordering,
  `solvers.LU_OPTIONS`; the factorisation itself is not counted, as if kept for ever) and one
  mat-vec for the residual;
- output: the series row (`simulation.row`).

The multiple `step / floor` says how much the step spends above that (Krylov iterations, FiPy's
glue, the checks, the mesh motion); the LU fill and factorisation times say what keeping a factor
costs. Peak memory: `ru_maxrss` of the size's process after the timed steps (the run's; the floor's
fresh factors come after), and (that peak − the same process's resident size before the mesh was
made) per cell. Writes results/benchmarks/floor.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

from stamped import write_json

OUT = Path(__file__).resolve().parents[1] / "results" / "benchmarks" / "floor.json"


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _best(fn, repeat):
    out = None
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best, out


def one_size(cells: int, steps: int, repeat: int) -> dict:
    import numpy as np
    import scipy.sparse.linalg as spla

    from fvcell.geometry import geometry, laplacian
    from fvcell.simulation import initial_stepper, make_setup, row
    from fvcell.solvers import LU_OPTIONS, _add_to_diagonal
    from fvcell.stress import active_stress, loads, rigid_modes, split_weights
    from fvcell.transport import face_average
    from fvcell.kinetics import myosin_diffusivity
    from step_split import timed_steps   # the same timed loop as benchmarks/step_split.py

    rss0 = _rss_mb()
    setup = make_setup("paper-uniform", cells=cells, t_end=1.0, dt=1e-3, rtol=0.0, scheme="sbdf2")
    st = initial_stepper(setup)
    for _ in range(10):
        st.flow_now()
        st.step()
    step_ms, split = timed_steps(st, setup, steps)
    peak_run = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024   # before the floor's own factors

    lev, topo, model = st.level, setup.topo, setup.params.model
    f = st.flow_now()
    fb = st.flow.balance
    floor, fill, factor = {}, {}, {}
    floor["geometry"], g = _best(lambda: geometry(topo, lev.points), repeat)
    op, delta = fb.stress.op, fb.delta

    def assemble():
        w = split_weights(topo, g, delta)[0]
        op.data(g, w, sign=-1.0)
        loads(topo, g, active_stress(lev.rho_a, lev.rho_m, delta, model), model.load)
        gm = face_average(topo, myosin_diffusivity(lev.rho_a, model))
        laplacian(g, gm * g.lengths)
        laplacian(g, model.d * g.lengths)

    floor["assembly"], _ = _best(assemble, repeat)
    floor["output"], _ = _best(lambda: row(lev, f, model, topo.triangles), repeat)
    # the matrices FiPy handed the solvers in the last step (and its right-hand sides)
    systems = {"force_balance": fb.solver, "myosin": st.transport.myosin_solver, "actin": st.transport.actin_solver}
    for name, solver in systems.items():
        L = solver.matrix.matrix.tocsr()
        b = np.asarray(solver.RHSvector, float)
        if name == "force_balance" and fb.solver.rigid:
            pins = fb.solver.pins
            A = _add_to_diagonal(L, pins, -1.0)
            vol2 = np.r_[lev.geom.volumes, lev.geom.volumes]
            b = np.column_stack([b, -vol2 * rigid_modes(lev.geom)[:, 2]])   # the load and the rotation columns
        else:
            A = L
        t = time.perf_counter()
        lu = spla.splu(A.tocsc(), **LU_OPTIONS)
        factor[name] = 1e3 * (time.perf_counter() - t)
        fill[name] = int(lu.L.nnz + lu.U.nnz)
        floor[f"solve_{name}"], _ = _best(lambda: A @ lu.solve(b), repeat)
    total = sum(floor.values())
    return {"cells": int(topo.n_cells), "steps": steps, "ms_per_step": step_ms, "split_ms_per_step": split,
            "floor_ms": floor, "floor_total_ms": total, "multiple_of_floor": step_ms / total,
            "lu_fill_nnz": fill, "lu_factorisation_ms": factor,
            "peak_rss_run_mb": peak_run, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "rss_before_mesh_mb": rss0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000, 50000, 100000])
    ap.add_argument("--steps", type=int, default=None, help="timed steps per size (default: 100 at 1k ... 10 at 100k)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)   # internal: one size, JSON to stdout
    a = ap.parse_args(argv)
    if a.one:
        steps = a.steps or max(10, int(100 * (1000 / a.one) ** 0.5))
        print(json.dumps(one_size(a.one, steps, a.repeat)))
        return 0
    rows = []
    for n in a.sizes:
        cmd = [sys.executable, __file__, "--one", str(n), "--repeat", str(a.repeat)] + (["--steps", str(a.steps)] if a.steps else [])
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1])
        r["memory_per_cell_kb"] = 1024 * (r["peak_rss_run_mb"] - r["rss_before_mesh_mb"]) / r["cells"]
        rows.append(r)
        fl = r["floor_ms"]
        print(f"{r['cells']:>7} cells: step {r['ms_per_step']:.1f} ms (" +
              ", ".join(f"{k} {v:.1f}" for k, v in r["split_ms_per_step"].items()) +
              f"); floor {r['floor_total_ms']:.1f} ms (" + ", ".join(f"{k} {v:.1f}" for k, v in fl.items()) +
              f"); {r['multiple_of_floor']:.2f} x floor; run's peak {r['peak_rss_run_mb']:.0f} MB, "
              f"{r['memory_per_cell_kb']:.1f} kB/cell", flush=True)
    growth = [(b["ms_per_step"] / a_["ms_per_step"]) ** (1 / __import__("math").log2(b["cells"] / a_["cells"]))
              for a_, b in zip(rows, rows[1:])]
    out = {"command": "python benchmarks/floor.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "machine": platform.machine(),
           "python": platform.python_version(), "load_average": os.getloadavg(),
           "blas_threads": {k: os.environ.get(k, "") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
           "rows": rows, "growth_per_doubling": growth}
    write_json(out, a.out)
    print("growth per doubling:", ", ".join(f"{x:.2f}" for x in growth), f"; written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
