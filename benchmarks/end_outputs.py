"""What the end of `fvcell run` costs: its PNG figures and its movie, one after the other and (as the
run makes them, `fvcell.output.beside`) the movie in a forked process beside the figures; not a test.

    OMP_NUM_THREADS=1 python benchmarks/end_outputs.py [--run DIR] [--repeat 5]
        [--out results/benchmarks/end_outputs.json]

Without --run it first makes the default run (`fvcell.run("paper-uniform")`, figures off) in
results/benchmarks/end_outputs_run/ and keeps its Result beside it (result.pkl), so that a second call
times the same run again. Then, --repeat times each and alternating: `plotting.all_figures` followed
by `movie.run_movie` (one after the other, as before 2d59f6a), and the run's own end
(`output.Figures.finish`: the movie beside the figures).
Writes seconds per call, their medians, and whether both movies were the same bytes.
"""
from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def one_after_the_other(result, run):
    from fvcell import movie, plotting

    plotting.all_figures(result, run)
    movie.run_movie(run)


def beside_each_other(result, run):
    from fvcell import output

    output.Figures(run).finish(result, None)   # what the run does


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default="results/benchmarks/end_outputs_run")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default="results/benchmarks/end_outputs.json")
    a = ap.parse_args(argv)
    import fvcell
    from fvcell import movie, output

    run = Path(a.run)
    saved = run / "result.pkl"
    if not saved.exists():
        result = fvcell.run("paper-uniform", out=run, figures=False, progress=False, overwrite=True)
        saved.write_bytes(pickle.dumps(result))
    result = pickle.loads(saved.read_bytes())
    times = {"one_after_the_other": [], "beside_each_other": []}
    movies = {}
    for _ in range(a.repeat):
        for name, how in (("one_after_the_other", one_after_the_other), ("beside_each_other", beside_each_other)):
            t0 = time.perf_counter()
            how(result, run)
            times[name].append(time.perf_counter() - t0)
            movies[name] = (run / "movie.gif").read_bytes()
    report = {"run": str(run), "frames": len(movie.frames(run)),
              "forked": output.can_fork(), "seconds": times,
              "median_seconds": {k: statistics.median(v) for k, v in times.items()},
              "same_movie_bytes": movies["one_after_the_other"] == movies["beside_each_other"]}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(report, indent=2))
    m = report["median_seconds"]
    print(f"figures and movie: {m['one_after_the_other']:.2f} s one after the other, {m['beside_each_other']:.2f} s "
          f"beside each other (medians of {a.repeat}); same movie bytes: {report['same_movie_bytes']}; "
          f"written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
