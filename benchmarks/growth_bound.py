"""Where the growth bound of `fvcell.adaptive` (τ g'(ρa)ρcyt ≤ GROWTH_STEP) spends the default
run's steps, and which of them the accuracy needs; not a test.

    fvcell run --dt 2.5e-4 --every 100000 --out runs/ref-2.5e-4        # the reference (~15 min)
    python benchmarks/growth_bound.py --ref runs/ref-2.5e-4 [--windows 0:4 0:3.6 3.3:3.6]

Runs the README's recipe (`--rtol 1e-3 --dt-max 2e-2 --scheme sbdf2-newton`, paper-uniform, 4911
cells, T = 4) once per window lo:hi, with the bound applied only while lo ≤ t ≤ hi (0:4 is the
code as it is). Per run: the steps, the run's wall time (no files written), the largest relative deviation of the area
and of the actin mass from the reference over t, the area peak, and per phase of t the steps and
how many the bound set, with the cells that grow (g'ρcyt > e: their count, ρa range and distance
from the centroid, at the phase's last step). Writes docs/performance/growth-bound.json.
The machine may be shared: the wall times are for orientation only.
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", required=True, help="folder of a fixed-step reference run of paper-uniform (its series.csv)")
    ap.add_argument("--windows", nargs="+", default=["0:4", "0:3.6", "3.3:3.6"], help="lo:hi, the bound's window in t")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    ref = np.genfromtxt(Path(a.ref) / "series.csv", delimiter=",", names=True)
    out = dict(reference=json.loads((Path(a.ref) / "run.json").read_text()).get("command"), runs=[])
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
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(out, indent=1))
    print(f"written to {a.out}")


if __name__ == "__main__":
    main()
