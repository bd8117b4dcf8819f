"""ms per fixed step of the paper's scene through the public API, for a before/after against any
tree (also an older one: only `fvcell.run` with keywords that every version since 9bedb34 takes).

    OMP_NUM_THREADS=1 PYTHONPATH=TREE python benchmarks/step_time.py 5000

Per step = (wall of 110 steps − wall of 10 steps) / 100 of `fvcell.run("paper-uniform", cells=N,
dt=1e-3, rtol=0, scheme="sbdf2", figures=False)`, so the set-up cancels; the minimum of 2 repeats.
Prints one line (the fvcell it imported, the cells, ms a step); not a test. Run the trees in turn
(A B A B ...) and compare medians: this machine's speed drifts by tens of per cent within an hour.
"""
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import fvcell  # noqa: E402


def wall(n, t_end):
    t0 = time.perf_counter()
    fvcell.run("paper-uniform", cells=n, t_end=t_end, dt=1e-3, rtol=0.0, scheme="sbdf2", figures=False)
    return time.perf_counter() - t0


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
    best = min((wall(n, 0.11) - wall(n, 0.01)) / 100 for _ in range(2))
    print(f"{fvcell.__file__} cells {n}: {1e3 * best:.2f} ms/step", flush=True)
