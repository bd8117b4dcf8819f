"""Time the paper scene's steps at its fixed step and write the per-step split to JSON; not a test.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/step_split.py [--cells 5000] [--steps 200]
        [--out results/benchmarks/step.json]

Timings are written to a file, never asserted. Run it on an otherwise idle machine, with one BLAS
thread set before Python starts: nothing here can pin the threads once numpy is loaded, and a multithreaded OpenBLAS
on a busy 2-core machine made the transport's BiCGSTAB 40x slower at 20k cells. The JSON records
the setting it ran with.
"""
from __future__ import annotations

import cProfile
import io
import json
import os
import platform
import pstats
import time
from pathlib import Path


def fipy_share(stats, steps) -> dict:
    """From a cProfile of `steps` steps: ms per step spent in FiPy's own code (self time of
    functions in the fipy package), under FiPy's Term.solve (cumulative: FiPy's assembly, fvcell's
    terms' matrices and the solvers), and in all (profiled)."""
    own = under = total = 0.0
    for (path, _line, name), (_cc, _nc, tt, ct, _callers) in stats.stats.items():
        total += tt
        if "/fipy/" in path:
            own += tt
            if path.endswith("terms/term.py") and name == "solve":
                under += ct
    return {"fipy_own_code_ms_per_step": 1e3 * own / steps, "under_fipy_term_solve_ms_per_step": 1e3 * under / steps,
            "profiled_ms_per_step": 1e3 * total / steps}


def timed_steps(st, setup, steps: int) -> tuple[float, dict]:
    """(ms a step, {part: ms a step}) of `steps` steps of the stepper `st` as a run takes them: the
    flow, the series row (timed as "output", no file I/O), the step."""
    from fvcell.simulation import row

    st.timings.clear()
    t0 = time.perf_counter()
    for _ in range(steps):
        f = st.flow_now()
        t1 = time.perf_counter()
        row(st.level, f, setup.params.model, setup.topo.triangles)
        st.timings["output"] = st.timings.get("output", 0.0) + time.perf_counter() - t1
        st.step()
    wall = time.perf_counter() - t0
    return 1e3 * wall / steps, {k: 1e3 * v / steps for k, v in sorted(st.timings.items())}


def step_benchmark(cells: int = 5000, steps: int = 200, out="results/benchmarks/step.json", profile: bool = True) -> str:
    from fvcell.simulation import initial_stepper, make_setup

    setup = make_setup("paper-uniform", cells=cells, t_end=steps * 1e-3, dt=1e-3, rtol=0.0, scheme="sbdf2")
    st = initial_stepper(setup)
    st.flow_now()
    st.step()  # warm-up: first factorisation, BE step
    ms, split = timed_steps(st, setup, steps)
    result = {"cells": int(setup.topo.n_cells), "steps": steps, "ms_per_step": ms,
              "split_ms_per_step": split, "machine": platform.machine(), "python": platform.python_version(),
              "blas_threads": {k: os.environ.get(k, "") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
              "note": "output = the diagnostics row (no file I/O); force_balance includes assembly and solve"}
    if profile:
        pr = cProfile.Profile()
        pr.enable()
        for _ in range(20):
            st.flow_now()
            st.step()
        pr.disable()
        s = io.StringIO()
        stats = pstats.Stats(pr, stream=s)
        stats.sort_stats("tottime").print_stats(12)
        result["profile_top"] = [ln for ln in s.getvalue().splitlines() if ln.strip()][-14:]
        result["fipy_share"] = fipy_share(stats, 20)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2))
    share = result.get("fipy_share", {})
    fipy = (f"; FiPy's own code {share['fipy_own_code_ms_per_step']:.1f} ms/step, under Term.solve "
            f"{share['under_fipy_term_solve_ms_per_step']:.1f} of {share['profiled_ms_per_step']:.1f} profiled") if share else ""
    return f"{result['cells']} cells: {result['ms_per_step']:.1f} ms/step " + \
        ", ".join(f"{k} {v:.1f}" for k, v in split.items()) + fipy + f"; written to {path}"


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--out", default="results/benchmarks/step.json")
    ap.add_argument("--no-profile", action="store_true", help="skip the 20 profiled steps")
    a = ap.parse_args(argv)
    print(step_benchmark(a.cells, a.steps, a.out, profile=not a.no_profile))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
