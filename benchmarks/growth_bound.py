"""Where the growth bound of `fvcell.adaptive` (τ g'(ρa)ρcyt ≤ GROWTH_STEP) spends the default
run's steps, and which of them the accuracy needs; not a test.

    fvcell run --dt 2.5e-4 --every 100000 --out runs/ref-2.5e-4        # the reference (~15 min)
    python benchmarks/growth_bound.py windows --ref runs/ref-2.5e-4 [--windows 0:4 0:3.6 3.3:3.6]
    fvcell run --rtol 1e-3 --dt-max 2e-2 --scheme sbdf2-newton --out runs/recipe   # fields every 100 steps
    python benchmarks/growth_bound.py spectrum runs/recipe

Runs the README's recipe (`--rtol 1e-3 --dt-max 2e-2 --scheme sbdf2-newton`, paper-uniform, 4911
cells, T = 4) once per window lo:hi, with the bound applied only while lo ≤ t ≤ hi (0:4 is the
code as it is). Per run: the steps, the run's wall time (no files written), the largest relative deviation of the area
and of the actin mass from the reference over t, the area peak, and per phase of t the steps and
how many the bound set, with the cells that grow (g'ρcyt > e: their count, ρa range and distance
from the centroid, at the phase's last step). The machine may be shared: the wall times are for
orientation only.

`spectrum`: at each field frame of a run, the largest local rate g'ρcyt − e (what the bound reads,
less the decay) against the three largest eigenvalues of the linearised actin kinetics with diffusion
and the G-actin pool, J = V⁻¹K_d + diag(g'ρcyt − e) − g(ρa) Vᵀ/|Ω| (eqs 2.4c, 3.1b; mesh motion left
out), by shift-invert ARPACK (Sherman–Morrison for the rank-one pool): the rate at which
perturbations of the discrete state actually grow. Both write into docs/performance/growth-bound.json.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "docs" / "performance" / "growth-bound.json"
PHASES = (0.0, 0.1, 3.0, 3.45, 3.55, 3.7, 4.0)


def growing(stepper):
    """(count, ρa range, radius range) of the cells where g'(ρa)ρcyt > e."""
    from fvcell.kinetics import newton_rate, rho_cyt

    lev, m = stepper.level, stepper.model
    V, c = lev.geom.volumes, lev.geom.centres
    k = newton_rate(lev.rho_a, rho_cyt(V @ lev.rho_a, V.sum(), m.rho_tot), m)
    g = k > m.e
    if not g.any():
        return 0, None, None
    r = np.hypot(*(c - np.average(c, axis=0, weights=V)).T)[g]
    return int(g.sum()), [float(lev.rho_a[g].min()), float(lev.rho_a[g].max())], [float(r.min()), float(r.max())]


def run(lo, hi, ref):
    import fvcell.adaptive as adaptive
    import fvcell
    from fvcell.kinetics import growth_rate, rho_cyt

    steps, orig, bound = [], adaptive.advance, adaptive.GROWTH_STEP

    def advance(stepper, controller, stops):
        lev, m = stepper.level, stepper.model
        on = lo <= lev.t <= hi
        adaptive.GROWTH_STEP = bound if on else math.inf
        mu = growth_rate(lev.rho_a, rho_cyt(lev.geom.volumes @ lev.rho_a, lev.geom.volumes.sum(), m.rho_tot), m)
        new = orig(stepper, controller, stops)
        dt = new.t - lev.t
        steps.append((new.t, dt, bool(on and mu > 0 and dt >= 0.999 * bound / mu), growing(stepper)))
        return new

    adaptive.advance = advance
    try:
        t0 = time.perf_counter()
        res = fvcell.run("paper-uniform", rtol=1e-3, dt_max=2e-2, scheme="sbdf2-newton", figures=False)
        wall = time.perf_counter() - t0
    finally:
        adaptive.advance, adaptive.GROWTH_STEP = orig, bound
    s = res.series
    t = np.asarray(s["t"])
    dev = {q: np.abs(np.asarray(s[q]) / np.interp(t, ref["t"], ref[q]) - 1) for q in ("area", "actin_mass")}
    err = {q: float(d.max()) for q, d in dev.items()}
    k = int(np.argmax(s["area"]))
    phases = []
    for a, b in zip(PHASES[:-1], PHASES[1:]):
        inside = [x for x in steps if a < x[0] <= b + 1e-12]
        span = (t > a) & (t <= b + 1e-12)
        phases.append(dict(t=[a, b], steps=len(inside), set_by_bound=sum(x[2] for x in inside),
                           max_rel_error={q: float(d[span].max()) for q, d in dev.items()},
                           growing_at_end=dict(zip(("cells", "rho_a", "radius"), inside[-1][3])) if inside else None))
    return dict(window=[lo, hi], steps=len(steps), run_seconds=wall, max_rel_error=err,
                peak=[float(s["t"][k]), float(s["area"][k])], phases=phases)


