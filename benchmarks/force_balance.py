"""Timing of the force-balance solves (fvcell.force_balance); not a test.

    python benchmarks/force_balance.py [--sizes 1000 5000 20000] [--fipy-sizes 1000 5000] [--steps 20]

For each mesh size: the loop's route (the FiPy equation eq_x & eq_y with fvcell's terms and the
ViscousLU solver) cold (assembly + SuperLU factorisation + solve, given a Geometry) and warm (a
moving-mesh sequence, x += τ P β with τ = 1e-3, reusing the kept factor), a breakdown
(assembly, interface weights, loads, factorisation, triangular solves), the alternatives measured
against it (deferred correction on the factored two-point part, with Richardson and with GMRES, to
ViscousLU's relative residual RTOL; the bordered matrix factorised directly with its dense rows), cProfile
top entries, and the stock-FiPy oracle's sweeps (count, time per sweep, FiPy's matrix build per sweep).
Writes results/benchmarks/force_balance.json. The machine may be shared: every time is the minimum
over repeats, and the load average is recorded.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fvcell import force_balance as fb
from fvcell.fvmesh import FVMesh
from fvcell.geometry import Topology, geometry
from fvcell.mesh import disk_mesh
from fvcell.parameters import Initial, Model
from fvcell.scenes import get_scene
from fvcell.solvers import LU_OPTIONS, RTOL, ViscousLU

OUT = Path(__file__).resolve().parents[1] / "results" / "benchmarks" / "force_balance.json"
MODEL = Model(load="paper-weak-form")


def best(fn, repeat=5):
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), float(np.median(ts)), out


def state(g):
    s, ini = get_scene("paper-polarized"), Initial()
    x, y = g.centres.T
    return s.rho_a0(x, y, ini), s.rho_m0(x, y, ini), fb.periphery(g.centres, MODEL.l)


def profile(fn, n=10, top=12):
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(n):
        fn()
    pr.disable()
    s = io.StringIO()
    pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(top)
    lines = [ln.strip() for ln in s.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.startswith("ncalls"))
    return lines[start:start + top + 1]


def two_point(topo, op, g, pins):
    """The pinned two-point part T̂ of K (what FiPy's implicit terms hold)."""
    fi, nc = op.fi, op.nc
    left, right = topo.left[fi], topo.right[fi]
    n = g.normals[fi]
    en, nx, ny = np.sum(g.e[fi] * n, 1), n[:, 0], n[:, 1]

    def block(a):
        w = g.lengths[fi] * a / en
        return sp.csr_matrix((np.r_[w, -w, -w, w], (np.r_[left, left, right, right], np.r_[left, right, left, right])),
                             shape=(nc, nc))

    T = sp.bmat([[block(2 * nx * nx + ny * ny), block(nx * ny)], [block(nx * ny), block(nx * nx + 2 * ny * ny)]])
    return (T + sp.diags(pins)).tocsc()


def deferred_correction(A, T, rhs, method):
    """Solve A X = rhs with the factor of T: Richardson (x += T⁻¹ r) or GMRES preconditioned by T⁻¹."""
    t0 = time.perf_counter()
    lu = spla.splu(T, **LU_OPTIONS)
    its, X = [], np.zeros_like(rhs)
    for k in range(rhs.shape[1]):
        b = rhs[:, k]
        if method == "richardson":
            x = lu.solve(b)
            for it in range(1, 2000):
                r = b - A @ x
                if np.linalg.norm(r) <= RTOL * np.linalg.norm(b):  # ViscousLU's criterion
                    break
                x += lu.solve(r)
            its.append(it)
        else:
            count = [0]
            x, info = spla.gmres(A, b, M=spla.LinearOperator(A.shape, lu.solve), rtol=RTOL, restart=100,
                                 maxiter=3, callback=lambda _r: count.__setitem__(0, count[0] + 1),
                                 callback_type="pr_norm")
            its.append(count[0])
        X[:, k] = x
    return time.perf_counter() - t0, its, X


def fast(n, steps):
    d = disk_mesh(n, l=MODEL.l)
    topo = Topology.from_triangles(d.triangles)
    g = geometry(topo, d.points)
    ra, rm, delta = state(g)
    t_op, _, op = best(lambda: fb.Operator(topo), 3)

    def cold():  # a fresh solver: factorise
        return fb.solve(topo, g, ra, rm, delta, MODEL)

    t_cold, med_cold, v = best(cold)
    w = fb.split_weights(topo, g, delta)[0]
    pin = np.zeros(2 * topo.n_cells)
    s0 = ViscousLU()
    fb.solve(topo, g, ra, rm, delta, MODEL, solver=s0)
    pin[s0.pins] = 1.0
    A = op.matrix(g, pin, w)
    R = fb.rigid_modes(g)
    rhs = np.column_stack([np.r_[v.load[:, 0], v.load[:, 1]], np.r_[g.volumes, g.volumes] * R[:, 2]])
    t_factor, _, lu = best(lambda: spla.splu(A, **LU_OPTIONS))
    parts = {
        "operator_build_once_s": t_op,
        "assembly_s": best(lambda: op.matrix(g, pin, w))[0],
        "interface_weights_s": best(lambda: fb.split_weights(topo, g, delta))[0],
        "loads_s": best(lambda: fb.loads(topo, g, fb.active_stress(ra, rm, delta, MODEL), MODEL.load))[0],
        "factorisation_s": t_factor,
        "triangular_solve_2rhs_s": best(lambda: lu.solve(rhs))[0],
        "matvec_2rhs_s": best(lambda: A @ rhs)[0],
        "factor_nnz": int(lu.L.nnz + lu.U.nnz), "matrix_nnz": int(A.nnz), "unknowns": int(A.shape[0]),
    }
    # alternatives, to the same backward error
    T = two_point(topo, op, g, pin)
    alt = {}
    for method in ("richardson", "gmres"):
        t, its, X = deferred_correction(A, T, rhs, method)
        ref = lu.solve(rhs)
        alt[f"deferred_correction_{method}"] = {"seconds": t, "iterations_per_rhs": its,
                                                "max_rel_diff_vs_direct": float(np.abs(X - ref).max() / np.abs(ref).max())}
    if n <= 5000:
        B = np.r_[g.volumes, g.volumes][:, None] * R
        Kb = sp.bmat([[A - sp.diags(pin), sp.csc_matrix(B)], [sp.csc_matrix(B.T), None]]).tocsc()
        tb, _, lub = best(lambda: spla.splu(Kb, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1), 2)
        alt["bordered_direct_factorisation"] = {"seconds": tb, "factor_nnz": int(lub.L.nnz + lub.U.nnz)}
    # warm: a moving mesh, the kept factor reused
    kept, pts, warm, its = ViscousLU(), d.points.copy(), [], []
    geoms = []
    for _ in range(steps):
        g1 = geometry(topo, pts)
        geoms.append(g1)
        vv = fb.solve(topo, g1, ra, rm, delta, MODEL, solver=kept)
        warm.append(vv.seconds)
        its.append(vv.iterations)
        pts = pts + 1e-3 * (g1.P @ vv.beta)
    prof_cold = profile(cold, 5)
    kept3 = ViscousLU()
    fb.solve(topo, geoms[0], ra, rm, delta, MODEL, solver=kept3)
    prof_warm = profile(lambda: [fb.solve(topo, gg, ra, rm, delta, MODEL, solver=kept3) for gg in geoms[1:]], 1)
    return {
        "cells": topo.n_cells,
        "cold_solve_s": {"min": t_cold, "median": med_cold},
        "warm_solve_s": {"min": float(np.min(warm[1:])), "median": float(np.median(warm[1:])),
                         "mean_including_refactorisations": float(np.mean(warm[1:]))},
        "warm_iterations": its, "warm_stats": kept.stats,
        "breakdown": parts, "alternatives": alt,
        "profile_cold_top": prof_cold, "profile_warm_top": prof_warm,
    }


def fipy(n):
    d = disk_mesh(n, l=MODEL.l)
    topo = Topology.from_triangles(d.triangles)
    g = geometry(topo, d.points)
    ra, rm, delta = state(g)
    mesh = FVMesh.from_disk(d)
    pr = cProfile.Profile()
    pr.enable()
    v = fb.solve_fipy(mesh, topo, g, ra, rm, delta, MODEL, tol=1e-10)
    pr.disable()
    st = pstats.Stats(pr).stats
    cum = {f"{k[0].split('site-packages/')[-1]}:{k[2]}": (val[1], val[3]) for k, val in st.items()}

    def per_call(key):
        hits = [c for name, c in cum.items() if name.endswith(key)]
        return hits[0][1] / hits[0][0] if hits else None

    ref = fb.solve(topo, g, ra, rm, delta, MODEL)
    return {"cells": topo.n_cells, "sweeps": v.iterations, "seconds_profiled": v.seconds,
            "seconds_per_sweep": v.seconds / v.iterations,
            "fipy_sweep_per_call_s": per_call("fipy/terms/term.py:sweep"),
            "fipy_build_matrix_per_sweep_s": per_call("fipy/terms/term.py:_prepareLinearSystem"),
            "fipy_lu_per_sweep_s": per_call("fipy/solvers/solver.py:_solve"),
            "max_rel_diff_vs_fast": float(np.abs(v.beta - ref.beta).max() / np.abs(ref.beta).max()),
            "residual": v.residual}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000])
    ap.add_argument("--fipy-sizes", type=int, nargs="*", default=[1000, 5000])
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args(argv)
    out = {"machine": {"cpus": os.cpu_count(), "loadavg_start": os.getloadavg()}, "model": MODEL.load,
           "scene": "paper-polarized", "fast": [], "fipy": []}
    for n in args.sizes:
        r = fast(n, args.steps)
        out["fast"].append(r)
        print(f"{r['cells']:6d} cells: cold {r['cold_solve_s']['min'] * 1e3:.1f} ms, warm {r['warm_solve_s']['median'] * 1e3:.1f} ms "
              f"(its {r['warm_iterations'][1:6]}...), factor {r['breakdown']['factorisation_s'] * 1e3:.1f} ms, "
              f"assembly {r['breakdown']['assembly_s'] * 1e3:.1f} ms; DC-GMRES "
              f"{r['alternatives']['deferred_correction_gmres']['seconds'] * 1e3:.0f} ms, DC-Richardson "
              f"{r['alternatives']['deferred_correction_richardson']['seconds'] * 1e3:.0f} ms", flush=True)
    for n in args.fipy_sizes:
        r = fipy(n)
        out["fipy"].append(r)
        print(f"FiPy {r['cells']:6d} cells: {r['sweeps']} sweeps, {r['seconds_per_sweep'] * 1e3:.1f} ms/sweep "
              f"(FiPy matrix build {r['fipy_build_matrix_per_sweep_s'] * 1e3:.1f} ms), diff vs fast {r['max_rel_diff_vs_fast']:.1e}",
              flush=True)
    out["machine"]["loadavg_end"] = os.getloadavg()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
