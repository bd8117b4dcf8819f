"""Throughput of `fvcell sweep`: runs per minute of one 40-point sweep (paper-uniform, ρtot = 6 …
15.75 in steps of 0.25, 300 cells, T = 1, fvcell, the run's default numerics) on the local pool
with 1 and 2 workers and on a Dask `LocalCluster` with 1 and 2 worker processes.

    python benchmarks/sweep_throughput.py [--points 40] [--t-end 1] [--cells 300] [--repeats 1]
                                          [--set NAME=VALUE ...] [--out results/benchmarks/sweep_throughput.json]

Each measurement is one whole `fvcell.sweep(...)` call into a fresh folder, as a user runs it: the
wall time includes starting the pool or the cluster (spawning the workers, importing fvcell in
them) and writing every series.csv, sweep.csv and the figure. Runs per minute = points / wall × 60.
With --repeats R the four configurations are run R times in turn (local 1, Dask 1, local 2, Dask 2,
then again), so that a change of the machine's load hits all of them alike; the JSON has every
measurement and the median of each. Targets (issue 32): 2 workers ≥ 1.8 × one; Dask's overhead
≤ 5 % against the local pool (1 − its runs per minute / the pool's, at the same worker count; also
given paired by repeat, the median over repeats of each repeat's own ratio).
Measure on an otherwise idle machine with at least 2 cores: the JSON records the load average.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

CONFIGS = (("local", 1), ("dask", 1), ("local", 2), ("dask", 2))


def measure(kind, workers, points, overrides, folder) -> dict:
    """One sweep of `points` on `kind` ("local" pool or "dask" LocalCluster) with `workers`."""
    import fvcell

    grid = {"rho_tot": [6.0 + 0.25 * k for k in range(points)]}
    t0 = time.perf_counter()
    res = fvcell.sweep("paper-uniform", grid, out=folder, workers=workers, dask="local" if kind == "dask" else None,
                       **overrides)
    wall = time.perf_counter() - t0
    walls = [r["wall"] for r in res.rows if r["wall"] is not None]
    return dict(kind=kind, workers=workers, wall=wall, runs_per_minute=60.0 * len(res.rows) / wall,
                failed=res.failed, mean_run_wall=statistics.fmean(walls) if walls else None,
                run_seconds_per_worker=sum(walls) / workers)


def main(argv=None) -> int:
    from fvcell.pool import load_string
    from fvcell.sweep_cli import pairs
    from fvcell.sweep_outputs import describe

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--cells", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--set", action="append", metavar="NAME=VALUE", help="any parameter of every point")
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/sweep_throughput.json"))
    a = ap.parse_args(argv)
    overrides = dict(pairs("--set", a.set), cells=a.cells, t_end=a.t_end)
    load_before = load_string()
    runs = []
    with tempfile.TemporaryDirectory(prefix="sweep-throughput-") as tmp:
        for rep in range(a.repeats):
            for kind, workers in CONFIGS:
                m = measure(kind, workers, a.points, overrides, Path(tmp) / f"{kind}-{workers}-{rep}")
                runs.append(dict(m, repeat=rep))
                print(f"{kind} x{workers}: {m['wall']:.1f} s, {m['runs_per_minute']:.1f} runs/min, "
                      f"{m['failed']} failed", flush=True)
    med = {f"{k}-{w}": statistics.median(r["runs_per_minute"] for r in runs if (r["kind"], r["workers"]) == (k, w))
           for k, w in CONFIGS}
    out = dict(command="python " + " ".join([sys.argv[0]] + (argv if argv is not None else sys.argv[1:])),
               date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), **describe(),
               load_before=load_before, load_after=load_string("at the end"), points=a.points, overrides=overrides,
               measurements=runs, runs_per_minute=med,
               speedup_local=med["local-2"] / med["local-1"], speedup_dask=med["dask-2"] / med["dask-1"],
               dask_overhead={str(w): 1 - med[f"dask-{w}"] / med[f"local-{w}"] for w in (1, 2)},
               # the same from each repeat's pair (run one after the other), which a drift of the
               # machine's speed between repeats does not tilt; the median of the repeats
               dask_overhead_paired={str(w): statistics.median(
                   1 - d["runs_per_minute"] / l["runs_per_minute"]
                   for l in runs for d in runs if (l["kind"], d["kind"]) == ("local", "dask")
                   and l["workers"] == d["workers"] == w and l["repeat"] == d["repeat"]) for w in (1, 2)},
               targets=dict(speedup=">= 1.8", dask_overhead="<= 0.05"))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1))
    print(f"speed-up with 2 workers: local {out['speedup_local']:.2f}, Dask {out['speedup_dask']:.2f}; Dask's "
          f"overhead: {out['dask_overhead']['1']:+.1%} (1 worker), {out['dask_overhead']['2']:+.1%} (2); paired by "
          f"repeat: {out['dask_overhead_paired']['1']:+.1%}, {out['dask_overhead_paired']['2']:+.1%}; {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
