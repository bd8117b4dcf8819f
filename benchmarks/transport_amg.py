"""Algebraic multigrid against Jacobi-BiCGSTAB for the transport solves of the paper's run; not a test.

    python -m pip install '.[bench]'      # pyamg: not a dependency of fvcell itself
    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/transport_amg.py [--cells 20000 50000 100000]

Runs the paper-uniform scene (fixed τ = 1e-3) for 26 steps and keeps the transport systems with no
rank-one part (A, b, x0, the solver's kept solutions) of steps 21–26 as `solvers.jacobi_bicgstab`
receives them.
Then, per system, the best of 3 of: fvcell's solve as the run makes it (Jacobi-BiCGSTAB to
TRANSPORT_RTOL from the warm start over the kept solutions, `solvers.projected_start`), and BiCGSTAB
to the same tolerance from the same warm start preconditioned by one V-cycle of pyamg's smoothed
aggregation hierarchy, built once on the first kept matrix and reused (as the viscous solve reuses
its factor; its setup not counted), with the iterations of each, the setup time and the cost of one
V-cycle. Writes results/benchmarks/transport_amg.json (one entry per size, with the medians over
the systems). docs/performance.md quotes it.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

OUT = Path(__file__).resolve().parents[1] / "results" / "benchmarks" / "transport_amg.json"



def best_ms(f, repeat=3):
    ts, r = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * min(ts), r


def systems(cells, steps=26, keep=6):
    """The (A, b, x0, kept solutions) of the transport solves with no rank-one part in the last
    `keep` of `steps` steps."""
    import fvcell.solvers as S
    from fvcell.simulation import initial_stepper, make_setup

    found, record, solve = [], [False], S.jacobi_bicgstab

    def spy(A, b, rtol, what="transport", x0=None, rank_one=None, kept=()):
        if record[0] and rank_one is None:
            found.append((A.tocsr().copy(), b.copy(), np.array(x0), [k.copy() for k in kept]))
        return solve(A, b, rtol, what, x0=x0, rank_one=rank_one, kept=kept)

    S.jacobi_bicgstab = spy
    try:
        st = initial_stepper(make_setup("paper-uniform", cells=cells, dt=1e-3, rtol=0.0, scheme="sbdf2"))
        for i in range(steps):
            record[0] = i >= steps - keep
            st.step()
    finally:
        S.jacobi_bicgstab = solve
    return found


def one_size(cells) -> dict:
    """The kept systems of `cells`, each solved both ways (module docstring)."""
    import pyamg

    from fvcell.solvers import TRANSPORT_RTOL, jacobi_bicgstab, projected_start

    kept = systems(cells)
    setup_ms, ml = best_ms(lambda: pyamg.smoothed_aggregation_solver(kept[0][0], max_coarse=500), repeat=2)
    M = ml.aspreconditioner(cycle="V")
    vcycle_ms, _ = best_ms(lambda: M @ kept[0][1], repeat=5)
    out = {"cells": int(kept[0][0].shape[0]), "amg_setup_ms": setup_ms, "v_cycle_ms": vcycle_ms,
           "levels": len(ml.levels), "solves": []}
    print(f"{out['cells']} cells: AMG setup {setup_ms:.0f} ms, one V-cycle {vcycle_ms:.1f} ms, {len(ml.levels)} levels")
    for A, b, x0, solutions in kept:
        count = [0]

        def start():   # the run's warm start (as `jacobi_bicgstab` makes it)
            return projected_start(A.dot, b, [x0, *solutions], TRANSPORT_RTOL * np.linalg.norm(b))[0] if solutions else x0

        def counted(prec):
            count[0] = 0
            return spla.bicgstab(A, b, x0=start(), rtol=TRANSPORT_RTOL, atol=0.0, M=prec, maxiter=500,
                                 callback=lambda _x: count.__setitem__(0, count[0] + 1))

        jac_ms, _ = best_ms(lambda: jacobi_bicgstab(A, b, TRANSPORT_RTOL, x0=x0, kept=solutions))
        counted(spla.LinearOperator(A.shape, matvec=lambda v, d=A.diagonal(): v / d, dtype=float))
        jac_its = count[0]
        amg_ms, (_, info) = best_ms(lambda: counted(M))
        out["solves"].append({"jacobi_ms": jac_ms, "jacobi_iterations": jac_its, "amg_ms": amg_ms,
                              "amg_iterations": count[0], "amg_info": int(info)})
        print(f"  Jacobi-BiCGSTAB {jac_ms:.1f} ms ({jac_its} its) | AMG-BiCGSTAB, reused {amg_ms:.1f} ms "
              f"({count[0]} its, info {info})")
    for key in ("jacobi_ms", "amg_ms", "jacobi_iterations", "amg_iterations"):
        out[f"median_{key}"] = float(np.median([r[key] for r in out["solves"]]))
    return out


def main(argv=None):
    try:
        import pyamg  # noqa: F401
    except ModuleNotFoundError:
        raise SystemExit(f"{__file__}: needs pyamg: python -m pip install '.[bench]'") from None
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[20000, 50000, 100000])
    a = ap.parse_args(argv)
    sizes = [one_size(n) for n in a.cells]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"sizes": sizes}, indent=1))
    print("wrote", OUT)


if __name__ == "__main__":
    main()
