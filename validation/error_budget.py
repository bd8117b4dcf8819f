"""Where fvcell's area error starts: the budget of the area rate dA/dt at t = 0 against the exact
solution (issue 33).

    python -m validation error-budget [--sizes 1000 2000 5000 10000 20000] [--out docs/validation]
        [--runs CELLS...] [--spread CELLS...] [--reuse-runs docs/validation/error-budget.json]

For uniform ρa = ρm = 1 on the unit disk (ξ = 0) the force balance has the exact radial solution
β = u(r) e_r of `analytic.radial_velocity` (linear inside the ring r = l, A r + B/r outside, a kink
at r = l from the jump of f = δ η2 ρa − η1 ρm). The mesh moves its vertices with v = P β (P the
cell-to-vertex weighted least-squares planes, split at the ring, `stress.split_weights`), so the
polygon's area changes at the rate

    Ȧ(v) = Σ_boundary faces |f| n·(v_a + v_b)/2        (exact for a polygon whose vertices move with v).

Against Ȧ(β_exact at the vertices) = 2 u(1) A_polygon, the relative error splits exactly into
- reconstruction: Ȧ(P β_exact(centres)) − Ȧ(β_exact(vertices)), P applied to the exact cell values
  (the boundary vertices' one-sided planes missing the curvature of A r + B/r);
- solve: Ȧ(P (β − β_exact(centres))), the cell-centred solution's error as P carries it. With
  δ ≡ 1 (no ring) the exact β is linear and the discrete one equals it to round-off (reported), so
  this share is the active stress's jump at r = l;
and the polygon itself: 2 u(1) A_polygon against the circle's 2π u(1) (a factor that cancels in
A(t)/A(0)). Also the velocity error at t = 0 (relative, volume-weighted L2 at the cell centres),
beside the FEM reference's on its own mesh of the same size (`fem_velocity_l2`) and fvcell's with the
ring's vertices moved to the radius at which the ring polygon holds the disk's area
(`ring_at_area_radius`, a what-if).

What a run does by default since 2026-12-24, `boundary_velocity=quadratic` (`fvcell.boundary_rows`):
the boundary vertices' values from a weighted least-squares quadratic through the cells within two
rings of the vertex, exact for quadratic fields, in place of P's rows for the vertex motion only
(`--set boundary_velocity=plane` keeps P's rows). With
--runs, both through whole runs: the largest difference of A(t)/A(0) over t ≤ 1 between fvcell at
the paper's fixed step τ = 1e-3 (P's rows; the quadratic rows) and the FEM reference at its finest
level of `validation refine` (16k triangles, τ = 5e-4; taken from results/validation/runs when
that run is there, else run and kept there), for both scenes and both loads. With --spread, the
polarized scene at several sizes close together: its front (width 0.02, under-resolved below ~50k
cells) meets each mesh differently, so the error at one size is partly chance; the spread and the
median over the sizes say what a single mesh cannot. Writes error-budget.md and error-budget.json
to --out. --reuse-runs computes the t = 0 part again and keeps a saved JSON's whole runs (minutes
against ~40 min), naming the command and code version they came from.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "docs" / "validation"
LOADS = ("total-stress", "paper-weak-form")


def add_arguments(p):
    p.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000, 20000])
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--runs", type=int, nargs="*", default=None, metavar="CELLS",
                   help="also whole runs with both boundary velocities at these fvcell sizes (no sizes: 5000)")
    p.add_argument("--spread", type=int, nargs="*", default=None, metavar="CELLS",
                   help="also the polarized scene's whole runs at these sizes (close together: the spread over meshes)")
    p.add_argument("--workers", type=int, default=2, help="processes for the runs (default 2)")
    p.add_argument("--reuse-runs", type=Path, default=None, metavar="JSON",
                   help="compute the t = 0 budget again, and take the whole runs (--runs, --spread) from this saved "
                        "error-budget.json with their own command and code version")
    p.add_argument("--render", type=Path, default=None, metavar="JSON",
                   help="only write the report again from a saved error-budget.json (no computing)")


def budget(cells: int, load: str, *, no_ring: bool = False) -> dict:
    """The t = 0 budget at `cells` for `load` (no_ring: δ ≡ 1, the check that the discrete solution
    is exact when the exact one is linear)."""
    from fvcell.boundary_rows import BoundaryQuadratic
    from fvcell.force_balance import ForceBalance, periphery
    from fvcell.fvmesh import FVMesh
    from fvcell.geometry import Topology, stencil_matrix
    from fvcell.mesh import disk_mesh
    from fvcell.parameters import Model

    d = disk_mesh(cells, l=0.8)
    topo = Topology.from_triangles(d.triangles)
    mesh = FVMesh(d.points, d.triangles, topo=topo)
    g = mesh.geom
    m = Model(load=load, l=0.8)
    delta = np.ones(topo.n_cells) if no_ring else periphery(g.centres, m.l)
    one = np.ones(topo.n_cells)
    fbal = ForceBalance(mesh, m, delta, boundary="plane")
    v = fbal.solve(one, one)
    P = stencil_matrix(topo, fbal.stress.weights(g))

    exact = exact_velocity(m, no_ring)
    bc, bv = exact(g.centres), exact(d.points)

    def rate(V):
        return area_rate(g, V)

    r_exact = rate(bv)
    u1 = float(exact(np.array([[1.0, 0.0]]))[0, 0])
    q = BoundaryQuadratic.of(topo)
    wq = q.weights(d.points, g.centres)

    def quadratic(V, cell_values):   # P's vertex values with the boundary rows the quadratic's
        V = V.copy()
        V[q.vertices] = q.apply(wq, cell_values)
        return V

    vq = ForceBalance(mesh, m, delta, boundary="quadratic").solve(one, one)   # the run's own option
    l2 = centre_l2(g.volumes, v.beta, bc)
    # (the boundary rows change the vertex values only: the cell-centre error is the same with them)
    out = {} if no_ring else {"fem_velocity_l2": fem_velocity_l2(cells, m, exact),
                              **ring_at_area_radius(d, topo, m, exact)}
    return {"cells": int(topo.n_cells), "load": load, "no_ring": no_ring, "velocity_l2": l2, **out,
            "area_rate": (rate(v.vertex) - r_exact) / r_exact,
            "reconstruction": (rate(P @ bc) - r_exact) / r_exact,
            "solve": rate(P @ (v.beta - bc)) / r_exact,
            "polygon_vs_circle": (r_exact - 2 * np.pi * u1) / (2 * np.pi * u1),
            "quadratic_area_rate": (rate(vq.vertex) - r_exact) / r_exact,
            "quadratic_reconstruction": (rate(quadratic(P @ bc, bc)) - r_exact) / r_exact}


def exact_velocity(model, no_ring: bool = False):
    """x (n, 2) -> the exact β at x for uniform ρa = ρm = 1 (`analytic.radial_velocity`); no_ring:
    δ ≡ 1, f uniform and no line force, u = F_b r / 2 (F_b = f(1) for total-stress)."""
    from .analytic import radial_loads, radial_velocity

    def exact(x):
        r = np.hypot(x[:, 0], x[:, 1])
        u = radial_velocity(r, 1.0, 1.0, model) if not no_ring else radial_loads(1.0, 1.0, model)[1] * r / 2
        return (u / np.where(r > 0, r, 1.0))[:, None] * x

    return exact


def centre_l2(volumes, beta, exact) -> float:
    """Relative volume-weighted L2 error of the velocities `beta` (Nc, 2) at the cell centres."""
    w = np.asarray(volumes)[:, None]
    return float(np.sqrt(np.sum(w * (beta - exact) ** 2) / np.sum(w * exact ** 2)))


def fem_velocity_l2(cells: int, model, exact) -> float:
    """The same t = 0 velocity error for the FEM reference (P1, `validation.reference`) on its own
    disk mesh of about `cells` triangles (its ring r = l also a chain of edges): the P1 velocity at
    the triangle centroids against `exact` there, weighted by the areas. What "as accurate per
    triangle as P1 FEM" asks of fvcell's velocity."""
    from .reference.assembly import P1Space
    from .reference.force import solve_velocity
    from .reference.mesh import disk_mesh as fem_disk
    from .reference.solver import periphery as fem_periphery

    d = fem_disk(cells, model.l)
    space = P1Space(d.triangles, len(d.points))
    one = np.ones(len(d.points))
    beta = solve_velocity(d.points, d.triangles, one, one, fem_periphery(space, d.points, model.l), model)[0]
    centres = d.points[d.triangles].mean(1)
    return centre_l2(space.geometry(d.points).area, beta[d.triangles].mean(1), exact(centres))


