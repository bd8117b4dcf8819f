"""The paper's full runs, the README's claims row: `fvcell run --paper-stepping` (τ = 1e-3, 2-SBDF,
4911 cells, T = 4, the paper's jump front `front_width=0`) for the cases the paper discusses; not a
test.

    OMP_NUM_THREADS=1 python benchmarks/full_runs.py [--out docs/validation/full-runs.md]

Per case: area(0) → area(4) and its change, the centroid's x at t = 4, the myosin mass's largest
relative drift over the run, and for the weak-form polarized run the largest net load force (the
weak form does not balance: D1). Each run's series.csv is kept in results/benchmarks/full-runs/.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "full-runs"
# (label, scene, --set overrides beyond front_width = 0)
CASES = (("paper-uniform, ρtot = 10", "paper-uniform", {}),
         ("paper-uniform, ρtot = 16", "paper-uniform", {"rho_tot": 16.0}),
         ("paper-uniform, ρtot = 5", "paper-uniform", {"rho_tot": 5.0}),
         ("paper-polarized", "paper-polarized", {}),
         ("paper-uniform, ρtot = 5, `paper-weak-form`", "paper-uniform", {"rho_tot": 5.0, "load": "paper-weak-form"}),
         ("paper-polarized, `paper-weak-form`", "paper-polarized", {"load": "paper-weak-form"}))


def main(argv=None) -> int:
    import fvcell
    from validation.docs import code_version

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "validation" / "full-runs.md"))
    a = ap.parse_args(argv)
    rows, t0 = [], time.perf_counter()
    for label, scene, over in CASES:
        name = f"{scene}-{'-'.join(f'{k}{v}' for k, v in over.items()) or 'table2'}"
        r = fvcell.run(scene, rtol=0.0, dt=1e-3, scheme="sbdf2", front_width=0.0, out=OUT / name, overwrite=True,
                       figures=False, output_every=1000, **over)
        s = {k: np.asarray(v) for k, v in r.series.items()}
        a0, a4 = s["area"][0], s["area"][-1]
        drift = float(np.max(np.abs(s["myosin_mass"] / s["myosin_mass"][0] - 1)))
        force = float(np.max(np.hypot(s["net_force_x"], s["net_force_y"])))
        rows.append((label, a0, a4, s["centroid_x"][-1], drift, force, over.get("load") == "paper-weak-form"))
        print(f"{label}: {a0:.4f} -> {a4:.4f} ({100 * (a4 / a0 - 1):+.1f} %), x_c(4) {s['centroid_x'][-1]:+.4f}, "
              f"myosin drift {drift:.1e}", flush=True)
    lines = ["# The paper's full runs", "",
             "Regenerate: `OMP_NUM_THREADS=1 python benchmarks/full_runs.py`. " + code_version()
             + f" {len(rows)} runs in {time.perf_counter() - t0:.0f} s.", "",
             "`fvcell run --paper-stepping --set front_width=0 [--set ...]`: 4911 cells, τ = 1e-3, 2-SBDF, T = 4.", "",
             "| run | area(0) → area(4) | centroid x at t = 4 | myosin mass drift | net load force, largest |",
             "|---|---|---|---|---|"]
    for label, a0, a4, xc, drift, force, weak in rows:
        lines.append(f"| {label} | {a0:.4f} → {a4:.4f} ({100 * (a4 / a0 - 1):+.1f} %) | {xc:+.4f}".replace("-0.0000", "0")
                     .replace("+0.0000", "0") + f" | {drift:.1e} | "
                     + (f"{force:.2f}" if weak else "balanced (total-stress)") + " |")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