def spectrum(run_dir) -> list:
    """[{step, t, local rate, growing cells, eigenvalues}] per field frame of the run in `run_dir`."""
    import meshio
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from fvcell.geometry import Topology, geometry
    from fvcell.kinetics import newton_rate, rho_cyt
    from fvcell.parameters import Model
    from fvcell.schemes import feedback
    from fvcell.terms import diffusion_matrix

    run = json.loads((Path(run_dir) / "run.json").read_text())
    m = Model(**{k: v for k, v in run["parameters"]["model"].items()})
    t_of = np.genfromtxt(Path(run_dir) / "series.csv", delimiter=",", names=True)["t"]
    topo, out = None, []
    for f in sorted((Path(run_dir) / "fields").glob("*.vtu")):
        mesh = meshio.read(f)
        tri = mesh.cells_dict["triangle"].astype(np.int64)
        topo = topo or Topology.from_triangles(tri)
        g = geometry(topo, mesh.points[:, :2])
        ra, V = mesh.cell_data["rho_a"][0], g.volumes
        rate = newton_rate(ra, rho_cyt(V @ ra, V.sum(), m.rho_tot), m) - m.e
        J = (sp.diags(1 / V) @ diffusion_matrix(g, np.full(topo.n_faces, m.d)) + sp.diags(rate)).tocsc()
        u = feedback(ra, m) / V.sum()  # J_full = J − u Vᵀ
        sigma = float(rate.max()) + 1.0
        lu = spla.splu((J - sigma * sp.identity(len(V), format="csc")).tocsc())
        z = lu.solve(u)

        def inverse(x, lu=lu, z=z, V=V):
            y = lu.solve(x)
            return y + z * (V @ y) / (1 - V @ z)

        mu = spla.eigs(spla.LinearOperator(J.shape, matvec=inverse, dtype=float), k=3, which="LM",
                       return_eigenvectors=False)
        n = int(f.stem.split("_")[-1])
        out.append(dict(step=n, t=float(t_of[n]), largest_local_rate=float(rate.max()), growing_cells=int((rate > 0).sum()),
                        eigenvalues=[float(x) for x in np.sort((sigma + 1 / mu).real)[::-1]]))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("windows", help="the recipe with the bound applied only in windows of t")
    w.add_argument("--ref", required=True, help="folder of a fixed-step reference run of paper-uniform (its series.csv)")
    w.add_argument("--windows", nargs="+", default=["0:4", "0:3.6", "3.3:3.6"], help="lo:hi, the bound's window in t")
    sp_ = sub.add_parser("spectrum", help="local rate against the eigenvalues of the linearised kinetics, per frame")
    sp_.add_argument("run", help="a run folder with fields/*.vtu")
    for p in (w, sp_):
        p.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    path = Path(a.out)
    out = json.loads(path.read_text()) if path.exists() else {}
    if a.cmd == "spectrum":
        out["spectrum"] = dict(run=json.loads((Path(a.run) / "run.json").read_text()).get("command"), frames=spectrum(a.run))
        for fr in out["spectrum"]["frames"]:
            print(f"step {fr['step']:4d}, t = {fr['t']:.3f}: largest local rate {fr['largest_local_rate']:7.1f} "
                  f"({fr['growing_cells']} cells > 0), largest eigenvalues {np.round(fr['eigenvalues'], 2)}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1))
        print(f"written to {path}")
        return
    ref = np.genfromtxt(Path(a.ref) / "series.csv", delimiter=",", names=True)
    out.update(reference=json.loads((Path(a.ref) / "run.json").read_text()).get("command"), runs=[])
    for w in a.windows:
        lo, hi = (float(x) for x in w.split(":"))
        r = run(lo, hi, ref)
        out["runs"].append(r)
        print(f"bound in [{lo:g}, {hi:g}]: {r['steps']} steps, run {r['run_seconds']:.1f} s, area error "
              f"{r['max_rel_error']['area']:.3g}, actin-mass error {r['max_rel_error']['actin_mass']:.3g}, "
              f"peak t = {r['peak'][0]:.4f}", flush=True)
        for p in r["phases"]:
            e = p["max_rel_error"]
            print(f"   t in {p['t']}: {p['steps']} steps, {p['set_by_bound']} set by the bound, errors {e['area']:.3g} "
                  f"(area), {e['actin_mass']:.3g} (actin mass); growing at the end: {p['growing_at_end']}", flush=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1))
    print(f"written to {path}")


if __name__ == "__main__":
    main()