def area_rate(g, V) -> float:
    """Ȧ of the polygon of the geometry `g` when its vertices move with V (Nv, 2): Σ over the
    boundary faces of |f| n·(v_a + v_b)/2, exact for a polygon."""
    bf = np.flatnonzero(g.topo.right < 0)
    return float(np.sum(g.lengths[bf] * np.sum(g.normals[bf] * 0.5 * (V[g.a[bf]] + V[g.b[bf]]), 1)))


def ring_moved(d, c: float = 1.0):
    """The DiskMesh `d` with its ring's vertices at radius l (1 + c (√(θ/sin θ) − 1)), θ = 2π/n_ring:
    c = 1 puts them where the ring polygon's area is π l²."""
    from dataclasses import replace

    theta = 2 * np.pi / len(d.ring)
    p = d.points.copy()
    p[d.ring] *= 1.0 + c * (np.sqrt(theta / np.sin(theta)) - 1.0)
    return replace(d, points=p)


def ring_at_area_radius(d, topo, model, exact, c: float = 1.0) -> dict:
    """What-if: fvcell's t = 0 velocity error and dA/dt(0) (the run's quadratic boundary rows) with
    the ring's vertices moved out to the radius at which the ring polygon's area is π l²,
    l √(θ/sin θ) with θ = 2π/n_ring (the mesh made by `disk_mesh` has them on r = l, its chords
    inside the circle); `exact(x)` the exact velocity at the points x. dA/dt(0) relative to the
    moved polygon's exact rate, as `area_rate` is. `c` scales the move (`ring_moved`)."""
    from fvcell.force_balance import ForceBalance, periphery
    from fvcell.fvmesh import FVMesh

    p = ring_moved(d, c).points
    mesh = FVMesh(p, d.triangles, topo=topo)
    g = mesh.geom
    one = np.ones(topo.n_cells)
    v = ForceBalance(mesh, model, periphery(g.centres, model.l), boundary="quadratic").solve(one, one)
    r_exact = area_rate(g, exact(p))
    return {"ring_moved_velocity_l2": centre_l2(g.volumes, v.beta, exact(g.centres)),
            "ring_moved_area_rate": (area_rate(g, v.vertex) - r_exact) / r_exact}


