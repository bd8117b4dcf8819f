"""`fvcell benchmark`: time the default scene's steps and write the per-step split to JSON.

Not a test: timings are written to a file, never asserted. Run it on an otherwise idle machine;
it pins numpy's BLAS threads to one by default only if OMP_NUM_THREADS is unset (it is not set here).
"""
from __future__ import annotations

import cProfile
import io
import json
import platform
import pstats
import time
from pathlib import Path


def step_benchmark(cells: int = 5000, steps: int = 200, out="results/benchmarks/step.json", profile: bool = True) -> str:
    from .simulation import initial_stepper, make_setup, row

    setup = make_setup("paper-uniform", cells=cells, t_end=steps * 1e-3, dt=1e-3)
    st = initial_stepper(setup)
    st.flow_now()
    st.step()  # warm-up: first factorisation, BE step
    st.timings.clear()
    t0 = time.perf_counter()
    for _ in range(steps):
        f = st.flow_now()
        t1 = time.perf_counter()
        row(st.level, f, setup.params.model, setup.topo.triangles)
        st.timings["output"] = st.timings.get("output", 0.0) + time.perf_counter() - t1
        st.step()
    wall = time.perf_counter() - t0
    split = {k: 1e3 * v / steps for k, v in sorted(st.timings.items())}
    result = {"cells": int(setup.topo.n_cells), "steps": steps, "ms_per_step": 1e3 * wall / steps,
              "split_ms_per_step": split, "machine": platform.machine(), "python": platform.python_version(),
              "note": "output = the diagnostics row (no file I/O); force_balance includes assembly and solve"}
    if profile:
        pr = cProfile.Profile()
        pr.enable()
        for _ in range(20):
            st.flow_now()
            st.step()
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(12)
        result["profile_top"] = [ln for ln in s.getvalue().splitlines() if ln.strip()][-14:]
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2))
    return f"{result['cells']} cells: {result['ms_per_step']:.1f} ms/step " + \
        ", ".join(f"{k} {v:.1f}" for k, v in split.items()) + f"; written to {path}"
