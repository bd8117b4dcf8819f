"""BiCGSTAB iterations a transport solve, with the warm start over the kept solutions and without it
(`solvers.jacobi_bicgstab`'s `kept`); not a test.

    python benchmarks/transport_iterations.py [--cells 5000 20000 100000] [--t-end 0.03] [--skip 10]
        [--adaptive] [--out results/benchmarks/transport_iterations.json]

Per size, two runs of the paper's scene through `fvcell.run`: as the code stands, and with `kept`
forced empty (the start is then FiPy's initial guess, the extrapolated level, as before b2a41bd).
Default: the paper's fixed step (τ = 1e-3, 2-SBDF) to t = 0.03, that is 30 steps, of which the first
`--skip` (10) are not counted (the warm start has fewer than five solutions to keep at first);
`--adaptive` runs `fvcell run`'s defaults (error-controlled steps, to the scene's T) instead. Counts every BiCGSTAB iteration (scipy's
callback) per system: myosin and actin (the solves under `transport.Transport`'s two steps) and the
growth bound's sweeps ("growth-rate estimate", which keep nothing). Iteration counts do not depend on the machine's speed.
"""
from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import fvcell
from fvcell import solvers, transport
from stamped import write_json

OUT = Path(__file__).resolve().parents[1] / "results" / "benchmarks" / "transport_iterations.json"


def count(cells: int, t_end: float | None, adaptive: bool, warm: bool, skip: int) -> dict:
    """{system: mean iterations a solve, solves} of one run (`warm`: the kept solutions used) over
    the solves after each system's first `skip`."""
    its = collections.defaultdict(list)
    bicgstab, jacobi_bicgstab = solvers.spla.bicgstab, solvers.jacobi_bicgstab
    what, stage = [None], [None]
    steps = {k: getattr(transport.Transport, k) for k in ("myosin_step", "actin_step")}

    def labelled(k):
        def step(self, *args, **kw):
            stage[0] = k.split("_")[0]
            try:
                return steps[k](self, *args, **kw)
            finally:
                stage[0] = None
        return step

    def counted_bicgstab(A, b, **kw):
        n = [0]
        out = bicgstab(A, b, callback=lambda x: n.__setitem__(0, n[0] + 1), **kw)
        its[what[0]].append(n[0])
        return out

    def jb(A, b, rtol, name="transport", x0=None, rank_one=None, kept=()):
        what[0] = stage[0] or name
        return jacobi_bicgstab(A, b, rtol, name, x0=x0, rank_one=rank_one, kept=kept if warm else ())

    solvers.spla.bicgstab, solvers.jacobi_bicgstab = counted_bicgstab, jb
    for k in steps:
        setattr(transport.Transport, k, labelled(k))
    try:
        kw = {} if adaptive else dict(dt=1e-3, rtol=0.0, scheme="sbdf2")
        if t_end is not None:
            kw["t_end"] = t_end
        fvcell.run("paper-uniform", cells=cells, figures=False, **kw)
    finally:
        solvers.spla.bicgstab, solvers.jacobi_bicgstab = bicgstab, jacobi_bicgstab
        for k, f in steps.items():
            setattr(transport.Transport, k, f)
    its = {k: v[skip:] for k, v in its.items() if len(v) > skip}
    return {k: {"solves": len(v), "mean_iterations": sum(v) / len(v)} for k, v in its.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[5000, 20000, 100000])
    ap.add_argument("--t-end", type=float, default=None, help="end time (default 0.03; --adaptive: the scene's)")
    ap.add_argument("--skip", type=int, default=10, help="solves of each system not counted at the start")
    ap.add_argument("--adaptive", action="store_true", help="fvcell run's default error-controlled steps")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    t_end = a.t_end if a.t_end is not None or a.adaptive else 0.03
    rows = []
    for n in a.cells:
        row = {"cells": n, "warm": count(n, t_end, a.adaptive, True, a.skip),
               "guess_only": count(n, t_end, a.adaptive, False, a.skip)}
        rows.append(row)
        print(f"{n:>7} cells: " + "; ".join(
            f"{k}: {row['guess_only'][k]['mean_iterations']:.2f} -> {row['warm'][k]['mean_iterations']:.2f}"
            for k in row["warm"]), flush=True)
    out = {"command": "python benchmarks/transport_iterations.py " + " ".join(sys.argv[1:] if argv is None else argv), "rows": rows,
           "stepping": "adaptive (fvcell run's defaults)" if a.adaptive else "fixed tau = 1e-3, sbdf2",
           "t_end": t_end, "skipped_solves": a.skip}
    write_json(out, a.out)
    print(f"written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