RUN_CASES = (("paper-uniform", "total-stress", 1.0), ("paper-uniform", "paper-weak-form", 1.0),
             ("paper-polarized", "total-stress", 2.0), ("paper-polarized", "paper-weak-form", 2.0))
# (scene, load, the reference's t_end: refine's); compared over t <= 1


VARIANTS = {"P": "plane", "quadratic": "quadratic"}   # name -> Numerics.boundary_velocity
SPREAD_CASE = ("paper-polarized", "total-stress", 2.0)


def _whatif_job(scene, load, cells, boundary):
    """(t, area, triangles) of one fvcell run at τ = 1e-3, T = 1, its boundary vertices moving with
    `boundary` (Numerics.boundary_velocity: "plane", P's rows, or "quadratic")."""
    from .compare import run_method, scene_params

    p = scene_params(scene, overrides=dict(load=load, cells=cells, dt=1e-3, t_end=1.0, boundary_velocity=boundary))
    r = run_method("fv", scene, p)
    return np.asarray(r.series["t"]), np.asarray(r.series["area"]), r.n_cells


def reference_errors(scene, load, t_ref, runs_dir=None):
    """(errors, FEM 5k's errors, the finest level's own error) for `scene`, `load`: errors(t, a) is
    the largest |A(t)/A(0) − A_ref(t)/A_ref(0)| over t ≤ 1 against two references, refine's finest
    FEM level (16k, τ = 5e-4) and the Richardson extrapolation of its two finest levels (4k at
    τ = 1e-3 and 16k at τ = 5e-4; h² and τ² both fall 4× a level: A∞ ≈ A16 + (A16 − A4)/3), as
    a pair. Their difference is the finest level's own error, below which a comparison says
    nothing. The FEM runs are taken from `runs_dir` (results/validation/runs) or run and kept there."""
    from .compare import get_run, scene_params

    runs_dir = Path(runs_dir) if runs_dir else Path(__file__).resolve().parents[1] / "results" / "validation" / "runs"

    def fem(cells, dt):
        r = get_run("fem", scene, scene_params(scene, overrides=dict(load=load, cells=cells, dt=dt, t_end=t_ref)),
                    runs_dir=runs_dir, reuse=True)
        return np.asarray(r.series["t"]), np.asarray(r.series["area"])

    (t16, a16), (t4, a4) = fem(16000, 5e-4), fem(4000, 1e-3)

    def errors(t, a):
        keep = t <= 1.0 + 1e-12
        t, rel = t[keep], a[keep] / a[0]
        r16 = np.interp(t, t16, a16) / a16[0]
        r4 = np.interp(t, t4, a4) / a4[0]
        rich = r16 + (r16 - r4) / 3.0
        return float(np.max(np.abs(rel - r16))), float(np.max(np.abs(rel - rich)))

    return errors, errors(*fem(5000, 1e-3)), errors(t16, a16)[1]


def run_whatif(sizes, runs_dir=None, workers: int = 2, cases=None) -> list:
    """Area error over t <= 1 (`reference_errors`), fvcell with P's and with the quadratic boundary
    rows at each size of `sizes`, and the FEM run at 5k. fvcell's runs go to a local pool of
    `workers` processes."""
    from fvcell.pool import SingleThreadPool

    pool = SingleThreadPool(workers)
    try:
        cases = tuple(cases or RUN_CASES)
        futures = {(c, n, v): pool.submit(_whatif_job, *c[:2], n, b) for c in cases for n in sizes
                   for v, b in VARIANTS.items()}
        out = []
        for scene, load, t_ref in cases:
            errors, fem5, own = reference_errors(scene, load, t_ref, runs_dir)
            for n in sizes:
                row = {"scene": scene, "load": load, "cells_target": n, "fem_5k": fem5, "reference_own_error": own}
                for name in VARIANTS:
                    t, a, row["cells"] = futures[((scene, load, t_ref), n, name)].result()
                    row[name] = errors(t, a)
                out.append(row)
                print(f"{scene} {load} {row['cells']}: area error against FEM 16k / Richardson: " +
                      ", ".join(f"{v} {row[v][0]:.2e} / {row[v][1]:.2e}" for v in VARIANTS), flush=True)
    finally:
        pool.shutdown()
    return out


def order(rows, key):
    """Fitted order in h = Nc^(-1/2) of |rows[key]|."""
    h = np.array([r["cells"] for r in rows], float) ** -0.5
    return float(np.polyfit(np.log(h), np.log(np.abs([r[key] for r in rows])), 1)[0])


def groups(sizes, ratio=1.5) -> list:
    """`sizes` sorted into groups of sizes within `ratio` of the group's smallest."""
    out = []
    for n in sorted(sizes):
        if out and n <= ratio * out[-1][0]:
            out[-1].append(n)
        else:
            out.append([n])
    return out


VELOCITY_NOTE = ("The velocity error at t = 0 against P1 FEM on its own mesh of the same size (the reference's "
                 "`disk_mesh`, its ring also a chain of edges; its velocity at the triangle centroids, area-weighted, "
                 "as fvcell's at the cell centres), and fvcell on the same mesh with the ring's vertices moved out "
                 "to the radius l √(θ/sin θ), θ = 2π/n_ring, at which the ring polygon's area is π l² (a what-if: "
                 "the runs' meshes keep them on r = l).")


def render(data) -> str:
    """The report (markdown) of `data`, the dict `main` computes and saves as error-budget.json:
    rows, no_ring, runs, spread and meta (command, seconds, code)."""
    rows, checks, runs, spread, meta = data["rows"], data["no_ring"], data["runs"], data["spread"], data["meta"]
    lines = ["# The area rate at t = 0: where the error starts", "",
             f"`{meta['command']}` ({meta['seconds']:.0f} s). {meta['code']} How the split is made: the module's "
             "docstring (`validation/error_budget.py`)." + (f" The whole runs below are those of {meta['runs_from']}."
                                                            if meta.get("runs_from") else "")
             + (f" {meta['rendered']}" if meta.get("rendered") else ""), "",
             "Uniform ρa = ρm = 1, l = 0.8, the exact radial solution. Relative errors; the area rate's error is the sum "
             "of the reconstruction's and the solve's shares (exactly).", ""]
    for load in LOADS:
        sel = [r for r in rows if r["load"] == load]
        lines += [f"## {load}", "",
                  "| cells | velocity L2 | dA/dt(0) | = reconstruction | + solve | polygon vs circle | quadratic boundary rows: dA/dt(0) | (their reconstruction) |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in sel:
            lines.append(f"| {r['cells']} | {r['velocity_l2']:.2e} | {r['area_rate']:+.2e} | {r['reconstruction']:+.2e} | "
                         f"{r['solve']:+.2e} | {r['polygon_vs_circle']:+.1e} | {r['quadratic_area_rate']:+.2e} | "
                         f"{r['quadratic_reconstruction']:+.2e} |")
        if len(sel) > 1:
            lines += ["", f"Fitted orders: velocity L2 {order(sel, 'velocity_l2'):.2f}, dA/dt(0) {order(sel, 'area_rate'):.2f}, "
                          f"reconstruction {order(sel, 'reconstruction'):.2f}, solve {order(sel, 'solve'):.2f}; "
                          f"with the quadratic rows dA/dt(0) {order(sel, 'quadratic_area_rate'):.2f}.", ""]
        if sel and "fem_velocity_l2" in sel[0]:
            lines += [VELOCITY_NOTE, "", "| cells | fvcell velocity L2 | FEM P1, same size | fvcell ÷ FEM | "
                      "ring at the area radius: velocity L2 | its dA/dt(0) (quadratic rows) |", "|---|---|---|---|---|---|"]
            lines += [f"| {r['cells']} | {r['velocity_l2']:.2e} | {r['fem_velocity_l2']:.2e} | "
                      f"{r['velocity_l2'] / r['fem_velocity_l2']:.2f} | {r['ring_moved_velocity_l2']:.2e} | "
                      f"{r['ring_moved_area_rate']:+.2e} |" for r in sel]
            if len(sel) > 1:
                lines += ["", f"Fitted orders: FEM {order(sel, 'fem_velocity_l2'):.2f}, the moved ring "
                              f"{order(sel, 'ring_moved_velocity_l2'):.2f}.", ""]
    lines += ["## Check: no ring (δ ≡ 1, the exact β linear)", "",
              "| load | cells | velocity L2 | dA/dt(0) |", "|---|---|---|---|"]
    lines += [f"| {c['load']} | {c['cells']} | {c['velocity_l2']:.1e} | {c['area_rate']:+.1e} |" for c in checks]
    head = ("| scene | load | cells | fvcell, P's rows (`plane`) | fvcell, quadratic boundary rows (the default) | FEM 5k, τ = 1e-3 | "
            "the 16k level's own error |", "|---|---|---|---|---|---|---|")

    def table(rs):
        return [f"| {r['scene']} | {r['load']} | {r['cells']} | " + " | ".join(f"{r[v][0]:.2e} / {r[v][1]:.2e}" for v in VARIANTS)
                + f" | {r['fem_5k'][0]:.2e} / {r['fem_5k'][1]:.2e} | {r['reference_own_error']:.1e} |" for r in rs]

    def fitted(sc, ld, v):
        return order([dict(cells=r["cells"], e=r[v][1]) for r in runs if r["scene"] == sc and r["load"] == ld], "e")

    if runs:
        lines += ["", "## Through whole runs: the area error over t ≤ 1 (`--runs`)", "",
                  "fvcell at τ = 1e-3 (2-SBDF), ε = 0.01 as in the refinement study, with P's rows and with "
                  "`--set boundary_velocity=quadratic`: the largest "
                  "|A(t)/A(0) − A_ref(t)/A_ref(0)| over t ≤ 1 against the FEM reference's finest level (16k triangles, "
                  "τ = 5e-4) / against the Richardson extrapolation of its levels 4k (τ = 1e-3) and 16k. "
                  "The finest level's own error (its distance to the extrapolation) is given per scene: "
                  "differences below it are not resolved.", "", *head]
        lines += table(runs)
        cases = list(dict.fromkeys((r["scene"], r["load"]) for r in runs))   # in the runs' order
        lines += ["", "Fitted orders in h over the sizes, against the Richardson reference: " + "; ".join(
            f"{sc} {ld}: P {fitted(sc, ld, 'P'):.2f}, quadratic {fitted(sc, ld, 'quadratic'):.2f}" for sc, ld in cases)
            + " (the polarized rows are pre-asymptotic: see the spread below)."]
    if spread:
        lines += ["", "## The polarized scene over meshes close in size (`--spread`)", "",
                  "The polarized front (width 0.02) is narrower than a cell below ~50k cells, so how it meets the "
                  "boundary differs from mesh to mesh, and so does the area error, by a factor of up to 4 between "
                  "meshes 5 % apart. One mesh per size cannot rank two methods there; the median over several can.", "",
                  *head]
        lines += table(spread)
        by = {r["cells_target"]: r for r in spread}
        lines += ["", "Median against the Richardson reference over each group of sizes: " + "; ".join(
            f"{g[0]}–{g[-1]} cells: " + ", ".join(f"{v} {np.median([by[n][v][1] for n in g]):.2e}" for v in VARIANTS)
            for g in groups(by)) + "."]
    return "\n".join(lines) + "\n"


def main(args, argv=None) -> int:
    from .docs import code_version

    if args.render:   # the report again from a saved JSON (its numbers and provenance unchanged)
        data = json.loads(Path(args.render).read_text())
        data["meta"]["rendered"] = f"(This page written again from error-budget.json. {code_version()})"
        md = render(data)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "error-budget.md").write_text(md)
        print(md)
        return 0
    t0 = time.perf_counter()
    rows = [budget(n, load) for load in LOADS for n in args.sizes]
    checks = [budget(args.sizes[0], "total-stress", no_ring=True)]   # (paper-weak-form without a ring: β = 0)
    runs = run_whatif(args.runs or [5000], workers=args.workers) if args.runs is not None else []
    spread = run_whatif(args.spread, workers=args.workers, cases=(SPREAD_CASE,)) if args.spread else []
    meta = {"command": f"python -m validation {' '.join(argv if argv is not None else sys.argv[1:])}",
            "seconds": time.perf_counter() - t0, "code": code_version()}
    if args.reuse_runs:
        old = json.loads(Path(args.reuse_runs).read_text())
        runs, spread = runs or old["runs"], spread or old["spread"]
        m0 = old["meta"]
        kept = m0.get("runs_from", f"`{m0['command']}` ({m0['seconds']:.0f} s; {m0['code'].removeprefix('Code: ').rstrip('.')})")
        meta["runs_from"] = kept
    data = {"rows": rows, "no_ring": checks, "runs": runs, "spread": spread, "meta": meta}
    md = render(data)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "error-budget.md").write_text(md)
    (args.out / "error-budget.json").write_text(json.dumps(data, indent=1))
    print(md)
    return 0
